"""Benchmark of the real-time tick and of a thesis simulation (the performance issue).

Prints a table and optionally writes JSON (``--json FILE``) with

- ``tick_us``: median µs of one ``AdaptiveController.update()`` over ``--ticks``
  ticks (after warm-up) along a moving trajectory, for ``thesis_2link`` at N ∈ {1, 3}
  and ``panda`` (fingers locked) at N ∈ {1, 3, 8},
  and ``panda_physical`` at N = 8 (θ_D physically consistent, docs/physical.md);
- ``irreducible_us``: same layout; the median µs, measured in the same run, of just
  the Pinocchio calls one tick makes (:meth:`mmac.regressors.LinkRegressor.fill`):
  the 3 nv + 1 ``computeJointTorqueRegressor`` calls with the Coriolis basis (for
  nv ≤ ``BATCH_MAX_NV`` two: one on the model of 3 nv copies, and gravity), or
  nv + 3 + 2 N when each model's Coriolis regressor replaces the basis (N + 3 < nv);
- ``thesis_mm_case1_wall_s``: the median wall time of ``--runs`` (3) runs of
  ``mmac.thesis.run("I", "multiple")`` at its default settings (each in
  ``thesis_mm_case1_wall_runs_s``), and ``thesis_mm_case1_error_rad``: that run's max |Δq| against
  the same run at a quarter of its step (sampled at the coarse run's ticks);
- ``thesis_mm_case1_floor_s``: the same run's Pinocchio calls (as the run makes them)
  and its RK4 stage arithmetic alone, without the controller's algebra;
- ``integrator_tick_us``: thesis arm N = 3 and Panda N = 8, the median tick under each
  ``Controller.integrator`` ("ab2", "rk4") timed in alternating blocks, and their ratio;
- ``latency``: every tick's latency over ``--latency-ticks`` (10 000) ticks of a freshly
  built controller, thesis arm N = 3 and Panda N = 8: median, p99, p99.9, max, the ticks
  above 3× the median, the first tick and the first switching decision, and the same
  tail figures of the machine's floor, a busy-wait as long as the median tick measured
  interleaved with the ticks, of each tick's own thread CPU time and of one evaluation
  replayed (the same work every time), and the ticks that took a page fault, waited or
  were preempted (:func:`latency_figures`);
- ``slotine_li_tick_us``, ``slotine_li_irreducible_us``: the median µs of one
  ``SlotineLi.update()`` on the Panda (fingers locked, default parametrization: m = 51)
  along the same moving measurements, and of its 3 Pinocchio calls alone (Y(q, q̇, v, v̇)
  by polarization: 2 zero-gravity regressors and W_g);
- ``grid27_tick_us``: the Panda's median tick with the two-layer grid of Ch. 5.2, 3 initial
  estimates × 3 K0 × 3 Γ = 27 models (``mmac.model_grid``);
- ``per_model_slope``: the Panda's median tick at N in ``--slope-models`` (1 4 16 32 64)
  and the fitted line, µs per model and intercept;
- ``sweep`` (with ``--sweep RUNS``): :func:`sweep_scale`, mmac sweep's runs per minute on
  1 and 2 workers, the parallel efficiency, the scheduler's cost per task and the Panda estimate;
- ``machine``: CPU, cores, Python, pin, numpy and numba versions.

Figures only; nothing is asserted (no timed assertions live in the test suite).

    python benchmarks/bench.py [--json FILE] [--ticks 2000] [--skip-run] [--runs 3] [--skip-grid]
                               [--slope-models N ...]
                               [--arm ROBOT ... [--lock JOINT ...] [--models N ...]] [--sweep RUNS]

``--arm`` adds your arm (a robot name or a URDF path, default parametrization, N
models with perturbed estimates) to the table and the JSON.
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import platform
import resource
import statistics
import sys
import time
import warnings

import numba
import numpy as np
import pinocchio as pin

import mmac
import mmac.thesis as th

ARMS = {"thesis_2link": ((), (1, 3)), "panda": (("panda_finger_joint1", "panda_finger_joint2"), (1, 3, 8))}


def _cpu() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine() -> dict:
    return {
        "cpu": _cpu(),
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "pin": pin.__version__,
        "numpy": np.__version__,
        "numba": numba.__version__,
        "platform": platform.platform(),
    }


def _median_us(samples: list[float]) -> float:
    return 1e6 * statistics.median(samples)


def _trajectory(robot) -> mmac.Sinusoid:
    """The bench's desired motion: a sinusoid about the middle of the joint ranges."""
    q0 = 0.5 * (robot.lower + robot.upper) if np.all(np.isfinite(robot.lower)) else np.zeros(robot.nv)
    return mmac.Sinusoid(q0, 0.3, 1.5)


def _measurements(traj, dt: float, ticks: int) -> list:
    """(q, q̇) a loop would measure at ticks 0 … ticks−1: the desired motion plus a slowly
    varying offset."""
    meas = []
    for k in range(ticks):
        qd, dqd, _ = traj(k * dt)
        meas.append((qd + 0.02 * np.sin(3.0 * k * dt), dqd + 0.06 * np.cos(3.0 * k * dt)))
    return meas


def _update_seconds(ctrl, meas) -> list[float]:
    """Seconds of each ``ctrl.update()`` along ``meas``, from tick 0."""
    samples = []
    for k, (q, dq) in enumerate(meas):
        t0 = time.perf_counter()
        ctrl.update(k * ctrl.dt, q, dq)
        samples.append(time.perf_counter() - t0)
    return samples


def _controller(name: str, robot, N: int, physical: bool = False, T_min: float | None = None):
    if name == "thesis_2link":
        par = th.parametrization(robot)
        base = th.models("I", "multiple")
        models = [base[i % len(base)] for i in range(N)]
        with warnings.catch_warnings():  # θ_D(0) of the thesis's models 1 and 2 is clipped into (3.51), as in mmac.thesis
            warnings.filterwarnings("ignore", message="model .* outside its projection box")
            return mmac.AdaptiveController(par, models, Lambda=th.LAMBDA, theta_D_bounds=th.THETA_D_BOUNDS, lam=th.LAM,
                                           T_min=th.T_MIN, dt=1e-3)
    par = mmac.parametrize(robot, D="links" if physical else None)
    rng = np.random.default_rng(N)
    models = [mmac.AdaptiveModel(par.theta * (1 + 0.1 * rng.standard_normal(par.m)), par.theta_D, par.theta_C,
                                 s_hat=np.full(robot.nv, 0.05), Gamma=1.0, Gamma_D=0.01, Gamma_C=0.01)
              for _ in range(N)]
    return mmac.AdaptiveController(par, models, dt=1e-3, theta_D_physical=physical,
                                   **({} if T_min is None else {"T_min": T_min}))


def tick_figures(name: str, locks, N: int, ticks: int, physical: bool = False) -> tuple[float, float]:
    """(median update() µs, median µs of the tick's Pinocchio calls alone); ``physical``:
    θ_D in link parameters kept physically consistent (docs/physical.md)."""
    robot = mmac.load_robot(name, locked_joints=locks)
    ctrl = _controller(name, robot, N, physical)
    traj = _trajectory(robot)
    ctrl.reset(trajectory=traj)
    meas = _measurements(traj, ctrl.dt, ticks + 200)
    tick = _median_us(_update_seconds(ctrl, meas)[200:])

    # the same Pinocchio calls the tick makes, nothing else: LinkRegressor.fill's call
    # table (its arguments made once, as the tick uses them) with the Coriolis basis,
    # batched into one call on the copies model for nv ≤ BATCH_MAX_NV, or with each
    # model's Coriolis regressor (N + 3 < nv: the table for v, then that of the N ŝ_(i))
    reg = ctrl.workspace.regressor
    call = pin.computeJointTorqueRegressor
    basis = ctrl._coriolis_basis
    if basis and reg._batch is not None:
        big, bd, Q, V, A, Qc, Vc = reg._batch[:7]
    else:
        tables = [reg._table(robot.nv, "step")] if basis else [reg._table(1, "step"), reg._table(N, "models")]
        calls = [c for table in tables for c in table[1]]
    s_hat = np.full((N, robot.nv), 0.05)
    samples = []
    for q, dq in meas:
        qp = robot.configuration(q)
        if basis and reg._batch is not None:
            Qc[...] = qp
            np.add(dq, np.vstack((reg._eye, -reg._eye)), out=Vc)
            t0 = time.perf_counter()
            call(big, bd, Q, V, A)
            call(reg._model, reg._data, qp, reg._zero, reg._zero)
            samples.append(time.perf_counter() - t0)
            continue
        for (V, *_), B in zip(tables, [reg._eye] if basis else [dq[None], s_hat]):  # the polarization's velocities, as fill() sets them
            np.add(dq, np.vstack((B, -B)), out=V)
        t0 = time.perf_counter()
        for _, model, data, v, a in calls:
            call(model, data, qp, v, a)
        samples.append(time.perf_counter() - t0)
    return tick, _median_us(samples[200:])


def _spin(seconds: float) -> None:
    """Busy-wait ``seconds`` on the clock alone: a tick that does no work."""
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        pass


def _tail(us: np.ndarray) -> dict:
    med = float(np.median(us))
    return {"median_us": round(med, 1), "p99_us": round(float(np.percentile(us, 99)), 1),
            "p999_us": round(float(np.percentile(us, 99.9)), 1), "max_us": round(float(us.max()), 1),
            "max_over_median": round(float(us.max()) / med, 2), "over_3x_median": int(np.sum(us > 3.0 * med))}


def integrator_figures(name: str, locks, N: int, ticks: int) -> dict:
    """Median update() µs under each :attr:`mmac.Controller.integrator` ("ab2": one
    evaluation a tick; "rk4": four), two controllers timed in alternating blocks of 100
    ticks along the same measurements (one machine, one run: the ratio is the figure)."""
    robot = mmac.load_robot(name, locked_joints=locks)
    traj = _trajectory(robot)
    ctrls = {}
    for integrator in ("ab2", "rk4"):
        c = _controller(name, robot, N)
        c.integrator = integrator
        c.reset(trajectory=traj)
        c.warm_up()
        ctrls[integrator] = c
    meas = _measurements(traj, 1e-3, ticks + 200)
    samples = {k: [] for k in ctrls}
    for start in range(0, len(meas), 100):
        for integrator, c in ctrls.items():
            for k in range(start, min(start + 100, len(meas))):
                q, dq = meas[k]
                t0 = time.perf_counter()
                c.update(k * c.dt, q, dq)
                samples[integrator].append(time.perf_counter() - t0)
    out = {k: round(_median_us(v[200:]), 1) for k, v in samples.items()}
    out["ratio"] = round(out["rk4"] / out["ab2"], 2)
    return out


def latency_figures(name: str, locks, N: int, ticks: int = 10_000) -> dict:
    """Every tick's latency over ``ticks`` update() calls of a freshly built controller (its
    constructor warms it up; nothing else is run before): median, p99, p99.9 and max µs,
    how many ticks took more than 3× the median, the first tick and the first switching
    decision (tick round(T_min / dt)).

    A hard real-time loop needs the max within a small multiple of the median, and so
    does the machine under it: ``floor`` gives the same figures, measured interleaved
    with the ticks (tick, then floor sample, in turn), for a busy-wait on the clock as
    long as the tick's median. What the floor shows (preemption, timer interrupts, a
    shared VM's steal) is the machine's, not mmac's. A stall of mmac's own (compiled
    code loaded, work done at some ticks only) comes back at the same tick in every run:
    ``recurring`` counts the ticks above 3× the median in both of two fresh runs, beside
    the count two independent runs share by chance. ``cpu`` gives the figures of each
    tick's own CPU time (the thread's clock, ``time.thread_time_ns``): the time the
    thread was preempted, or its virtual CPU stolen by the host (when the guest kernel
    accounts steal), is not in it, while a stall of mmac's own (a page fault, a lock, a
    compilation, work at some ticks only) is. ``kernel`` counts, from the thread's
    ``getrusage`` read around each tick, the ticks that took a page fault, that waited
    (a voluntary context switch: a lock, a read, a sleep) or that the guest kernel
    preempted, and the slow ticks (above 3× the median) with none of these. ``replayed``
    gives the tail figures of one evaluation (the law at a fixed (t, q, q̇, x) of tick 50,
    into the same output arrays) repeated, interleaved with the ticks: the same code on
    the same data every time, so what its tail shows is not work that varies by tick."""
    robot = mmac.load_robot(name, locked_joints=locks)
    traj = _trajectory(robot)
    dt = 1e-3
    meas = _measurements(traj, dt, ticks)

    def fresh():
        ctrl = _controller(name, robot, N, T_min=None if name == "thesis_2link" else 0.5)
        ctrl.reset(trajectory=traj)
        ctrl.warm_up()  # the bench binds its trajectory after construction: warm it for that kind
        return ctrl

    lengths = _update_seconds(fresh(), meas[:300])  # the floor's duration: the median tick of a twin
    floor_s = float(np.median(lengths[len(lengths) // 3:]))
    twin = fresh()
    for k in range(51):
        twin.update(k * dt, *meas[k])
    fixed = (50 * dt, *meas[50], twin.loop.x.copy())
    fixed_out = (np.empty(twin.nv), np.empty(twin.state_size))
    runs = []
    for _ in range(2):
        ctrl = fresh()
        samples, floor, cpu, replayed = np.empty(ticks), np.empty(ticks), np.empty(ticks), np.empty(ticks)
        events = np.empty((ticks, 3))  # per tick: page faults, voluntary and involuntary context switches
        for k in range(ticks):
            q, dq = meas[k]
            r0 = resource.getrusage(resource.RUSAGE_THREAD)
            c0 = time.thread_time_ns()
            t0 = time.perf_counter()
            ctrl.update(k * dt, q, dq)
            t1 = time.perf_counter()
            c1 = time.thread_time_ns()
            r1 = resource.getrusage(resource.RUSAGE_THREAD)
            t2 = time.perf_counter()
            _spin(floor_s)
            t3 = time.perf_counter()
            twin.evaluate(*fixed, out=fixed_out)
            replayed[k] = time.perf_counter() - t3
            samples[k], floor[k], cpu[k] = t1 - t0, t3 - t2, 1e-9 * (c1 - c0)
            events[k] = (r1.ru_minflt + r1.ru_majflt - r0.ru_minflt - r0.ru_majflt,
                         r1.ru_nvcsw - r0.ru_nvcsw, r1.ru_nivcsw - r0.ru_nivcsw)
        runs.append((1e6 * samples, 1e6 * floor, ctrl.dwell_ticks, 1e6 * cpu, events, 1e6 * replayed))
    us, floor_us, switch_tick, cpu_us, events, replayed_us = runs[0]
    out = _tail(us)
    out["cpu"] = _tail(cpu_us)
    out["replayed"] = _tail(replayed_us)
    hit = events > 0
    is_slow = us > 3.0 * np.median(us)
    out["kernel"] = {"page_fault_ticks": int(hit[:, 0].sum()), "waiting_ticks": int(hit[:, 1].sum()),
                     "preempted_ticks": int(hit[:, 2].sum()), "slow_ticks_preempted": int((is_slow & hit[:, 2]).sum()),
                     "slow_ticks_without_any": int((is_slow & ~hit.any(axis=1)).sum())}
    slow = [set(np.nonzero(r[0] > 3.0 * np.median(r[0]))[0].tolist()) for r in runs]
    out.update(first_us=round(float(us[0]), 1), first_decision_us=round(float(us[switch_tick]), 1) if switch_tick < ticks else None, ticks=ticks,
               floor=_tail(floor_us),
               recurring={"slow_in_both": sorted(slow[0] & slow[1]),
                          "by_chance": round(len(slow[0]) * len(slow[1]) / ticks, 2)})
    return out


def slotine_li_figures(ticks: int) -> tuple[float, float]:
    """(median ``SlotineLi.update()`` µs, median µs of its 3 Pinocchio calls alone) on the Panda."""
    robot = mmac.load_robot("panda", locked_joints=ARMS["panda"][0])
    par = mmac.parametrize(robot)
    rng = np.random.default_rng(0)
    ctrl = mmac.control.SlotineLi(par, theta=par.theta * (1 + 0.1 * rng.standard_normal(par.m)), Gamma=1.0, K_D=10.0,
                                  Lambda=5.0, theta_bounds=(par.theta - np.abs(par.theta) - 1.0, par.theta + np.abs(par.theta) + 1.0))
    traj = _trajectory(robot)
    ctrl.reset(trajectory=traj)
    meas = _measurements(traj, ctrl.dt, ticks + 200)
    tick = _median_us(_update_seconds(ctrl, meas)[200:])
    # the same 3 calls, their arguments made beforehand
    calls = ctrl.calls
    call = pin.computeJointTorqueRegressor
    samples = []
    for q, dq in meas:
        w, a = dq + 0.1, 0.2 * dq
        t0 = time.perf_counter()
        call(calls.model0, calls.data0[0], q, w, a)
        call(calls.model0, calls.data0[1], q, dq, -a)
        call(calls.model, calls.data, q, calls.zero, calls.zero)
        samples.append(time.perf_counter() - t0)
    return tick, _median_us(samples[200:])
def _timed_ticks(ctrl, robot, ticks: int) -> float:
    """Median µs of ``ctrl.update()`` along a moving trajectory (after 200 warm-up ticks)."""
    traj = _trajectory(robot)
    ctrl.reset(trajectory=traj)
    ctrl.warm_up()
    return _median_us(_update_seconds(ctrl, _measurements(traj, ctrl.dt, ticks + 200))[200:])


def grid_tick_us(ticks: int) -> float:
    """The Panda's tick with the two-layer grid of Ch. 5.2 (:func:`mmac.model_grid`): 3 initial
    estimates θ(0) × 3 K0 × 3 Γ, 27 models (target of the issue: ≤ 200 µs)."""
    robot = mmac.load_robot("panda", locked_joints=ARMS["panda"][0])
    par = mmac.parametrize(robot)
    base = mmac.AdaptiveModel(par.theta, par.theta_D, par.theta_C, s_hat=np.full(robot.nv, 0.05), Gamma_D=0.01,
                              Gamma_C=0.01)
    models = mmac.model_grid(par, base=base, theta=[0.8, 1.0, 1.2], K0=[1.0, 3.0, 10.0], Gamma=[0.1, 1.0, 10.0])
    return _timed_ticks(mmac.AdaptiveController(par, models, T_min=0.05, dt=1e-3), robot, ticks)


def model_slope(ticks: int, Ns) -> dict:
    """The Panda's tick at each N of ``Ns`` and the least-squares line through them: the
    per-model cost (µs per model) and the intercept (µs)."""
    robot = mmac.load_robot("panda", locked_joints=ARMS["panda"][0])
    Ns = sorted({int(n) for n in Ns})
    us = [_timed_ticks(_controller("panda", robot, N), robot, ticks) for N in Ns]
    slope, intercept = np.polyfit(Ns, us, 1) if len(Ns) > 1 else (float("nan"), us[0])
    return {"N": Ns, "tick_us": [round(u, 1) for u in us], "slope_us_per_model": round(float(slope), 2),
            "intercept_us": round(float(intercept), 1)}


def simulation_floor_s(steps: int, dt: float) -> float:
    """Wall time of only the Pinocchio calls and the RK4 stage arithmetic of the thesis
    Case I multiple-model run (``steps`` RK4 steps, 4 evaluations each: the regressor
    calls and one ABA per evaluation, no controller algebra): what Python and Pinocchio
    cost before any of the controller's equations."""
    robot = mmac.load_robot("thesis_2link")
    ctrl = th.controller("I", "multiple", robot=robot)
    reg, n = ctrl.workspace.regressor, robot.nv
    y = np.concatenate((th.Q0, th.DQ0, ctrl.initial_state()))
    tail, zero = np.zeros(y.size - 2 * n), np.zeros(n)

    def F(y):
        q, dq = y[:n], y[n : 2 * n]
        reg.fill(q, dq)
        return np.concatenate((dq, pin.aba(robot.model, robot.data, q, dq, zero), tail))

    t0 = time.perf_counter()
    for _ in range(steps):
        k1 = F(y)
        k2 = F(y + 0.5 * dt * k1)
        k3 = F(y + 0.5 * dt * k2)
        k4 = F(y + dt * k3)
        _ = y + (dt / 6) * (k1 + 2 * (k2 + k3) + k4)  # y itself is kept: the same state every step
    return time.perf_counter() - t0


def _noop(x):
    return x


def sweep_scale(runs: int, workers=(1, 2), *, panda_t_final: float | None = None) -> dict:
    """Thesis Case I multiple-model runs per minute on a LocalCluster of 1 and 2 workers
    (``runs`` runs each, random initial estimates as in examples/sweeps/thesis_case_I_mc.toml;
    the rate is counted from the cluster being up to the last row), the parallel efficiency
    rate(n) / (n · rate(1)); per worker count the median run's own wall time, the share of
    the workers' time spent in runs (``busy``) and the load average before and after
    (the machine may be shared: a slower run at 2 workers is the cores', not the sweep's);
    the scheduler's cost per task (no-op tasks), the wall time of one
    Panda run (examples/panda.toml: a heavier hand than the model; its own t_final unless ``panda_t_final``), and from these what a
    100-worker cluster would take for 1000 draws of the Panda study (examples/sweeps/panda_payload_mc.toml, every scheme)."""
    import tempfile
    from pathlib import Path

    from dask.distributed import Client, LocalCluster

    from mmac.config import load_config
    from mmac.sweep_spec import load_sweep, with_draws
    from mmac.sweeps import read_rows, sweep

    root = Path(__file__).resolve().parent.parent
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        spec = load_sweep(root / "examples" / "sweeps" / "thesis_case_I_mc.toml")
    import dataclasses

    spec = dataclasses.replace(with_draws(spec, runs), schemes=spec.schemes[1:])  # the multiple scheme only
    out = {"runs": runs, "cpu": _cpu(), "rate_per_min": {}, "wall_s": {}, "run_median_s": {}, "busy": {}, "loadavg": {}}
    for n in workers:
        with tempfile.TemporaryDirectory() as tmp:
            up = []
            load0 = os.getloadavg()
            t0 = time.perf_counter()
            sweep(spec, out=tmp, workers=n, on_start=lambda link, up=up: up.append(time.perf_counter()))
            t1 = time.perf_counter()
            elapsed = read_rows(tmp, columns=["elapsed_s"])["elapsed_s"]
        out["wall_s"][str(n)] = round(t1 - t0, 2)
        out["rate_per_min"][str(n)] = round(60 * runs / (t1 - up[0]), 2)
        # a run's own wall time on its worker, and the share of the workers' time spent in runs
        # (1 - busy: the sweep's overhead: scheduling, worker start, building, writing rows)
        out["run_median_s"][str(n)] = round(float(np.median(elapsed)), 3)
        out["busy"][str(n)] = round(float(elapsed.sum()) / (n * (t1 - up[0])), 3)
        out["loadavg"][str(n)] = [round(x, 2) for x in (*load0, *os.getloadavg())]  # 1/5/15 min, before and after
    if len(workers) > 1:
        n = workers[-1]
        out["efficiency"] = round(out["rate_per_min"][str(n)] / (n * out["rate_per_min"][str(workers[0])]), 3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cluster = LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=":0", silence_logs=40)
    with Client(cluster) as client:
        client.gather(client.map(_noop, range(50), pure=False))  # warm-up
        t0 = time.perf_counter()
        client.gather(client.map(_noop, range(2000), pure=False))
        out["scheduler_s_per_task"] = round((time.perf_counter() - t0) / 2000, 6)
    cluster.close()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cfg = load_config(root / "examples" / "panda.toml", t_final=panda_t_final)
        cfg.simulate()  # (first-call costs)
        t0 = time.perf_counter()
        load_config(root / "examples" / "panda.toml", t_final=panda_t_final).simulate()
    per_run = time.perf_counter() - t0
    out["panda_run_s"] = round(per_run, 3)
    out["panda_t_final"] = cfg.t_final
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        schemes = len(load_sweep(root / "examples" / "sweeps" / "panda_payload_mc.toml").schemes)
    tasks = 1000 * schemes
    out["panda_schemes"] = schemes
    out["panda_1000_draws_on_100_workers_s"] = round(max(tasks * per_run / 100, tasks * out["scheduler_s_per_task"]), 1)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", metavar="FILE", help="also write the figures as JSON")
    ap.add_argument("--ticks", type=int, default=2000, help="timed ticks per configuration (default %(default)s)")
    ap.add_argument("--skip-run", action="store_true", help="skip the thesis simulation figures")
    ap.add_argument("--latency-ticks", type=int, default=10_000, help="ticks of the latency figures (default %(default)s)")
    ap.add_argument("--runs", type=int, default=3, help="timed thesis runs, the median is reported (default %(default)s)")
    ap.add_argument("--arm", action="append", default=[], metavar="ROBOT",
                    help="also measure this arm (a robot name or a URDF path; repeatable), default parametrization")
    ap.add_argument("--lock", action="append", default=[], metavar="JOINT", help="joints to lock on every --arm")
    ap.add_argument("--models", type=int, nargs="+", default=[1, 3, 8], metavar="N", help="N for every --arm (default 1 3 8)")
    ap.add_argument("--slope-models", type=int, nargs="+", default=[1, 4, 16, 32, 64], metavar="N",
                    help="N of the Panda's per-model slope (default 1 4 16 32 64)")
    ap.add_argument("--skip-grid", action="store_true", help="skip the 27-model grid and the per-model slope")
    ap.add_argument("--sweep", type=int, default=0, metavar="RUNS",
                    help="also measure mmac sweep: RUNS thesis runs on 1 and on 2 workers (minutes; default: skipped)")
    args = ap.parse_args(argv)
    arms = dict(ARMS)
    for name in args.arm:
        arms[name] = (tuple(args.lock), tuple(args.models))
    out: dict = {"tick_us": {}, "irreducible_us": {}, "machine": machine()}
    print(f"machine: {out['machine']['cpu']}, {out['machine']['cores']} cores, Python {out['machine']['python']}, "
          f"pin {out['machine']['pin']}, numpy {out['machine']['numpy']}")
    print(f"{'arm':14s} {'N':>3s} {'tick us':>9s} {'pinocchio us':>13s} {'ratio':>6s}")
    for name, (locks, Ns) in arms.items():
        out["tick_us"][name], out["irreducible_us"][name] = {}, {}
        for N in Ns:
            tick, irr = tick_figures(name, locks, N, args.ticks)
            out["tick_us"][name][str(N)] = round(tick, 1)
            out["irreducible_us"][name][str(N)] = round(irr, 1)
            print(f"{name:14s} {N:3d} {tick:9.1f} {irr:13.1f} {tick / irr:6.2f}", flush=True)
    tick, irr = tick_figures("panda", ARMS["panda"][0], 8, args.ticks, physical=True)  # bounds.theta_D.physical
    out["tick_us"]["panda_physical"], out["irreducible_us"]["panda_physical"] = {"8": round(tick, 1)}, {"8": round(irr, 1)}
    print(f"{'panda physical':14s} {8:3d} {tick:9.1f} {irr:13.1f} {tick / irr:6.2f}", flush=True)
    out["integrator_tick_us"] = {}
    for name, locks, N in (("thesis_2link", (), 3), ("panda", ARMS["panda"][0], 8)):
        f = integrator_figures(name, locks, N, args.ticks)
        out["integrator_tick_us"][f"{name}/{N}"] = f
        print(f"{name:14s} {N:3d} tick by integrator: ab2 {f['ab2']:.1f} us, rk4 {f['rk4']:.1f} us "
              f"(rk4 / ab2 = {f['ratio']:.2f}, alternating blocks)", flush=True)
    out["latency"] = {}
    print(f"{'latency':14s} {'N':>3s} {'median':>8s} {'p99':>8s} {'p99.9':>8s} {'max':>9s} {'>3×med':>7s} {'first':>8s} "
          f"{'decision':>9s}   (floor: the same for a busy-wait of the median tick, interleaved)")
    for name, locks, N in (("thesis_2link", (), 3), ("panda", ARMS["panda"][0], 8)):
        lat = latency_figures(name, locks, N, args.latency_ticks)
        out["latency"][f"{name}/{N}"] = lat
        for label, f in ((name, lat), ("  floor", lat["floor"]), ("  CPU time", lat["cpu"]), ("  replayed", lat["replayed"])):
            print(f"{label:14s} {N:3d} {f['median_us']:8.1f} {f['p99_us']:8.1f} {f['p999_us']:8.1f} {f['max_us']:9.1f} "
                  f"{f['over_3x_median']:7d}" + (f" {lat['first_us']:8.1f} {lat['first_decision_us'] or float('nan'):9.1f}" if f is lat else ""),
                  flush=True)
        kern = lat["kernel"]
        print(f"{'  kernel':14s} {N:3d} ticks with a page fault: {kern['page_fault_ticks']}, that waited: {kern['waiting_ticks']}, "
              f"preempted: {kern['preempted_ticks']} ({kern['slow_ticks_preempted']} of them slow); "
              f"slow ticks with none of these: {kern['slow_ticks_without_any']}", flush=True)
        rec = lat["recurring"]
        print(f"{'  recurring':14s} {N:3d} ticks above 3× the median in both of two fresh runs: {rec['slow_in_both'] or 'none'} "
              f"(by chance: {rec['by_chance']})", flush=True)
    sl_tick, sl_irr = slotine_li_figures(args.ticks)
    out["slotine_li_tick_us"] = {"panda": round(sl_tick, 1)}
    out["slotine_li_irreducible_us"] = {"panda": round(sl_irr, 1)}
    print(f"{'panda':14s} {'SL':>3s} {sl_tick:9.1f} {sl_irr:13.1f} {sl_tick / sl_irr:6.2f}   (Slotine–Li, m = 51)", flush=True)
    if not args.skip_grid:
        grid = grid_tick_us(args.ticks)
        out["grid27_tick_us"] = {"panda": round(grid, 1)}
        print(f"panda, two-layer grid 3 θ(0) × 3 K0 × 3 Γ (27 models): tick {grid:.1f} us (target ≤ 200)", flush=True)
        slope = model_slope(args.ticks, args.slope_models)
        out["per_model_slope"] = {"panda": slope}
        print(f"panda, tick against N: {dict(zip(slope['N'], slope['tick_us']))} us; fitted line "
              f"{slope['intercept_us']:.1f} us + {slope['slope_us_per_model']:.2f} us × N", flush=True)
    if not args.skip_run:
        th.run("I", "multiple", t_final=0.5)  # warm-up (imports, first-call costs)
        walls = []
        for _ in range(args.runs):  # the median of a few runs: this machine's timing noise is about ±5%
            t0 = time.perf_counter()
            res = th.run("I", "multiple")
            walls.append(time.perf_counter() - t0)
        wall = statistics.median(walls)
        out["thesis_mm_case1_wall_runs_s"] = [round(w, 3) for w in walls]
        dt = res.info["dt"]
        fine = th.run("I", "multiple", dt=dt / 4)
        err = float(np.abs(res.q - fine.q[::4]).max())
        out["thesis_mm_case1_wall_s"] = round(wall, 3)
        out["thesis_mm_case1_error_rad"] = err
        out["thesis_mm_case1_dt_s"] = dt
        floor = simulation_floor_s(len(res.t) - 1, dt)
        out["thesis_mm_case1_floor_s"] = round(floor, 3)
        print(f"thesis Case I, multiple models, 20 s simulated at dt = {dt * 1e3:g} ms: {wall:.2f} s wall "
              f"(median of {', '.join(f'{w:.2f}' for w in walls)}); "
              f"max |Δq| against dt/4: {err:.2e} rad")
        print(f"  the same run's Pinocchio calls and RK4 stage arithmetic alone (no controller algebra): {floor:.2f} s")
    if args.sweep:
        sw = out["sweep"] = sweep_scale(args.sweep)
        print(f"mmac sweep, thesis Case I multiple: {sw['rate_per_min']['1']:.1f} runs/min on 1 worker, "
              f"{sw['rate_per_min']['2']:.1f} on 2 (efficiency {sw['efficiency']:.2f}; a run's median "
              f"{sw['run_median_s']['1']:.2f} s and {sw['run_median_s']['2']:.2f} s, busy {sw['busy']['1']:.2f} and "
              f"{sw['busy']['2']:.2f}; load {sw['loadavg']['1'][0]:.1f} and {sw['loadavg']['2'][0]:.1f}); scheduler "
              f"{1e3 * sw['scheduler_s_per_task']:.2f} ms per task; a Panda run of {sw['panda_t_final']:g} s: "
              f"{sw['panda_run_s']:.2f} s, so 1000 draws x {sw['panda_schemes']} schemes on 100 workers: "
              f"~{sw['panda_1000_draws_on_100_workers_s']:.0f} s")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=2)
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
