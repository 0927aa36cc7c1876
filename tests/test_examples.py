"""The examples run headless in their ``--quick`` form, save their runs, and print sane numbers.

Each example is imported by path (``examples/`` is not a package) and its
``main(["--quick", "--out", tmp])`` is called, as CI would run it. The checks are on
what the runs did (files written and loadable, errors that shrink, the expected
switch), not on stored numbers.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

import mmac

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def load_example(name: str):
    """Import ``examples/<name>.py`` as a module."""
    path = EXAMPLES / f"{name}.py"
    spec = importlib.util.spec_from_file_location(f"mmac_example_{name}", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def run_quick(name: str, tmp_path: Path, capsys) -> str:
    module = load_example(name)
    assert callable(module.main)
    assert module.__doc__ and module.__doc__.strip(), f"{name} needs a header docstring"
    rc = module.main(["--quick", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert rc == 0, out
    return out


def load_saved(tmp_path: Path, stem: str) -> mmac.SimulationResult:
    assert (tmp_path / f"{stem}.npz").is_file() and (tmp_path / f"{stem}.json").is_file()
    res = mmac.load_result(tmp_path / stem)
    assert res.complete
    assert np.all(np.isfinite(res.q)) and np.all(np.isfinite(res.u))
    return res


def test_thesis_case_ii(tmp_path, capsys):
    out = run_quick("thesis_case_ii", tmp_path, capsys)
    single, multiple = (load_saved(tmp_path, f"case_II_{s}") for s in ("single", "multiple"))
    for res in (single, multiple):
        err = np.abs(res.e).max(axis=1)
        assert err[-1] < 0.3 * err[0]  # from 0.52 rad to well under 0.16 rad in the quick 6 s
    # Ch. 4.5: one switch, model 1 → 3 at the first allowed instant t = T_min
    assert [(s["from_model"], s["to_model"]) for s in multiple.switches] == [(0, 2)]
    assert multiple.switches[0]["t"] == pytest.approx(mmac.thesis.T_MIN)
    assert single.switches == [] and np.all(single.sigma == 0)
    for text in ("convergence time", "overshoot", "ISE", "peak |u|", "model 1 → 3", "final J"):
        assert text in out


def test_panda_payload(tmp_path, capsys):
    out = run_quick("panda_payload", tmp_path, capsys)
    single, multiple = (load_saved(tmp_path, f"panda_{s}") for s in ("single", "multiple"))
    assert single.q.shape[1] == 7 and multiple.J.shape[1] == 4
    # the 1.8 kg payload: the switching settles on the 2 kg guess (model 3)
    assert multiple.switches and multiple.switches[0]["to_model"] == 2 and multiple.sigma[-1] == 2
    assert np.all(single.sigma == 0)
    # switching to the better guess tracks better than the 0 kg single model
    assert multiple.ise().sum() < 0.5 * single.ise().sum()
    assert np.abs(multiple.e[-1]).max() < np.abs(single.e[-1]).max()
    assert np.abs(multiple.e).max() < 0.05  # rad, over the whole move
    # the naive box fails Assumption 3.1, the payload-frame box passes
    assert "VIOLATED" in out and "CERTIFIED" in out
    assert "switch log" in out and "model 1 → 3" in out


def test_custom_urdf(tmp_path, capsys):
    out = run_quick("custom_urdf", tmp_path, capsys)
    res = load_saved(tmp_path, "rt_loop")
    assert res.q.shape[1] == 3
    err = np.abs(res.e).max(axis=1)
    assert err[-1] < 0.1 * err[0]  # starts 0.1 off q_d(0)
    # both broken copies rejected with a URDFError naming the link
    assert out.count("URDFError:") == 2
    assert "moving link is massless" in out and "triangle inequality" in out
    assert "default parametrization" in out and "CERTIFIED" in out
