"""The real-time loop as hardware drives it (issue: hardening): jitter, missed ticks,
never a non-finite torque, the cheap accessors, the warm-up, runs that diverge at
their first tick, and recording decimation for long runs."""

from __future__ import annotations

import numpy as np
import pytest

import mmac
import mmac.thesis as th

# the thesis's model 1 starts outside its θ_D box: clipped, with a warning (docs/conventions.md#clipping)
pytestmark = pytest.mark.filterwarnings("ignore:model 1.*outside its projection box")


def test_jitter_is_accepted_and_the_state_advances_by_the_elapsed_time(thesis_robot):
    a = th.controller("I", "multiple", robot=thesis_robot)
    b = th.controller("I", "multiple", robot=thesis_robot)
    assert a.jitter == pytest.approx(0.25e-3)
    for c, late in ((a, 0.0), (b, 2e-6)):
        c.update(0.0, th.Q0, th.DQ0)
        c.update(1e-3 + late, th.Q0, th.DQ0)  # the t = t_prev + dt + 2e-6 is accepted
    assert b.loop.tick == 1 and b.loop.t == pytest.approx(1e-3 + 2e-6)
    assert not np.array_equal(a.loop.x, b.loop.x)  # advanced over 1.002 ms, not 1 ms
    with pytest.raises(mmac.ConfigurationError, match="jitter"):
        a.jitter = 0.6e-3  # a tick would be ambiguous


def test_missed_ticks_raise_or_advance_as_chosen(thesis_robot):
    c = th.controller("I", "multiple", robot=thesis_robot)
    c.update(0.0, th.Q0, th.DQ0)
    c.update(1e-3, th.Q0, th.DQ0)
    with pytest.raises(mmac.TimingError, match=r"missed 2 tick\(s\)"):  # a timing fault (still a ConfigurationError)
        c.update(4e-3, th.Q0, th.DQ0)
    with pytest.raises(mmac.TimingError, match=r"expected t=0.002, got 0.001"):  # backwards: the same tick again
        c.update(1e-3, th.Q0, th.DQ0)
    assert issubclass(mmac.TimingError, mmac.ConfigurationError)
    c.missed_ticks = "advance"
    x1, dx1 = c.loop.x.copy(), c.loop.dx.copy()
    c.update(4e-3, th.Q0, th.DQ0)
    assert c.loop.tick == 4
    # two-step Adams–Bashforth over the elapsed 3 ms, clipped to the box
    lo, hi = c.state_bounds()
    assert np.all(c.loop.x >= lo) and np.all(c.loop.x <= hi)
    assert not np.array_equal(c.loop.x, x1) and not np.array_equal(c.loop.dx, dx1)
    with pytest.raises(mmac.ConfigurationError, match="missed_ticks"):
        c.missed_ticks = "skip"


def test_a_missed_tick_never_overwrites_the_last_derivative(thesis_robot):
    """update()'s derivative buffers alternate by call: after a missed tick (even tick
    parity), the Adams–Bashforth step still reads the two last derivatives."""
    c = th.controller("II", "single", robot=thesis_robot)
    c.missed_ticks = "advance"
    c.update(0.0, th.Q0, th.DQ0)
    c.update(1e-3, th.Q0, th.DQ0)
    f1 = c.loop.dx.copy()
    c.update(3e-3, th.Q0, th.DQ0)
    np.testing.assert_array_equal(c.loop.dx_prev, f1)


def test_a_non_finite_torque_never_leaves_update(thesis_robot):
    """K0 = 1e308 gave u = [inf, 1.5e308] and q = 1e308 gave [nan, nan]: update() raises
    Diverged naming the time and the model instead."""
    models = [mmac.AdaptiveModel(*th.MODELS[1], s_hat=th.S_HAT0, **dict(th.GAINS, K0=1e308))]
    c = mmac.AdaptiveController(th.parametrization(thesis_robot), models, theta_D_bounds=th.THETA_D_BOUNDS,
                                trajectory=th.trajectory("I"))
    with pytest.raises(mmac.Diverged, match="torque is not finite.*model 1") as err:
        c.update(0.0, th.Q0, th.DQ0)
    assert err.value.signal == "u" and err.value.t == 0.0
    c = th.controller("I", "single", robot=thesis_robot)
    with pytest.raises(mmac.Diverged, match="not finite"):
        for k in range(3):
            c.update(k * 1e-3, [1e308, 1e308], [0.0, 0.0])


def test_cheap_accessors(thesis_robot):
    c = th.controller("I", "multiple", robot=thesis_robot)
    c.update(0.0, th.Q0, th.DQ0)
    assert c.sigma == c.active_model == c.state.sigma == 0
    theta, theta_D, theta_C = c.estimates()
    st = c.state
    np.testing.assert_array_equal(theta, st.theta[0])
    np.testing.assert_array_equal(theta_D, st.theta_D[0])
    np.testing.assert_array_equal(theta_C, st.theta_C[0])
    with pytest.raises(ValueError):
        theta[0] = 1.0  # read-only views of the state
    np.testing.assert_array_equal(c.estimates(2)[0], st.theta[2])


def test_warm_up_leaves_the_controller_as_built(thesis_robot):
    """The constructor's warm-up runs on a copy and touches only scratch: a warmed-up
    controller gives the same run, bit for bit, as before the warm-up existed (the
    stored digests check that too)."""
    c = th.controller("I", "multiple", robot=thesis_robot)
    assert c.loop.t is None and c.loop.tick == -1 and c.sigma == 0 and c.log == []
    np.testing.assert_array_equal(c.loop.x, c.initial_state())
    u1 = c.update(0.0, th.Q0, th.DQ0)
    c.warm_up()  # mid-run: the copy only
    assert c.loop.tick == 0
    d = th.controller("I", "multiple", robot=thesis_robot)
    np.testing.assert_array_equal(d.update(0.0, th.Q0, th.DQ0), u1)


@pytest.mark.parametrize("method", ["rk4", "sampled"])
@pytest.mark.parametrize("how", ["K0", "estimates", "q0"])
def test_a_run_diverging_at_its_first_tick_is_diverged_with_a_partial_result(thesis_robot, tmp_path, method, how):
    """K0 = 1e308, estimates 1e300 or q0 = 1e300 stopped the run with IndexError before;
    now Diverged, and the empty partial result has metrics and is saved."""
    gains = dict(th.GAINS, K0=1e308) if how == "K0" else th.GAINS
    theta = np.array(th.MODELS[1][0]) * (1e300 if how == "estimates" else 1.0)
    models = [mmac.AdaptiveModel(theta, th.MODELS[1][1], th.MODELS[1][2], s_hat=th.S_HAT0, **gains)]
    c = mmac.AdaptiveController(th.parametrization(thesis_robot), models, theta_D_bounds=th.THETA_D_BOUNDS,
                                trajectory=th.trajectory("I"))
    q0 = [1e300, 0.0] if how == "q0" else th.Q0
    with pytest.raises(mmac.Diverged) as err:
        mmac.simulate(thesis_robot, c, c.trajectory, q0, th.DQ0, t_final=0.1, dt=1e-3, method=method,
                      save_path=tmp_path / "run")
    partial = err.value.partial
    assert partial.t.size <= 1 and not partial.complete
    m = partial.metrics()
    assert m["status"].startswith("failed") and m["t_end"] in (None, 0.0)
    back = mmac.load_result(tmp_path / "run")
    assert back.t.size == partial.t.size and set(back.signals) == set(partial.signals)


def test_recording_decimation_and_the_up_front_memory_check(thesis_robot, monkeypatch):
    c = th.controller("I", "multiple", robot=thesis_robot)
    full = mmac.simulate(thesis_robot, c, c.trajectory, th.Q0, th.DQ0, t_final=0.5, dt=1e-3)
    thin = mmac.simulate(thesis_robot, c, c.trajectory, th.Q0, th.DQ0, t_final=0.5, dt=1e-3, record_every=7)
    assert thin.t.size == 500 // 7 + 2 and thin.t[-1] == full.t[-1] and thin.info["record_every"] == 7
    keep = np.r_[np.arange(0, 501, 7), 500]
    np.testing.assert_array_equal(thin.q, full.q[keep])  # the loop is the same; only fewer instants are kept
    np.testing.assert_array_equal(thin.theta, full.theta[keep])
    assert thin.switches == full.switches
    from mmac import simulation

    per = simulation.recording_bytes(c, 1)
    assert per > 8 * c.state_size
    monkeypatch.setattr(simulation, "_available_memory", lambda: 100 * per)
    with pytest.raises(mmac.ConfigurationError, match=r"record_every=\d+") as err:
        mmac.simulate(thesis_robot, c, c.trajectory, th.Q0, th.DQ0, t_final=3600.0, dt=1e-3)
    assert "GiB" in str(err.value)


@pytest.mark.parametrize("craft, needle", [
    (lambda a, m: a.__setitem__("t", a["t"][::-1].copy()), "strictly increasing"),
    (lambda a, m: a.__setitem__("sigma", np.array(["1"] * a["t"].size)), "dtype"),
    (lambda a, m: a.__setitem__("sigma", np.full(a["t"].size, np.nan)), "sigma has shape"),
    (lambda a, m: a.__setitem__("sigma", np.full(a["t"].size, 7)), "model indices outside"),
    (lambda a, m: a.__setitem__("q", a["q"][:, :1].copy()), "expected"),
    (lambda a, m: a.__setitem__("theta", a["theta"][:-1].copy()), "signal 'theta' has shape"),
    (lambda a, m: m["info"].__setitem__("N", 10**8), "does not match its per-model signals"),
    (lambda a, m: m["info"].__setitem__("N", "3"), "does not match"),
    (lambda a, m: m.__setitem__("signals", ["theta"]), "'signals' must map"),
])
def test_load_result_validates_what_it_reads(thesis_robot, tmp_path, craft, needle):
    """A crafted result file (time running backwards, σ as strings or NaN or out of range,
    shapes that disagree, a bogus N) is refused by load_result with an MmacError naming
    the entry, before any replay or plot reads it."""
    import json

    c = th.controller("I", "multiple", robot=thesis_robot)
    npz, js = mmac.simulate(thesis_robot, c, c.trajectory, th.Q0, th.DQ0, t_final=0.05, dt=1e-3).save(tmp_path / "r")
    with np.load(npz) as data:
        arrays = {k: data[k] for k in data.files}
    meta = json.loads(js.read_text())
    craft(arrays, meta)
    np.savez(npz, **arrays)
    js.write_text(json.dumps(meta))
    with pytest.raises(mmac.MmacError, match=needle):
        mmac.load_result(tmp_path / "r")


def _compiled_overloads() -> int:
    """How many compiled signatures mmac's numba dispatchers hold (one more = one compiled or loaded)."""
    import sys

    from numba.core.dispatcher import Dispatcher

    seen = {id(d): d for name, mod in list(sys.modules.items()) if name.startswith("mmac") and mod is not None
            for d in vars(mod).values() if isinstance(d, Dispatcher)}
    return sum(len(d.overloads) for d in seen.values())


@pytest.mark.parametrize("integrator", ["ab2", "rk4"])
@pytest.mark.parametrize("scheme", ["single", "multiple"])
def test_no_tick_after_construction_compiles_or_loads_code(thesis_robot, scheme, integrator):
    """Issue 20, item 1, mmac's part of it: after the constructor, the ticks up to and past
    the first switching decision (tick round(T_min / dt), which cost 3.4 ms when it loaded
    code; the first tick 21–37 ms) compile or load no numba signature, under either
    integrator chosen after it. (What the ticks ask of the kernel, page faults and waits,
    the bench counts: docs/performance.md.)"""
    c = th.controller("I", scheme, robot=thesis_robot)
    c.integrator = integrator
    meas = [(th.Q0 + 0.01 * np.sin(1e-3 * k), th.DQ0 + 0.01 * np.cos(1e-3 * k)) for k in range(2 * c.dwell_ticks + 20)]
    loaded = _compiled_overloads()
    for k, (q, dq) in enumerate(meas):
        c.update(k * c.dt, q, dq)
    assert c.loop.tick == len(meas) - 1
    assert _compiled_overloads() == loaded, "a tick compiled or loaded a numba signature"
