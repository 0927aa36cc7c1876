"""The thesis's own parametrization and simulation scenarios (Ch. 3.4, 4.5; docs/conventions.md#reproduction-case).

The thesis arm ships as ``robots/thesis_2link.urdf`` (``load_robot("thesis_2link")``).
Its parameter vectors (3.46), (3.48), (3.49) are *declared* here as linear
combinations of Pinocchio's link parameters (inertia about the joint origin
``Izz``, first moment ``mx = m·lc``, mass ``m``); no formula of the dynamics is
written by hand: :func:`mmac.parametrize` derives Y, Y_D, Y_C from Pinocchio and
checks that the declaration parametrizes it exactly.

    θ*   = [m1 lc1² + m2 l1² + m2 lc2² + I1 + I2,  m2 lc2² + I2,  m2 l1 lc2,
            (m1 lc1 + m2 l1) g,  m2 lc2 g]                          (3.46)
         = [Izz1 + l1² m2 + Izz2,  Izz2,  l1 mx2,  g (mx1 + l1 m2),  g mx2]
    θ_D* = θ*[0:3]  (3.49),   θ_C* = [l1 mx2]  (3.48)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import ConfigurationError, ParametrizationError, check_scalar, unknown_name
from .parametrization import Parametrization, parametrize
from .robot import Robot, load_robot


def _arm_constants(robot: Robot) -> tuple[str, str, float, float]:
    """(link 1, link 2, l1, g) of a planar 2R arm, read off the Pinocchio model."""
    if robot.nv != 2 or any(j.kind == "prismatic" for j in robot.joints):
        raise ParametrizationError(f"the thesis parametrization needs a 2-link revolute arm, got {robot!r}")
    model = robot.model
    l1 = float(np.linalg.norm(model.jointPlacements[2].translation))
    g = float(np.linalg.norm(model.gravity.linear))
    link1, link2 = robot.link_names
    return link1, link2, l1, g


def parametrization(robot: Robot, *, D: str = "thesis") -> Parametrization:
    """θ*, θ_D*, θ_C* of (3.46), (3.48), (3.49) and their regressors (3.47)–(3.49).

    ``D="links"``: θ_D is instead the 20 link parameters of both links (mmac.parametrize's
    ``D="links"``, for physically consistent estimates: docs/physical.md); θ and θ_C stay (3.46), (3.48).

    Declared: each link's centre of mass lies on its axis (``my``, ``mz`` zero); the
    other link parameters do not enter the planar dynamics. On the shipped URDF this
    gives θ* = [0.3353, 0.0127, 0.0122, 11.5078, 0.4596] (3.50).
    """
    if D not in ("thesis", "links"):
        raise ConfigurationError(unknown_name("D", D, ("thesis", "links")))
    a, b, l1, g = _arm_constants(robot)
    theta_D = {
        "theta1": {f"{a}.Izz": 1.0, f"{b}.m": l1**2, f"{b}.Izz": 1.0},
        "theta2": {f"{b}.Izz": 1.0},
        "theta3": {f"{b}.mx": l1},
    }
    return parametrize(
        robot,
        zero=(f"{a}.my", f"{a}.mz", f"{b}.my", f"{b}.mz"),
        inertial=theta_D,
        gravity={"theta4": {f"{a}.mx": g, f"{b}.m": g * l1}, "theta5": {f"{b}.mx": g}},
        D="links" if D == "links" else {f"theta_D{k + 1}": c for k, c in enumerate(theta_D.values())},
        C={"theta_C": {f"{b}.mx": l1}},
    )


# ============================================================================ scenarios
#: Gains of every thesis run (Ch. 3.4; "K_d" in the text is K0, docs/conventions.md#erratum-kd).
GAINS = dict(K0=1.0, Lambda1=0.8, Gamma=10.0, Gamma_D=0.1, Gamma_C=0.1)
LAMBDA = 1.0
#: Projection box (3.51) on θ_D.
THETA_D_BOUNDS = (np.array([0.28, 0.0125, 0.0085]), np.array([0.55, 0.0410, 0.0125]))
Q0 = np.array([np.pi / 6, np.pi / 3])
DQ0 = np.array([np.pi / 4, np.pi / 4])
S_HAT0 = np.array([1.0, 1.0])  # "ṡ1(0) = 1" in Ch. 3.4 is ŝ1(0) = 1 (docs/conventions.md#erratum-s-hat-0)
LAM = 0.5  # λ of the cost (4.16), Ch. 4.5
T_MIN = 0.5  # dwell time, Ch. 4.5

#: Initial estimates (θ(0), θ_D(0), θ_C(0)) of the models (docs/conventions.md#models; the text's
#: model 2 of Cases I/II is garbled and model 3's "θ_D3(0) = 0.012" in the θ list is θ3(0):
#: docs/conventions.md#erratum-model-2, #erratum-model-3).
MODELS = {
    1: ([0.3, 0.01, 0.01, 10.0, 1.0], [0.01, 0.01, 0.01], [0.01]),
    2: ([0.1, 1.0, 1.0, 1.0, 1.0], [1.0, 1.0, 1.0], [1.0]),
    "2-III": ([1.0, 1.0, 1.0, 1.0, 1.0], [1.0, 1.0, 1.0], [1.0]),
    3: ([0.35, 0.013, 0.012, 11.0, 0.5], [0.35, 0.013, 0.012], [0.012]),
}
CASES = ("I", "II", "III")
SCHEMES = ("single", "multiple")


def trajectory(case: str):
    """Case I: set point q_d = [π, π/2]; Cases II and III: q_d = [π/3 + sin t, π/6 + cos t]."""
    from .trajectories import SetPoint, Sinusoid

    if case == "I":
        return SetPoint([np.pi, np.pi / 2])
    if case in ("II", "III"):
        return Sinusoid([np.pi / 3, np.pi / 6], [1.0, 1.0], 1.0, [0.0, np.pi / 2])
    raise ConfigurationError(unknown_name("case", case, CASES))


def models(case: str, scheme: str):
    """The AdaptiveModel list of a scenario: model 1 alone (single), or models 1, 2, 3."""
    from .control import AdaptiveModel

    if case not in CASES:
        raise ConfigurationError(unknown_name("case", case, CASES))
    if scheme not in SCHEMES:
        raise ConfigurationError(unknown_name("scheme", scheme, SCHEMES))
    keys = [1] if scheme == "single" else [1, "2-III" if case == "III" else 2, 3]
    return [AdaptiveModel(*MODELS[k], s_hat=S_HAT0, **GAINS) for k in keys]


def controller(case: str = "I", scheme: str = "multiple", *, robot: Robot | None = None, dt: float = 1e-3,
               lam: float = LAM, T_min: float = T_MIN, eps0: float = 0.0):
    """The thesis controller of a scenario (docs/conventions.md#reproduction-case), bound to its trajectory."""
    import warnings

    from .control import AdaptiveController

    robot = load_robot("thesis_2link") if robot is None else robot
    with warnings.catch_warnings():
        # θ_D(0) of models 1 and 2 lie outside (3.51): clipped by convention (docs/conventions.md#clipping)
        warnings.filterwarnings("ignore", message="model .* outside its projection box")
        return AdaptiveController(
            parametrization(robot), models(case, scheme), Lambda=LAMBDA, theta_D_bounds=THETA_D_BOUNDS,
            lam=lam, T_min=T_min, eps0=eps0, dt=dt, trajectory=trajectory(case),
        )


def run(case: str = "I", scheme: str = "multiple", *, t_final: float = 20.0, dt: float = 1e-3, method: str = "rk4",
        lam: float = LAM, T_min: float = T_MIN, eps0: float = 0.0, plant: Robot | None = None, save_path=None,
        progress=None):
    """Simulate a thesis scenario: Case "I", "II" or "III" with the "single" or "multiple" scheme.

    Every setting is the thesis's (docs/conventions.md#reproduction-case) unless overridden: the plant (default the
    shipped arm itself), the control period/RK4 step ``dt``, the horizon ``t_final``,
    the integration ``method``, and the switching settings ``lam``, ``T_min``, ``eps0``.
    ``progress(t, t_final)`` is passed on to :func:`mmac.simulate` (a progress hook).
    """
    from .simulation import simulate

    if case not in CASES:
        raise ConfigurationError(unknown_name("case", case, CASES))
    if scheme not in SCHEMES:
        raise ConfigurationError(unknown_name("scheme", scheme, SCHEMES))
    robot = load_robot("thesis_2link")
    ctrl = controller(case, scheme, robot=robot, dt=dt, lam=lam, T_min=T_min, eps0=eps0)
    return simulate(plant or robot, ctrl, ctrl.trajectory, Q0, DQ0, t_final=t_final, dt=dt, method=method, save_path=save_path,
                    progress=progress, info={"case": case, "scheme": scheme})


# ============================================================================ claims
@dataclass(frozen=True)
class Claim:
    """One claim of the thesis text (docs/conventions.md#text-claims), with our number and a verdict.

    criterion: how "reproduced" is decided (stated before looking at our number).
    """

    key: str
    source: str
    claim: str
    thesis: str
    ours: str
    criterion: str
    reproduced: bool


#: The runs the claims need: (case, scheme).
RUNS = (("I", "single"), ("I", "multiple"), ("II", "single"), ("II", "multiple"), ("III", "multiple"))


def _fmt(x, unit=" s"):
    return "not within the run" if x is None else f"{x:.3g}{unit}"


def _settle_time(res, frac: float = 0.05):
    """First time after which every estimate of the applied model stays within ``frac`` of its
    total excursion from its final value."""
    k = max(res.sigma[-1], 0)
    est = np.hstack([res.theta[:, k], res.theta_D[:, k], res.theta_C[:, k]])
    dev = np.abs(est - est[-1])
    span = np.maximum(dev.max(axis=0), 1e-300)
    above = np.flatnonzero((dev / span > frac).any(axis=1))
    if above.size == 0:
        return 0.0
    return None if above[-1] + 1 >= res.t.size else float(res.t[above[-1] + 1])


def _sooner(single, multiple, tol):
    a, b = single.convergence_time(tol), multiple.convergence_time(tol)
    if a is None or b is None or a == 0:
        return None, a, b
    return 1.0 - b / a, a, b


def claims(runs: dict) -> list[Claim]:
    """Evaluate the claims of docs/conventions.md#text-claims on the runs ``{(case, scheme): SimulationResult}``.

    Every claim whose runs are all present is evaluated (all of them when ``runs`` holds
    every entry of :data:`RUNS`); a claim that needs a missing run is left out.
    """
    out = []

    def add(key, source, claim, thesis, ours, criterion, ok):
        out.append(Claim(key, source, claim, thesis, ours, criterion, bool(ok)))

    def have(*keys):
        return all(k in runs for k in keys)

    I1, IM, II1, IIM, IIIM = (runs.get(k) for k in RUNS)
    if have(("I", "single")):
        t = I1.convergence_time(0.02)
        add("ch3_I_convergence", "Ch. 3.5", "Case I tracking converges after about 6 s", "≈ 6 s",
            f"{_fmt(t)} (‖e‖∞ < 0.02)", "convergence time at 0.02 in [4.5, 8] s", t is not None and 4.5 <= t <= 8)
    if have(("II", "single")):
        t, t5 = II1.convergence_time(0.02), II1.convergence_time(0.05)
        add("ch3_II_convergence", "Ch. 3.5", "Case II tracking converges after about 10 s", "≈ 10 s",
            f"{_fmt(t)} at 0.02; {_fmt(t5)} at 0.05", "convergence time at 0.02 in [7.5, 12.5] s", t is not None and 7.5 <= t <= 12.5)
    if have(("I", "single")):
        o = I1.overshoot()
        add("ch3_I_overshoot", "Ch. 3.5", "Case I tracking-error overshoot about 0.2", "≈ 0.2",
            f"e2: {o[1]:.3f} (e1: {o[0]:.3f})", "overshoot of e2 in [0.15, 0.35]", 0.15 <= o[1] <= 0.35)
    if have(("II", "single")):
        o = II1.overshoot()
        add("ch3_II_overshoot", "Ch. 3.5", "Case II tracking-error overshoot about 0.3", "≈ 0.3",
            f"max {o.max():.3f} (e1 {o[0]:.3f}, e2 {o[1]:.3f})", "largest overshoot in [0.2, 0.45]", 0.2 <= o.max() <= 0.45)
    for case, res, about, band in (("I", I1, "6 s", (4.5, 8.0)), ("II", II1, "10 s", (7.5, 12.5))):
        if res is None:
            continue
        ts = _settle_time(res)
        add(f"ch3_{case}_parameters", "Ch. 3.5", f"Case {case} parameter errors converge after about {about}", f"≈ {about}",
            f"estimates settle (within 5% of their excursion) at {_fmt(ts)}; final ‖θ − θ*‖∞ = "
            f"{np.abs(res.theta[-1, 0] - parametrization_theta()).max():.3g}",
            f"settling time in [{band[0]:g}, {band[1]:g}] s", ts is not None and band[0] <= ts <= band[1])
    if runs:
        finite = all(np.all(np.isfinite(r.theta)) and np.all(np.isfinite(r.V)) and np.max(np.diff(r.V, axis=0)) <= 1e-9 * np.abs(r.V[0]).max()
                     for r in runs.values())
        add("bounded", "Ch. 3.4, 4.5", "parameter errors stay bounded", "bounded",
            "every V_(i) non-increasing in every run" if finite else "a V_(i) increased", "all V_(i) (3.22)/(4.18) non-increasing", finite)
    if have(("I", "multiple")):
        t5 = IM.convergence_time(0.05)
        add("ch4_I_multiple_4s", "Ch. 4.5", "Case I converges in about 4 s with multiple models", "≈ 4 s",
            f"{_fmt(t5)} at 0.05; {_fmt(IM.convergence_time(0.02))} at 0.02", "convergence time at 0.05 in [3, 5] s", t5 is not None and 3 <= t5 <= 5)
    if have(("I", "single")):
        t5 = I1.convergence_time(0.05)
        add("ch4_I_single_10s", "Ch. 4.5", "Case I single model takes around 10 s (Ch. 4's figure; Ch. 3 says 6 s)", "≈ 10 s",
            f"{_fmt(t5)} at 0.05", "single-model convergence time at 0.05 in [7.5, 12.5] s", t5 is not None and 7.5 <= t5 <= 12.5)
    for case, s, m, need in (("I", I1, IM, 0.15), ("II", II1, IIM, 0.40)):
        if s is None or m is None:
            continue
        gain, a, b = _sooner(s, m, 0.05)
        add(f"ch4_{case}_faster", "Ch. 4.5", f"Case {case}: multiple models converge faster than the single model", "significantly faster",
            f"{_fmt(b)} vs {_fmt(a)}: {'—' if gain is None else f'{100 * gain:.1f}% sooner'}",
            f"at least {100 * need:.0f}% sooner at ‖e‖∞ < 0.05", gain is not None and gain >= need)
    if have(("I", "single"), ("I", "multiple")):
        o1, om = I1.overshoot().max(), IM.overshoot().max()
        add("ch4_I_overshoot_avoided", "Ch. 4.5", "Case I: overshoot is avoided with multiple models", "avoided",
            f"{om:.3f} (single {o1:.3f})", "largest overshoot ≤ 0.05", om <= 0.05)
    if have(("II", "single"), ("II", "multiple")):
        o1, om = II1.overshoot().max(), IIM.overshoot().max()
        add("ch4_II_overshoot_smaller", "Ch. 4.5", "Case II: much smaller overshoot with multiple models", "much smaller",
            f"{om:.3f} (single {o1:.3f})", "largest overshoot ≤ half the single model's", om <= 0.5 * o1)
    for case, res in (("I", IM), ("II", IIM)):
        if res is None:
            continue
        sw = [(s["tick"], s["from_model"], s["to_model"]) for s in res.switches]
        dwell = round(T_MIN / res.info["dt"])
        ok = sw == [(dwell, 0, 2)]
        add(f"ch4_{case}_switch", "Ch. 4.5", f"Case {case}: σ goes 1 → 3 after a short time and never switches again",
            "1 → 3 once", "; ".join(f"{f + 1} → {g + 1} at t = {k * res.info['dt']:.3f} s (J = {', '.join(f'{j:.4g}' for j in s['J'])})"
                                    for (k, f, g), s in zip(sw, res.switches)) or "no switch",
            "exactly one switch, 1 → 3 at the first allowed tick (t = T_min)", ok)
        after = res.t >= T_MIN
        J = res.J[after]
        margin = (np.min(np.delete(J, 2, axis=1), axis=1) - J[:, 2]) / np.maximum(J[:, 2], 1e-300)
        ours = (f"J_3 smallest at every instant from t = {T_MIN} s: {bool(np.all(margin > 0))}; smallest relative margin "
                f"{100 * margin.min():.2f}%; final J = {np.array2string(res.J[-1], precision=4)}" if margin.size
                else f"the run ends before t = {T_MIN} s")
        add(f"ch4_{case}_J3_smallest", "Ch. 4.5", f"Case {case}: J_3 stays the smallest", "J_3 smallest", ours,
            "J_3 < min(J_1, J_2) at every instant from the first allowed switch, and at the end",
            margin.size > 0 and np.all(margin > 0))
    if have(("III", "multiple")):
        final = int(IIIM.sigma[-1]) + 1
        sw = ", ".join(f"{s['from_model'] + 1} → {s['to_model'] + 1} at {s['t']:.3f} s" for s in IIIM.switches) or "no switch"
        add("ch4_III_model2", "Ch. 4.5.2", "Case III settles on controller 2", "controller 2",
            f"controller {final} ({sw}); final J = {np.array2string(IIIM.J[-1], precision=4)}", "final σ is model 2", final == 2)
    if have(("II", "single"), ("III", "multiple")):
        gain, a, b = _sooner(II1, IIIM, 0.05)
        add("ch4_III_no_better", "Ch. 4.5.2", "Case III does no better than the single model", "no better",
            f"{_fmt(b)} vs single {_fmt(a)} at 0.05", "multiple-model convergence time at 0.05 not more than 10% sooner than single",
            gain is None or gain <= 0.10)
    return out


def parametrization_theta() -> np.ndarray:
    """θ* of the shipped thesis arm."""
    return parametrization(load_robot("thesis_2link")).theta


def _check_names(given, valid, what: str) -> tuple[str, ...]:
    """``given`` as a tuple, each checked against ``valid`` (the nearest valid name in the error)."""
    given = (given,) if isinstance(given, str) else tuple(given)
    for name in given:
        if name not in valid:
            raise ConfigurationError(unknown_name(what, name, valid))
    return given


def runs_of(cases=CASES, schemes=SCHEMES) -> tuple[tuple[str, str], ...]:
    """The entries of :data:`RUNS` of the given cases and schemes (names checked)."""
    cases = _check_names(cases, CASES, "case")
    schemes = _check_names(schemes, SCHEMES, "scheme")
    return tuple((c, s) for c, s in RUNS if c in cases and s in schemes)


#: Worker side of the progress hook of :func:`reproduce`: simulated seconds per run.
_SHARED_PROGRESS = None


def _init_worker(shared) -> None:
    """Set up a worker process of :func:`reproduce`: the shared progress array; Ctrl-C
    ignored (the parent handles it and ends the workers); SIGTERM ends the worker at
    once, removing the temporary files of a result it was saving."""
    import signal

    global _SHARED_PROGRESS
    _SHARED_PROGRESS = shared
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _worker_sigterm)


def _worker_sigterm(signum, frame) -> None:
    import os

    from .files import remove_pending

    remove_pending()
    os._exit(128 + signum)


def _run_one(args):
    """One run in a worker process (its simulated seconds reported in the shared array)."""
    i, case, scheme, kw = args
    if _SHARED_PROGRESS is not None:
        shared = _SHARED_PROGRESS

        def report(t, t_final):
            shared[i] = t

        kw = dict(kw, progress=report)
    return run(case, scheme, **kw)


def _end_workers(pool, timeout: float = 5.0) -> None:
    """Stop a process pool now: its queued runs cancelled, its workers sent SIGTERM (then
    SIGKILL after ``timeout`` s), so that an interrupted reproduction leaves no process."""
    processes = list((getattr(pool, "_processes", None) or {}).values())
    for p in processes:
        if p.is_alive():
            p.terminate()
    for p in processes:
        p.join(timeout)
        if p.is_alive():
            p.kill()
            p.join(1.0)
    pool.shutdown(wait=False, cancel_futures=True)


def reproduce(*, t_final: float = 20.0, dt: float = 1e-3, method: str = "rk4", save_dir=None, jobs: int = 1,
              cases=CASES, schemes=SCHEMES, progress=None):
    """Run the scenarios of ``cases`` and ``schemes`` (default: every entry of :data:`RUNS`,
    which is what every claim needs) in ``jobs`` processes and evaluate the claims.

    Returns (claims, runs): the claims that the runs made allow (see :func:`claims`) and
    ``{(case, scheme): SimulationResult}``. Each run is saved under ``save_dir`` as
    ``case_<case>_<scheme>.npz/.json`` when given. ``progress(done, total)``, if given,
    is called in this process about every 1% of each run and at the end, with the
    simulated seconds done over all runs and their total.

    An exception in this process while the workers run (Ctrl-C, the ``mmac`` command's
    SIGTERM, a failed run) ends every worker at once (SIGTERM, then SIGKILL) before it is
    raised; the workers ignore Ctrl-C themselves, and on SIGTERM remove the temporary
    file of a result they were saving.
    """
    from pathlib import Path

    from .simulation import check_horizon

    t_final, dt, steps = check_horizon(t_final, dt)
    jobs = check_scalar(jobs, "jobs (processes)", positive=True, integer=True)
    keys = runs_of(cases, schemes)
    tasks = []
    for i, (case, scheme) in enumerate(keys):
        path = None if save_dir is None else Path(save_dir) / f"case_{case}_{scheme}"
        tasks.append((i, case, scheme, {"t_final": t_final, "dt": dt, "method": method, "save_path": path}))
    total = len(tasks) * steps * dt
    if jobs > 1 and len(tasks) > 1:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor, wait

        # compile the equations here first (numba, about 13 s on a fresh install; no-op
        # once cached), so that the workers load them instead of each compiling them
        run(keys[0][0], keys[0][1], t_final=2 * dt, dt=dt, method=method)

        shared = multiprocessing.RawArray("d", len(tasks)) if progress is not None else None
        pool = ProcessPoolExecutor(max_workers=min(jobs, len(tasks)), initializer=_init_worker, initargs=(shared,))
        try:
            futures = [pool.submit(_run_one, t) for t in tasks]
            if progress is not None:
                pending = futures
                while pending:
                    _, pending = wait(futures, timeout=0.25)
                    progress(min(sum(shared), total), total)
            results = [f.result() for f in futures]
        except BaseException:  # Ctrl-C, SIGTERM (raised by the mmac command) or a failed run
            _end_workers(pool)
            raise
        pool.shutdown(wait=True)
    else:
        done = np.zeros(len(tasks))
        results = []
        for i, case, scheme, kw in tasks:
            if progress is not None:
                def report(t, t_final, i=i):
                    done[i] = t
                    progress(min(float(done.sum()), total), total)

                kw = dict(kw, progress=report)
            results.append(run(case, scheme, **kw))
    runs = dict(zip(keys, results))
    return claims(runs), runs


def claims_table(items: list[Claim]) -> str:
    """A Markdown table of the claims."""
    rows = ["| claim | source | thesis | ours | criterion | verdict |", "|---|---|---|---|---|---|"]
    for c in items:
        rows.append(f"| {c.claim} | {c.source} | {c.thesis} | {c.ours} | {c.criterion} | "
                    f"{'reproduced' if c.reproduced else '**not reproduced**'} |")
    return "\n".join(rows)
