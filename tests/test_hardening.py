"""Files, processes, signals and parser limits (issue 20 items 4-8 and 14; issue 19 items 3 and 9).

- artifacts are written atomically (:mod:`mmac.files`), never through a symlink, never over
  a device, a FIFO or a folder; a full disk is an ``MmacError`` naming the file, and no
  temporary file is left (also on SIGTERM);
- one run per output folder (the lock names its holder; a dead holder's lock is taken over);
- a bad output folder is refused before any simulation;
- SIGTERM and Ctrl-C end ``mmac thesis`` and its workers promptly, with one line saying what
  was kept (exit codes 143 and 130);
- the TOML parser's limits, every mistake of a configuration at once, the plant's config key
  blamed for an unphysical plant;
- the demo's order, the certificate's margin, the compile notice and an honest ETA;
- Hypothesis fuzz of the command line (random argv) and of the config parser (random
  TOML-ish tables, random text): an exit code with an ``mmac`` message, never a traceback.
"""

from __future__ import annotations

import contextlib
import errno
import io
import json
import multiprocessing
import os
import re
import signal
import socket
import stat
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from messages import one_line_error as one_error

import mmac
import mmac.cli as cli
import mmac.files as files
import mmac.thesis as th
from mmac import MmacError, progress
from mmac.artifacts import write_claims
from mmac.config import load_config, parse_config
from mmac.errors import ConfigurationError
from mmac.files import OutputLock, check_target, prepare_output_dir, write_atomic
from mmac.plots import save_figure

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples"
THESIS_ARGS = ["thesis", "--case", "I", "--scheme", "single", "--t-final", "0.05", "--no-progress", "--no-replay"]
pytestmark = pytest.mark.filterwarnings("ignore:.*outside its projection box")


def leftovers(folder: Path) -> list[str]:
    """Temporary files of mmac writes left in ``folder`` (recursively)."""
    return [str(p) for p in folder.rglob("*.tmp")]


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    """A short saved thesis run: (stem, result)."""
    stem = tmp_path_factory.mktemp("saved") / "r"
    res = th.run("I", "single", t_final=0.05)
    res.save(stem)
    return stem, res


# ============================================================================ 4. symlinks, devices, FIFOs
def test_broken_symlink_in_out_is_refused_and_nothing_written_through_it(tmp_path, capsys):
    out, elsewhere = tmp_path / "out", tmp_path / "elsewhere"
    out.mkdir()
    elsewhere.mkdir()
    (out / "claims.json").symlink_to(elsewhere / "claims.json")  # broken: its target does not exist
    for force in ([], ["--force"]):
        assert cli.main([*THESIS_ARGS, "--out", str(out), *force]) == 2
        one_error(capsys, f"{out / 'claims.json'} is a symbolic link", "refusing")
    assert list(elsewhere.iterdir()) == []
    assert (out / "claims.json").is_symlink()


def test_force_over_a_symlink_leaves_its_target_alone(tmp_path):
    target = tmp_path / "precious.json"
    target.write_text("keep me")
    link = tmp_path / "claims.json"
    link.symlink_to(target)
    with pytest.raises(MmacError, match="is a symbolic link, not a regular file"):
        write_claims([], tmp_path, force=True)
    assert target.read_text() == "keep me" and link.is_symlink()


def test_replay_html_over_dev_null_or_a_fifo_is_refused(saved, tmp_path, capsys):
    stem, _ = saved
    fifo = tmp_path / "page.html"
    os.mkfifo(fifo)
    for target, kind in (("/dev/null", "a device"), (str(fifo), "a FIFO")):
        assert cli.main(["replay", str(stem) + ".npz", "--html", target, "--force"]) == 2
        one_error(capsys, f"{target} is {kind}")
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode) and stat.S_ISFIFO(os.lstat(fifo).st_mode)


def test_saving_a_result_over_a_fifo_is_refused(saved, tmp_path):
    _, res = saved
    os.mkfifo(tmp_path / "r.npz")
    with pytest.raises(MmacError, match=r"r.npz is a FIFO .*not a regular file"):
        res.save(tmp_path / "r")
    assert stat.S_ISFIFO(os.lstat(tmp_path / "r.npz").st_mode)
    assert not (tmp_path / "r.json").exists() and leftovers(tmp_path) == []


def test_check_target_kinds(tmp_path):
    check_target(tmp_path / "missing")
    (tmp_path / "f").write_text("x")
    check_target(tmp_path / "f")
    with pytest.raises(MmacError, match="is a folder"):
        check_target(tmp_path)
    (tmp_path / "loop").symlink_to(tmp_path / "loop")
    with pytest.raises(MmacError, match="is a symbolic link"):
        check_target(tmp_path / "loop")


# ============================================================================ 6. atomic writes, full disk
def enospc(*args, **kw):
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


def test_full_disk_while_writing_the_claims(tmp_path, monkeypatch):
    monkeypatch.setattr(files.os, "fsync", enospc)
    with pytest.raises(MmacError, match=r"claims.json: cannot write the claims table \(no space left on the device\)"):
        write_claims([], tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # no empty claims.json/claims.md, no temporary file


def test_full_disk_while_writing_a_figure_keeps_the_old_one(tmp_path):
    from matplotlib.figure import Figure

    path = tmp_path / "fig.png"
    path.write_bytes(b"old")
    fig = Figure()

    class Full:  # a savefig that fails half-way, as a full disk does
        def savefig(self, f, **kw):
            f.write(b"\x89PNG partial")
            enospc()

    with pytest.raises(MmacError, match=r"fig.png: cannot write the figure \(no space left"):
        save_figure(Full(), path)
    assert path.read_bytes() == b"old" and leftovers(tmp_path) == []
    save_figure(fig, path)
    assert path.read_bytes().startswith(b"\x89PNG\r\n\x1a\n")


def test_interrupt_during_a_write_leaves_no_partial_file(tmp_path):
    def write(f):
        f.write(b"half")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        write_atomic({tmp_path / "a.bin": lambda f: f.write(b"whole"), tmp_path / "b.bin": write})
    assert list(tmp_path.iterdir()) == []  # neither target (they are renamed together), no temporary file


def test_sigterm_during_a_write_removes_the_temporary_file(tmp_path):
    previous = signal.signal(signal.SIGTERM, cli._on_sigterm)
    try:
        def write(f):
            f.write(b"half")
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(1.0)  # (the handler raises before this ends)

        with pytest.raises(cli.Terminated):
            write_atomic({tmp_path / "r.npz": write})
    finally:
        signal.signal(signal.SIGTERM, previous)
    assert list(tmp_path.iterdir()) == []


def _worker_writes_then_gets_sigterm(folder: str) -> None:
    th._init_worker(None)

    def write(f):
        f.write(b"half")
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(5.0)

    write_atomic({Path(folder) / "case_I_single.npz": write})


def test_a_worker_ended_by_sigterm_removes_its_temporary_file(tmp_path):
    p = multiprocessing.get_context("fork").Process(target=_worker_writes_then_gets_sigterm, args=(str(tmp_path),))
    p.start()
    p.join(10)
    assert p.exitcode == 128 + signal.SIGTERM
    assert list(tmp_path.iterdir()) == []


# ============================================================================ 5. the output-folder lock
def test_a_second_run_on_a_locked_folder_is_refused_with_the_holder(tmp_path, capsys):
    holder = subprocess.Popen(
        [sys.executable, "-c", textwrap.dedent(f"""
            import sys, time
            from mmac.files import OutputLock
            with OutputLock({str(tmp_path)!r}, command="mmac thesis"):
                print("locked", flush=True)
                time.sleep(60)
        """)], stdout=subprocess.PIPE, text=True, env=dict(os.environ, PYTHONPATH=str(ROOT)))
    try:
        assert holder.stdout.readline().strip() == "locked"
        assert cli.main([*THESIS_ARGS, "--out", str(tmp_path)]) == 2
        line = one_error(capsys, str(tmp_path), "in use by another mmac run", f"pid {holder.pid}",
                         f"on host {socket.gethostname()}", "started ")
        assert re.search(r"started \d{4}-\d\d-\d\d \d\d:\d\d:\d\d", line)
    finally:
        holder.kill()
        holder.wait()
    assert not list(tmp_path.glob("*.npz"))
    # the holder died without releasing: its lock is taken over
    assert (tmp_path / OutputLock.NAME).exists()
    assert cli.main([*THESIS_ARGS, "--out", str(tmp_path)]) == 0
    assert (tmp_path / "case_I_single.npz").exists() and not (tmp_path / OutputLock.NAME).exists()


def test_lock_in_one_process_and_stale_lock_file(tmp_path):
    with OutputLock(tmp_path):
        with pytest.raises(MmacError, match=rf"pid {os.getpid()} on host"):
            OutputLock(tmp_path).acquire()
    # a lock file left by a dead process (no flock held): taken over
    (tmp_path / OutputLock.NAME).write_text(json.dumps({"pid": 999999, "host": "h", "started": "s"}))
    with OutputLock(tmp_path) as lock:
        info = json.loads((tmp_path / OutputLock.NAME).read_text())
        assert info["pid"] == os.getpid() and lock.path.exists()
    assert not (tmp_path / OutputLock.NAME).exists()


# ============================================================================ 8. bad output folders
@pytest.fixture
def no_simulation(monkeypatch):
    def refuse(*a, **k):
        raise AssertionError("a simulation ran before the output folder was checked")

    monkeypatch.setattr(th, "reproduce", refuse)
    monkeypatch.setattr(mmac.config.RunConfig, "simulate", refuse)


def test_bad_output_folders_are_refused_before_the_work(tmp_path, capsys, no_simulation, monkeypatch):
    a_file = tmp_path / "file"
    a_file.write_text("x")
    for out, needle in ((a_file, "it is a file"), (a_file / "sub", f"it lies under {a_file}, which is a file")):
        assert cli.main([*THESIS_ARGS, "--out", str(out)]) == 2
        one_error(capsys, f"{out}: cannot be the output folder", needle)
        assert cli.main(["run", str(EXAMPLES / "thesis_2link.toml"), "--out", str(out), "--no-progress"]) == 2
        one_error(capsys, str(out), needle)
    # a read-only folder (EROFS from the write probe: the tests may run as root, which chmod does not stop)
    real_open = os.open

    def read_only(path, flags, *a):
        if ".mmac-probe" in str(path):
            raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(path))
        return real_open(path, flags, *a)

    monkeypatch.setattr(files.os, "open", read_only)
    assert cli.main([*THESIS_ARGS, "--out", str(tmp_path / "ro")]) == 2
    one_error(capsys, f"{tmp_path / 'ro'}: the output folder is not writable", "Read-only file system")


def test_prepare_output_dir_makes_the_folders(tmp_path):
    out = prepare_output_dir(tmp_path / "a" / "b", subdirs=("figures",))
    assert out.is_dir() and not (out / "figures").exists() and list(out.rglob(".mmac-probe*")) == []
    (out / "figures").write_text("x")
    with pytest.raises(MmacError, match=r"b/figures: cannot be the output folder, it is a file"):
        prepare_output_dir(out, subdirs=("figures",))


# ============================================================================ 7. signals
def _children(pid: int) -> list[int]:
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            with contextlib.suppress(OSError):
                fields = (d / "stat").read_text().rsplit(")", 1)[1].split()
                if int(fields[1]) == pid:
                    out.append(int(d.name))
    return out


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_text()
    except OSError:
        return ""


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.parametrize("sig, code, name", [(signal.SIGTERM, 143, "SIGTERM"), (signal.SIGINT, 130, "Ctrl-C")])
def test_signal_ends_thesis_and_its_workers(tmp_path, sig, code, name):
    proc = subprocess.Popen([sys.executable, "-m", "mmac.cli", "thesis", "--t-final", "30", "--jobs", "2", "--no-replay",
                             "--out", str(tmp_path / "out")], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ, PYTHONPATH=str(ROOT)), start_new_session=True)
    try:
        deadline = time.monotonic() + 90
        workers = []
        while len(workers) < 2 and time.monotonic() < deadline:  # the pool's two workers (the warm-up run is before)
            time.sleep(0.2)
            workers = [c for c in _children(proc.pid) if _alive(c) and "resource_tracker" not in _cmdline(c)]
        assert len(workers) >= 2, "the workers did not start"
        time.sleep(1.0)
        if sig == signal.SIGINT:
            os.killpg(proc.pid, sig)  # what a terminal's Ctrl-C does: the whole process group
        else:
            proc.send_signal(sig)
        t0 = time.monotonic()
        out, err = proc.communicate(timeout=20)
        assert time.monotonic() - t0 < 10
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == code, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    lines = [ln for ln in err.splitlines() if ln.startswith("mmac: ")]
    assert lines == [f"mmac: interrupted by {name}: nothing was written; no partial file left"], err
    time.sleep(0.5)
    assert not [w for w in workers if _alive(w)], "worker processes outlived the command"
    assert leftovers(tmp_path) == [] and not (tmp_path / "out" / OutputLock.NAME).exists()


def test_ctrl_c_during_a_run_says_what_was_kept(tmp_path, capsys, monkeypatch):
    def interrupting(self, progress):
        def hook(done, total):
            if done > 0.02:
                raise KeyboardInterrupt

        return hook

    monkeypatch.setattr(progress.CompileNotice, "wrap", interrupting)
    out = tmp_path / "out"
    assert cli.main(["run", str(EXAMPLES / "thesis_2link.toml"), "--out", str(out), "--t-final", "0.1"]) == 130
    err = capsys.readouterr().err
    assert "Traceback" not in err
    (line,) = [ln for ln in err.splitlines() if ln.startswith("mmac: ")]
    npz, js = out / "thesis_case_I.npz", out / "thesis_case_I.json"
    assert line == f"mmac: interrupted by Ctrl-C: kept 2 complete file(s): {npz}, {js}; no partial file left"
    assert mmac.load_result(npz).info["status"] == "interrupted" and leftovers(tmp_path) == []


# ============================================================================ 14. parser limits
def write(tmp_path, text: str, name="c.toml") -> Path:
    (tmp_path / name).write_text(text)
    return tmp_path / name


BASE = (EXAMPLES / "thesis_2link.toml").read_text()


@pytest.mark.parametrize("edit, match", [
    (lambda t: t + "\n[plant]\nscale = " + "{a = " * 3000 + "1" + "}" * 3000 + "\n",
     r"c.toml: not valid TOML: inline tables or arrays nested too deeply at line \d+"),
    (lambda t: t.replace("t_final = 20.0", "zz = " + "[" * 3000 + "]" * 3000 + "\nt_final = 20.0"),
     r"c.toml: not valid TOML: inline tables or arrays nested too deeply at line 12"),
    (lambda t: t.replace("t_final = 20.0", "t_final = " + "9" * 5000),
     r"c.toml: not valid TOML: key 't_final' at line 12 holds a number of 5000 digits"),
    (lambda t: t.replace("t_final = 20.0", "t_final = " + "9" * 400),
     r"c.toml: t_final: an integer of 400 digits, beyond the range of a float"),
    (lambda t: t.replace("T_min = 0.5", "T_min = " + "9" * 400),
     r"c.toml: switching.T_min: an integer of 400 digits"),
    (lambda t: t.replace("t_final = 20.0", 't_final = "' + "1+" * 25000 + '1"'),
     r"c.toml: t_final: a string of 50001 characters \(at most 4096\)"),
    (lambda t: t.replace("t_final = 20.0", 't_final = "' + "-" * 3000 + '1"'),
     r"c.toml: t_final: expected a number or a short expression .* a string of 3001 characters"),
    (lambda t: t.replace("t_final = 20.0", "t_final = 20.0\n" + "# padding\n" * 120000),
     r"c.toml: the config file has \d+ bytes, more than a configuration needs"),
])
def test_parser_limits_are_configuration_errors(tmp_path, edit, match):
    text = edit(BASE)
    assert text != BASE
    with pytest.raises(ConfigurationError, match=match) as info:
        load_config(write(tmp_path, text))
    assert len(str(info.value)) < 400


def test_limits_of_a_table_given_as_a_dict():
    data = tomllib.loads(BASE)
    deep = 1.0
    for _ in range(40):
        deep = [deep]
    data["initial"] = {"q": deep}
    with pytest.raises(ConfigurationError, match=r"^cfg: initial.q(\[0\])+: tables or arrays nested more than 32"):
        parse_config(data, source="cfg")
    data = tomllib.loads(BASE)
    data["models"][1]["theta"] = [10**5000, 1, 1, 1, 1]
    with pytest.raises(ConfigurationError, match=r"^cfg: models\[1\].theta\[0\]: an integer of about 5001 digits"):
        parse_config(data, source="cfg")


# ============================================================================ every mistake at once (issue 19 item 9)
def test_several_mistakes_are_reported_at_once(tmp_path, capsys):
    text = (BASE.replace("t_final = 20.0", "t_finall = 20.0").replace("T_min = 0.5", "T_min = -1")
            .replace("[gains]", "[gains]\nGama = 2.0").replace("K0 = 1.0", "K0 = [1.0, 2.0, 3.0]"))
    path = write(tmp_path, text)
    with pytest.raises(ConfigurationError) as info:
        load_config(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}: unknown key 't_finall' (did you mean 't_final'?)") and "\n" not in msg
    for part in ("unknown key 'gains.Gama' (did you mean 'Gamma'?)", "missing required key 't_final'",
                 "switching.T_min: expected a number ≥ 0, got -1", "gains.K0: expected shape (2, 2)"):
        assert part in msg, msg
    assert "and 4 more mistake(s): (2) " in msg and len(info.value.mistakes) == 5
    assert cli.main(["run", str(path)]) == 2
    one_error(capsys, "t_finall", "gains.Gama", "switching.T_min", "gains.K0")


def test_one_mistake_keeps_its_own_message_and_type():
    data = tomllib.loads(BASE)
    data["trajectory"]["q_d"] = [1.0, 2.0, 3.0]
    with pytest.raises(mmac.ShapeError) as info:
        parse_config(data, source="cfg")
    assert str(info.value) == "cfg: trajectory.q_d: expected shape (2,), got shape (3,)"


# ============================================================================ the plant's key blamed (item 18)
@pytest.mark.parametrize("plant, match", [
    ({"payload": {"mass": 1e300}}, r"^cfg: plant.payload: the arm carrying this payload \(1e\+300 kg on link 'link2'\) "
                                   r"is not physical: joint 'joint2': the mass matrix D\(q\) is singular"),
    ({"scale": 0}, r"^cfg: plant.scale: the scaled arm is not physical: link 'link1': "),
    ({"payload": [{"mass": 1.0}, {"mass": 1.0, "inertia": -5}]}, r"^cfg: plant.payload\[1\]: the arm carrying"),
])
def test_an_unphysical_plant_names_its_config_key(plant, match):
    data = tomllib.loads(BASE)
    data["plant"] = plant
    with pytest.raises(ConfigurationError, match=match) as info:
        parse_config(data, source="cfg")
    assert ".urdf" not in str(info.value)


# ============================================================================ small points (issue 19 items 3, 9)
def test_demo_prints_the_asked_robot_first(capsys):
    """The robot asked for comes first (issue 19), then its own parameter table: the thesis
    arm's, printed after it "for reference", was what a new user saw for any robot."""
    assert cli.main(["demo", "--robot", "ur5"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("Robot 'ur5'") and out.index("Robot 'ur5'") < out.index("Default parametrization, true values")
    assert "Thesis arm" not in out


def test_certificate_summary_states_the_minimum_against_the_margin(capsys):
    assert cli.main(["check-bounds", str(EXAMPLES / "thesis_2link.toml")]) == 0
    out = capsys.readouterr().out
    assert re.search(r"CERTIFIED \(passed: min λ_min\(D̂\) = 0\.0\d+ > 0, the required margin\)", out), out
    assert "margin 0)" not in out


def test_compile_notice(monkeypatch):
    s = io.StringIO()
    progress.CompileNotice(stream=s, warm=False)
    assert s.getvalue() == progress.CompileNotice.MESSAGE + "\n"
    s = io.StringIO()
    progress.CompileNotice(stream=s, warm=True).done()
    assert s.getvalue() == ""
    # cache state unknown: printed only when the first progress report is slow to come
    monkeypatch.setattr(progress, "numba_cache_warm", lambda: None)
    s = io.StringIO()
    n = progress.CompileNotice(stream=s, after=0.05)
    time.sleep(0.3)
    assert n.printed and s.getvalue().startswith("mmac: compiling")
    s = io.StringIO()
    n = progress.CompileNotice(stream=s, after=0.3)
    seen = []
    n.wrap(lambda d, t: seen.append(d))(1.0, 2.0)
    time.sleep(0.5)
    assert s.getvalue() == "" and seen == [1.0]


def test_numba_cache_state_is_read_from_its_index(tmp_path):
    th.run("I", "single", t_final=0.002)  # compiled (or loaded) here: the cache is warm
    assert progress.numba_cache_warm() is True
    code = "import mmac.progress as c; print(c.numba_cache_warm())"
    cold = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                          env=dict(os.environ, PYTHONPATH=str(ROOT), NUMBA_CACHE_DIR=str(tmp_path)))
    assert cold.stdout.strip() == "False"


def test_eta_does_not_count_the_start_up(monkeypatch):
    clock = [0.0]
    monkeypatch.setattr(cli.time, "perf_counter", lambda: clock[0])
    s = io.StringIO()
    bar = cli.ProgressBar("simulating", stream=s)
    for t in (5.0, 20.0):  # compiling: no progress for 20 s
        clock[0] = t
        bar(0.0, 100.0)
    clock[0] = 21.0
    bar(1.0, 100.0)  # the first progress
    clock[0] = 31.0
    bar(11.0, 100.0)  # then 1 simulated second per wall second
    last = s.getvalue().strip().splitlines()[-1]
    assert "~89 s left" in last, last  # (counting the start-up: 31 / 0.11 · 0.89 ≈ 251 s)


# ============================================================================ fuzz
FUZZ = settings(max_examples=60, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.function_scoped_fixture])

TOKENS = ["thesis", "run", "replay", "check-bounds", "demo", "robots", "--case", "I", "IV", "all", "--scheme", "single",
          "--dt", "--jobs", "--out", "--force", "--no-replay", "--html", "--robot", "thesis_2link", "nope", "--lock",
          "joint1", "--lo", "--hi", "--samples", "--known", "link1", "--parametrization", "thesis", "--fps", "--markdown",
          "--version", "-h", "0", "-1", "1e400", "nan", "x", "", "\x00", "é", "{toml}", "{garbage}", "{dir}", "{link}",
          "{fifo}", "{missing}", "{file}/sub", "{result}"]


def _materialize(tokens, tmp: Path, saved_stem: Path) -> list[str]:
    paths = {"{toml}": str(EXAMPLES / "thesis_2link.toml"), "{garbage}": str(tmp / "garbage.toml"), "{dir}": str(tmp),
             "{link}": str(tmp / "link"), "{fifo}": str(tmp / "fifo"), "{missing}": str(tmp / "missing" / "x"),
             "{file}": str(tmp / "garbage.toml"), "{result}": str(saved_stem) + ".npz"}
    out = []
    for tok in tokens:
        for k, v in paths.items():
            tok = tok.replace(k, v)
        out.append(tok)
    return out


@FUZZ
@given(tokens=st.tuples(st.sampled_from(["thesis", "run", "replay", "check-bounds", "demo", "robots", "x"])).map(list)
       | st.just([]), rest=st.lists(st.sampled_from(TOKENS), max_size=7),
       t_final=st.sampled_from(["0.01", "0.002", "0", "-1", "nan", "inf", "x"]))
def test_fuzz_random_argv_gives_an_exit_code_and_a_message(tokens, rest, t_final, saved, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("argv")
    (tmp / "garbage.toml").write_text("t_final = [1,\n[[[")
    (tmp / "link").symlink_to(tmp / "nowhere")
    os.mkfifo(tmp / "fifo")
    argv = _materialize(tokens + rest, tmp, saved[0])
    if argv and argv[0] in ("thesis", "run"):  # short runs only (the last --t-final wins), in the example's folder
        argv += ["--t-final", t_final, "--no-progress", "--no-replay", "--out", str(tmp / "out")]
        if argv[0] == "thesis":
            argv += ["--jobs", "1"]
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = cli.main(argv)
        except SystemExit as exc:  # argparse: usage errors, --help, --version
            code = exc.code
    text = err.getvalue()
    event(f"{argv[0] if argv else '-'}: exit {code}")
    assert "Traceback" not in text, (argv, text)
    assert code in (0, 1, 2), (argv, code, text)
    if code == 2:
        assert "mmac: error: " in text or "usage: " in text, (argv, text)
    assert stat.S_ISFIFO(os.lstat(tmp / "fifo").st_mode) and (tmp / "link").is_symlink()
    assert not (tmp / "nowhere").exists() and leftovers(tmp) == []


KEYS = ["name", "t_final", "dt", "method", "substeps", "arm", "robot", "locked_joints", "parametrization", "preset",
        "known", "initial", "q", "dq", "trajectory", "kind", "q_d", "gains", "K0", "Lambda", "switching", "lam", "T_min",
        "bounds", "theta_D", "lower", "upper", "center", "relative", "hull", "models", "theta", "theta_C", "random",
        "seed", "plant", "payload", "mass", "scale", "link1", "x"]
SCALARS = st.one_of(
    st.integers(-3, 3), st.sampled_from([10**400, -(10**400), 2**63]), st.floats(allow_nan=True, allow_infinity=True),
    st.booleans(), st.sampled_from(["pi/3", "true", "true*1.2", "thesis_2link", "set-point", "rk4", "x", "",
                                    "1" * 5000, "(" * 300, "30*diag(D(q0))", "link1", "\x00"]),
    st.text(max_size=12))
VALUES = st.recursive(SCALARS, lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.sampled_from(KEYS), inner,
                                                                                            max_size=4), max_leaves=20)


@st.composite
def configs(draw):
    """The thesis example with random tables and values put in at random key paths."""
    data = tomllib.loads(BASE)
    for _ in range(draw(st.integers(1, 4))):
        node = data
        path = draw(st.lists(st.sampled_from(KEYS), min_size=1, max_size=3))
        for key in path[:-1]:
            child = node.get(key) if isinstance(node, dict) else None
            if isinstance(child, list) and child and isinstance(child[0], dict):
                child = child[draw(st.integers(0, len(child) - 1))]
            if not isinstance(child, dict):
                break
            node = child
        node[path[-1]] = draw(VALUES)
    return data


@FUZZ
@given(data=configs())
def test_fuzz_config_tables_give_a_run_or_an_mmac_error(data):
    try:
        cfg = parse_config(data, source="fuzz.toml")
    except MmacError as exc:
        msg = str(exc)
        event(f"{type(exc).__name__}, {len(getattr(exc, 'mistakes', [exc]))} mistake(s)")
        assert msg.startswith("fuzz.toml: ") and len(msg) < 20000, msg[:300]
    else:
        event("accepted")
        assert np.all(np.isfinite(cfg.q0)) and cfg.t_final > 0


@FUZZ
@given(cut=st.integers(0, len(BASE)), junk=st.text(max_size=30) | st.sampled_from(["[" * 600, "{a=" * 600, "9" * 4400]))
def test_fuzz_config_text_gives_a_run_or_an_mmac_error(cut, junk, tmp_path_factory):
    path = tmp_path_factory.mktemp("text") / "c.toml"
    path.write_text(BASE[:cut] + junk + BASE[cut:], encoding="utf-8", errors="surrogatepass")
    try:
        load_config(path)
        event("accepted")
    except MmacError as exc:
        event(type(exc).__name__)
        assert str(exc).startswith(f"{path}: ")
