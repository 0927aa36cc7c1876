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
    # ŝ(0) = 0: the applied model's θ_D does not move (3.41)–(3.42); ŝ(0) ≠ 0 moves it (a little)
    with_s_hat = load_saved(tmp_path, "panda_single_s_hat")
    (row,) = [ln.split() for ln in out.splitlines() if ln.strip().startswith("θ_D mass coordinate's change")]
    assert row[-2] == "+0.00e+00"  # the single model's; the switched run's applied model follows
    assert "change +0.00e+00 kg" in line_of(out, "ŝ(0) = 0, single model")
    assert float(line_of(out, "ŝ(0) = 0.1·1, single model").split("change ")[1].split()[0]) != 0.0
    assert np.ptp(single.theta_D[:, 0], axis=0).max() == 0.0 and np.ptp(single.theta_C[:, 0], axis=0).max() == 0.0
    assert np.ptp(with_s_hat.theta_D[:, 0], axis=0).max() > 0.0
    np.testing.assert_array_equal(with_s_hat.s_hat[0, 0], 0.1)
    assert (tmp_path / "panda_overlay.png").is_file()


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


def test_thesis_case_i(tmp_path, capsys):
    out = run_quick("thesis_case_i", tmp_path, capsys)
    single, multiple = (load_saved(tmp_path, f"case_I_{s}") for s in ("single", "multiple"))
    # Ch. 4.5: σ goes 1 → 3 once, at the first allowed instant t = T_min
    assert [(s["from_model"], s["to_model"]) for s in multiple.switches] == [(0, 2)]
    assert multiple.switches[0]["t"] == pytest.approx(mmac.thesis.T_MIN)
    assert single.switches == [] and np.all(single.sigma == 0)
    for res in (single, multiple):
        err = np.abs(res.e).max(axis=1)
        assert err[-1] < 0.05 * err[0]  # from 2.6 rad to well under 0.13 rad in the quick 4 s
    # the Case I figures (and only those), from the two runs
    assert sorted(p.name for p in (tmp_path / "figures").iterdir()) == sorted(
        [f"figure_{n}.png" for n in ("3_1", "3_2", "3_3", "4_1", "4_2", "4_3", "4_4")]
        + [f"{k}.png" for k in ("tracking_I_single", "torque_I_single", "tracking_I_multiple", "torque_I_multiple",
                                "costs_I", "overlay_I")])
    for text in ("Case I, single model", "Case I, multiple models", "thesis:", "model 1 → 3", "claims reproduced"):
        assert text in out


def test_panda_sinusoid(tmp_path, capsys):
    out = run_quick("panda_sinusoid", tmp_path, capsys)
    res = load_saved(tmp_path, "panda_sinusoid")
    assert res.q.shape[1] == 7 and res.J.shape[1] == 3
    assert np.abs(res.e).max() < 0.05  # rad: it tracks, starting at rest on q_d(0)
    assert np.max(np.diff(res.V, axis=0)) <= 1e-9 * np.abs(res.V).max()  # Lemma 4.1, plant inside the class
    assert "CERTIFIED" in out and "inside the box" in out and "switch log" in out
    for kind in ("tracking", "joints", "torque", "theta", "theta_D_C", "switching", "costs"):
        assert (tmp_path / f"panda_sinusoid_{kind}.png").is_file()


def test_panda_sinusoid_is_the_panda_config():
    """examples/panda.toml builds the example's controller: same models, gains and box."""
    from mmac.config import load_config

    module = load_example("panda_sinusoid")
    cfg = load_config(EXAMPLES / "panda.toml", t_final=0.1)
    lo, hi = cfg.theta_D_bounds
    half = module.BOX["relative"] * np.abs(cfg.par.theta_D) + module.BOX["absolute"]
    np.testing.assert_allclose(lo, cfg.par.theta_D - half)
    np.testing.assert_allclose(hi, cfg.par.theta_D + half)
    labels, models = module.make_models(cfg.par, lo, hi, cfg.controller.K0[0])
    assert tuple(labels) == cfg.labels
    _, theta, theta_D, theta_C, _ = cfg.controller.unpack(cfg.controller.initial_state())
    np.testing.assert_array_equal(theta, [m.theta for m in models])
    np.testing.assert_array_equal(theta_D, [m.theta_D for m in models])
    np.testing.assert_array_equal(theta_C, [m.theta_C for m in models])
    K0 = np.diag(module.GAINS["kappa"] * np.diag(cfg.robot.mass_matrix(module.Q_READY)))
    np.testing.assert_allclose(cfg.controller.K0[0], K0)


def line_of(out: str, start: str) -> str:
    """The one printed line that starts (after indentation) with ``start``."""
    (line,) = [ln for ln in out.splitlines() if ln.strip().startswith(start)]
    return line


def test_ur5_payload(tmp_path, capsys):
    out = run_quick("ur5_payload", tmp_path, capsys)
    module = sys.modules["mmac_example_ur5_payload"]
    single, multiple = (load_saved(tmp_path, f"ur5_{s}") for s in ("single", "multiple"))
    assert single.q.shape[1] == 6 and multiple.J.shape[1] == 3 and single.J.shape[1] == 1
    # the 1.5 kg payload: the switched models track better than the 0 kg single model
    assert multiple.ise().sum() < 0.5 * single.ise().sum()
    assert multiple.switches and multiple.switches[0]["to_model"] != 0
    assert "CERTIFIED" in out and "inside the box" in out and "payload implied" in out
    assert (tmp_path / "ur5_multiple_switching.png").is_file() and not (tmp_path / "ur5_single_switching.png").exists()
    for kind in ("joints", "torque", "theta"):
        assert (tmp_path / f"ur5_single_s_hat_{kind}.png").is_file()
    assert (tmp_path / "ur5_multiple_costs.png").is_file() and (tmp_path / "ur5_overlay.png").is_file()
    # ŝ(0) = 0: θ_D and θ_C of the single model stay put (3.41)–(3.42), (3.19)–(3.20); ŝ(0) = 0.1·1 moves them
    with_s_hat = load_saved(tmp_path, "ur5_single_s_hat")
    np.testing.assert_array_equal(with_s_hat.s_hat[0, 0], 0.1)
    assert np.ptp(single.theta_D[:, 0], axis=0).max() == 0.0 and np.ptp(single.theta_C[:, 0], axis=0).max() == 0.0
    assert np.ptp(with_s_hat.theta_D[:, 0], axis=0).max() > 0.0 and np.ptp(with_s_hat.theta_C[:, 0], axis=0).max() > 0.0
    (row,) = [ln.split() for ln in out.splitlines() if ln.strip().startswith("θ_D mass entry's change")]
    assert row[-2] == "+0.00e+00"  # the single model's; the switched run's applied model follows
    assert "change +0.00e+00 kg" in line_of(out, "ŝ(0) = 0, single model")
    assert float(line_of(out, "ŝ(0) = 0.1·1, single model").split("change ")[1].split()[0]) > 0.0
    assert with_s_hat.t[-1] == pytest.approx(module.S_HAT_HORIZON)  # the ŝ(0) run is short: ŝ has decayed by then


def test_ur5_payload_is_the_ur5_config():
    """examples/ur5.toml is the example's switched run (same box, models and plant)."""
    from mmac.config import load_config

    module = load_example("ur5_payload")
    cfg = load_config(EXAMPLES / "ur5.toml", t_final=0.1, dt=2e-3)
    thetas, lo, hi = module.guess_box(cfg.par, cfg.robot)
    np.testing.assert_allclose(cfg.theta_D_bounds[0], lo)
    np.testing.assert_allclose(cfg.theta_D_bounds[1], hi)
    ctrl = module.controller(cfg.par, cfg.robot, thetas, (lo, hi), dt=2e-3)
    np.testing.assert_array_equal(ctrl.initial_state(), cfg.controller.initial_state())
    np.testing.assert_allclose(ctrl.K0, cfg.controller.K0)
    plant = cfg.robot.with_payload(1.5, com=module.TRUE_COM, inertia=1.5 * module.CUBE**2 / 6 * np.eye(3))
    np.testing.assert_allclose(plant.dynamic_parameters(), cfg.plant.dynamic_parameters())
