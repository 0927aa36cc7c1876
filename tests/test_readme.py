"""The README's Python snippets run as written."""

import re
from pathlib import Path

README = Path(__file__).resolve().parent.parent / "README.md"


def test_readme_python_blocks_run(tmp_path, monkeypatch):
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
    assert len(blocks) >= 2
    monkeypatch.chdir(tmp_path)
    namespace = {}
    for block in blocks:
        exec(compile(block, str(README), "exec"), namespace)
    assert (tmp_path / "runs" / "mine.npz").is_file()
    assert namespace["back"].t.size == namespace["res"].t.size


def test_readme_controller_runs_saves_plots_and_replays(tmp_path, monkeypatch):
    """The user-written PD controller of the README: at most 25 lines, subclassing
    mmac.Controller; simulated, saved, reloaded equal, plotted, replayed, and driven on
    by update()."""
    import numpy as np

    text = README.read_text()
    section = text[text.index("## Your own controller"):text.index("## Your own arm")]
    (block,) = re.findall(r"```python\n(.*?)```", section, flags=re.S)
    cls = block[block.index("class PDGravity"):block.index("arm = ")].strip().splitlines()
    assert len(cls) <= 25, f"the README controller has {len(cls)} lines"
    monkeypatch.chdir(tmp_path)
    ns = {}
    exec(compile(block, str(README), "exec"), ns)
    import mmac

    assert issubclass(ns["PDGravity"], mmac.Controller)
    run, again = ns["run"], ns["again"]
    for name in ("t", "q", "dq", "e", "u", "sigma"):
        np.testing.assert_array_equal(getattr(run, name), getattr(again, name))
    assert run.complete and np.all(run.sigma == -1)
    assert abs(run.e[-1]).max() < 0.05  # the PD loop settles on the goal
    assert (tmp_path / "runs" / "pd_tracking.png").is_file() and (tmp_path / "runs" / "pd.html").stat().st_size > 1000
    assert ns["tau"].shape == (2,) and np.all(np.isfinite(ns["tau"]))


def test_every_mmac_name_in_the_readme_resolves_after_a_plain_import():
    """`mmac.replay.save_html(...)` failed unless `import mmac.replay` came first: every
    dotted mmac name the README writes must resolve after `import mmac` alone (checked in
    a fresh interpreter, so no earlier import helps)."""
    import subprocess
    import sys

    names = sorted(set(re.findall(r"\bmmac(?:\.[A-Za-z_][A-Za-z0-9_]*)+", README.read_text())))
    names = [n for n in names if not n.endswith((".py", ".toml", ".md", ".urdf"))]
    assert len(names) > 10
    code = ("import functools, mmac, sys\n"
            "bad = []\n"
            "for n in sys.argv[1:]:\n"
            "    try:\n"
            "        functools.reduce(getattr, n.split('.')[1:], mmac)\n"
            "    except AttributeError:\n"
            "        bad.append(n)\n"
            "print(' '.join(bad))\n")
    out = subprocess.run([sys.executable, "-c", code, *names], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", f"README names that `import mmac` does not give: {out.stdout.strip()}"
