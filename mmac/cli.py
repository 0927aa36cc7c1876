"""The ``mmac`` command line (console script ``mmac = mmac.cli:main``).

    mmac thesis [--case I|II|III|all] [--out DIR] [--force]    the thesis reproduction (Ch. 3.4, 4.5):
                                                               claims table, Figs 3.1-4.10, results, replay pages
    mmac run CONFIG.toml [--out DIR] [--force]                 one run of any arm (mmac.config), same artifacts
    mmac replay RESULT.npz [--html FILE | --live]              a replay page, or live meshcat
    mmac check-bounds CONFIG.toml | --robot NAME --lo .. --hi ..   the Assumption 3.1 certificate (exit 1 if not)
    mmac sweep SWEEP.toml [--workers N] [--scheduler ADDRESS] [--out DIR]   many runs on Dask: rows, win rates
    mmac demo [--robot NAME|URDF] [--lock JOINT ...]           a robot's parametrization and its values
    mmac robots                                                the robot names mmac knows

Each subcommand is one :class:`Command` in :data:`COMMANDS`: a name, a one-line
help, a function that adds its arguments to its parser, and a function that runs
it and returns the exit code. To add a subcommand, write those two functions and
add an entry to :data:`COMMANDS`; nothing else changes.

Errors that mmac raises on purpose (:class:`mmac.MmacError`) are printed as one
line ``mmac: error: ...`` on stderr with exit code 2, without a traceback; warnings
as ``mmac: warning: ...``. Usage errors are argparse's own (also exit code 2).
Existing results are never overwritten without ``--force``, and nothing that is not a
regular file (a symlink, a device, a FIFO) is ever written over (:mod:`mmac.files`).
The output folder is checked (it must be a writable folder) and locked before any
simulation runs: a second run on the same folder is refused, naming the holder.
Every artifact is written atomically. Ctrl-C (exit code 130) and SIGTERM (143) end
the worker processes and print one line saying what was kept. Long runs draw a
progress bar on stderr (``--no-progress`` turns it off); the one-time numba
compilation of a first run is announced on stderr.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import MmacError
from .progress import CompileNotice, ProgressBar


@dataclass(frozen=True)
class Command:
    """One subcommand: ``configure(parser)`` adds its arguments, ``run(args)`` returns the exit code."""

    help: str
    configure: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]


def _version() -> str:
    import importlib.metadata

    try:
        return importlib.metadata.version("mmac")
    except importlib.metadata.PackageNotFoundError:  # a source checkout without install
        return "unknown"


# ====================================================================== mmac demo
def _configure_demo(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--robot",
        default="thesis_2link",
        metavar="NAME",
        help="a robot name (see `mmac robots`) or a URDF path (default: %(default)s)",
    )
    p.add_argument(
        "--lock",
        nargs="+",
        action="extend",
        default=[],
        metavar="JOINT",
        help="joints to lock at their neutral position, e.g. panda_finger_joint1 panda_finger_joint2",
    )


def _run_demo(args: argparse.Namespace) -> int:
    from . import load_robot, parametrize, thesis

    # load everything first: a bad --robot fails before anything is printed
    robot = load_robot(args.robot, locked_joints=tuple(args.lock))
    default = parametrize(robot)
    is_thesis_arm = robot.name == "thesis_2link" and not args.lock
    table = thesis.parametrization(robot) if is_thesis_arm else default

    locked = f" (locked: {', '.join(args.lock)})" if args.lock else ""
    print(f"Robot {robot.name!r}{locked}")
    print(f"  nv = {robot.nv}")
    print(f"  joints: {', '.join(robot.joint_names)}")
    print("  default parametrization (identifiable base parameters):")
    print(f"    m = {default.m}, m_D = {default.m_D}, m_C = {default.m_C}")
    print()
    if is_thesis_arm:
        print(f"Thesis arm: {robot!r}")
        print("Thesis parametrization (3.46), (3.48), (3.49), true values from the URDF:")
    else:  # the user's arm: its own parameters, not the thesis arm's
        print("Default parametrization, true values from the URDF:")
    print(table.describe())
    print(f"theta* = {np.array2string(table.theta, precision=6, suppress_small=True, separator=', ')}")
    return 0


# ====================================================================== mmac robots
def _configure_robots(p: argparse.ArgumentParser) -> None:
    p.add_argument("--urdfs", action="store_true",
                   help="also list every URDF file of example-robot-data by path (any of them loads by its path)")
    p.add_argument("--check", action="store_true",
                   help="with --urdfs: load each one and say whether mmac accepts it, or why not")


def _run_robots(args: argparse.Namespace) -> int:
    from . import available_robots, load_robot
    from .errors import ConfigurationError
    from .robot import example_robot_data_dir

    if args.check and not args.urdfs:
        raise ConfigurationError("--check checks the files of --urdfs: give both")
    for name in available_robots():
        print(name)
    if args.urdfs:
        root = example_robot_data_dir() / "robots"
        print(f"\nexample-robot-data's URDF files (under {root}):")
        for path in sorted(root.rglob("*.urdf")):
            line = f"  {path.relative_to(root)}"
            if args.check:
                try:
                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore")
                        robot = load_robot(path)
                    line += f": loads, nv = {robot.nv}"
                except MmacError as exc:
                    line += f": refused: {' '.join(str(exc).replace(str(path) + ': ', '').split())}"
            print(line, flush=True)
    return 0


def _progress(args: argparse.Namespace, label: str):
    return None if args.no_progress else ProgressBar(label)


def _prepare_out(out: Path, subdirs=()) -> None:
    from .files import prepare_output_dir

    prepare_output_dir(out, subdirs=subdirs)


def _lock(out: Path, args: argparse.Namespace):
    from .files import OutputLock

    return OutputLock(out, command=f"mmac {args.command}")


def _add_output_options(p: argparse.ArgumentParser, default_out: str) -> None:
    p.add_argument("--out", default=default_out, metavar="DIR", help="output folder (default: %(default)s)")
    p.add_argument("--force", action="store_true", help="overwrite existing results in DIR (refused otherwise)")
    p.add_argument("--no-replay", action="store_true", help="do not write the HTML replay page(s)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")


def _choices(values: Sequence[str], valid: Sequence[str], what: str) -> tuple[str, ...]:
    """``values`` with "all" expanded; an unknown name is an error naming the nearest valid one."""
    from .errors import ConfigurationError, unknown_name

    out = []
    for v in values:
        if v == "all":
            out += list(valid)
        elif v in valid:
            out.append(v)
        else:
            raise ConfigurationError(unknown_name(what, v, (*valid, "all")))
    return tuple(dict.fromkeys(out))


# ====================================================================== mmac thesis
def _configure_thesis(p: argparse.ArgumentParser) -> None:
    p.add_argument("--case", nargs="+", default=["all"], metavar="CASE",
                   help="I, II, III or all (default: all); only the runs of these cases, and the claims they allow")
    p.add_argument("--scheme", nargs="+", default=["all"], metavar="SCHEME", help="single, multiple or all (default: all)")
    p.add_argument("--dt", type=float, default=1e-3, help="control period and RK4 step in s (default: %(default)s)")
    p.add_argument("--t-final", type=float, default=20.0, help="horizon of every run in s (default: %(default)s)")
    p.add_argument("--jobs", type=int, default=2, help="runs in parallel processes (default: %(default)s)")
    p.add_argument("--markdown", action="store_true", help="print the claims as a Markdown table")
    _add_output_options(p, "mmac-out")


def _run_thesis(args: argparse.Namespace) -> int:
    from . import artifacts, thesis

    cases = _choices(args.case, thesis.CASES, "case")
    schemes = _choices(args.scheme, thesis.SCHEMES, "scheme")
    keys = thesis.runs_of(cases, schemes)
    if not keys:
        raise MmacError(f"no thesis run has case {'/'.join(cases)} with scheme {'/'.join(schemes)} (runs: {thesis.RUNS})")
    from .simulation import check_horizon

    check_horizon(args.t_final, args.dt)  # (bad settings are refused before the folder is made)
    out = Path(args.out)
    replay = not args.no_replay
    paths = artifacts.thesis_paths(out, keys, replay=replay)
    _prepare_out(out, (artifacts.FIGURES_DIR,))  # a bad folder is refused before the work
    with _lock(out, args):
        artifacts.refuse_overwrite(paths, force=args.force)  # again, now that no other run can write here
        return _thesis_locked(args, out, keys, cases, schemes, replay)


def _thesis_locked(args, out: Path, keys, cases, schemes, replay: bool) -> int:
    from . import artifacts, thesis

    t0 = time.perf_counter()
    print(f"Thesis reproduction (Ch. 3.4, 4.5): {len(keys)} run(s) of {args.t_final:g} s at dt = {args.dt:g} s "
          f"({', '.join(f'Case {c} {s}' for c, s in keys)}), {max(1, args.jobs)} process(es)", flush=True)
    bar = _progress(args, "simulating")
    notice = CompileNotice()
    try:
        items, runs = thesis.reproduce(t_final=args.t_final, dt=args.dt, jobs=max(1, args.jobs),
                                       cases=cases, schemes=schemes, progress=notice.wrap(bar))
    finally:
        notice.done()
        if bar is not None:
            bar.close()
    t_sim = time.perf_counter() - t0
    print()
    print(thesis.claims_table(items) if args.markdown else artifacts.claims_text(items))
    if args.markdown:
        print(f"{sum(c.reproduced for c in items)} of {len(items)} claims reproduced")
    print()
    t1 = time.perf_counter()
    settings = {"t_final": args.t_final, "dt": args.dt, "runs": [f"{c} {s}" for c, s in keys]}
    written = artifacts.write_thesis(items, runs, out, force=True, replay=replay, settings=settings)  # checked above
    print(f"simulated in {t_sim:.0f} s; figures{' and replay pages' if replay else ''} written in "
          f"{time.perf_counter() - t1:.0f} s")
    print(f"  claims:  {written['claims'][1]} (and .json)")
    print(f"  figures: {out / artifacts.FIGURES_DIR}/ (Figures {', '.join(written['figures'])})")
    for (c, s), a in written["runs"].items():
        print(f"  Case {c} {s}: {a.npz} (+ .json{', .html replay' if a.replay else ''})")
    return 0


# ====================================================================== mmac run
def _configure_run(p: argparse.ArgumentParser) -> None:
    p.add_argument("config", metavar="CONFIG.toml", help="the run configuration (see mmac.config; examples/*.toml)")
    p.add_argument("--t-final", type=float, default=None, help="override the configuration's horizon t_final (s)")
    p.add_argument("--dt", type=float, default=None, help="override the configuration's control period dt (s)")
    _add_output_options(p, "mmac-out")


def _fmt_time(t) -> str:
    if t is None:
        return "not within the run"
    return "0 s (never above)" if t == 0 else f"{t:.3g} s"


def _run_run(args: argparse.Namespace) -> int:
    from . import artifacts
    from .config import load_config

    cfg = load_config(args.config, t_final=args.t_final, dt=args.dt)
    out = Path(args.out)
    replay = not args.no_replay
    c = cfg.controller
    paths = artifacts.run_paths(out, cfg.name, c.N, replay=replay, signal_names=[s.name for s in c.signal_specs])
    _prepare_out(out)  # a bad folder is refused before the work
    with _lock(out, args):
        artifacts.refuse_overwrite(paths, force=args.force)  # again, now that no other run can write here
        return _run_locked(args, cfg, out, replay)


def _run_locked(args, cfg, out: Path, replay: bool) -> int:
    from . import artifacts

    c = cfg.controller
    par = cfg.par
    models = f"N = {c.N} model(s) ({', '.join(cfg.labels[:c.N])})" if c.N else f"{type(c).__name__}, no adaptive model"
    print(f"{cfg.source}: {cfg.robot!r}; θ: {par.m}, θ_D: {par.m_D}, θ_C: {par.m_C} parameters; {models}; {cfg.plant_summary()}"
          f"{'' if cfg.truth is not None else ' (outside the parametrization: no parameter errors)'}; "
          f"{cfg.t_final:g} s at dt = {cfg.dt:g} s ({cfg.method}"
          f"{f', integrator {c.integrator}' if cfg.method == 'sampled' and c.state_size else ''})", flush=True)
    bar = _progress(args, "simulating")
    notice = CompileNotice()
    try:
        res = cfg.simulate(save_path=out / cfg.name, progress=notice.wrap(bar))
    finally:
        notice.done()
        if bar is not None:
            bar.close()
    written = artifacts.write_run(res, out, cfg.name, truth=cfg.truth, robot=cfg.plant, force=True, replay=replay, save=False,
                                  par=cfg.par)
    err = np.abs(res.e).max(axis=1)
    from .labels import POSITION_UNITS, common_unit, joint_units

    unit = common_unit(joint_units(res, cfg.plant), POSITION_UNITS, "rad or m")
    print(f"‖e‖∞: {err[0]:.4g} at t = 0, {err.max():.4g} at most, {err[-1]:.4g} at the end ({unit})")
    for tol in (0.02, 0.05):
        print(f"convergence time at ‖e‖∞ ≤ {tol:g}: {_fmt_time(res.convergence_time(tol))}")
    if c.N > 1:
        log = "; ".join(f"{s['from_model'] + 1} → {s['to_model'] + 1} at {s['t']:.3f} s" for s in res.switches) or "none"
        print(f"switches: {log}; final model {int(res.sigma[-1]) + 1}; final J = "
              + "[" + ", ".join(f"{j:.3g}" for j in res.J[-1]) + "]")
    _lyapunov_line(res, c)
    if res.info.get("split_ticks"):
        print(f"rk4 split {res.info['split_ticks']} tick(s) into substeps where the state was too fast for one step "
              f"(max_substeps = {c.max_substeps})")
    sat = res.info.get("saturation")
    if sat is not None:
        print(f"torque saturated at the effort limits [{', '.join(f'{x:g}' for x in sat['limits'])}] N·m in "
              f"{sat['ticks']} tick(s)" + (f", first at t = {sat['first_t']:.3f} s" if sat["ticks"] else ""))
    print(f"wrote {written.npz} (+ .json), {len(written.figures)} figure(s) {out}/{cfg.name}_*.png"
          + (f", replay page {written.replay}" if written.replay else ""))
    return 0


def _lyapunov_line(res, c) -> None:
    """Say so when a model's V_(i) grew by more than 10× in a sampled run: Lemma 4.1 has it
    non-increasing (for a plant inside the parametrization, measured exactly), and under the
    two-step rule a model not applied can diverge (docs/performance.md)."""
    V = res.signals.get("V") if isinstance(res.signals, dict) else None
    if V is None or res.info.get("method") != "sampled" or len(V) < 2:
        return
    V = np.asarray(V, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        growth = np.nanmax(V / V[0], axis=0)
    worst = int(np.nanargmax(growth)) if np.isfinite(growth).any() else 0
    if not growth[worst] > 10:
        return
    integrator = res.info.get("integrator", "ab2")
    print(f"V of model {worst + 1} (3.22) grew {growth[worst]:.3g}× during the run (Lemma 4.1: non-increasing for a "
          "plant inside the parametrization, measured exactly)"
          + (": under the two-step rule (integrator 'ab2') a model not applied can diverge where its D̂ nears "
             "singular; integrator = \"rk4\" keeps it (docs/performance.md#the-sampled-loops-integrator)"
             if integrator == "ab2" and c.N > 1 else ""))


# ====================================================================== mmac compare
def _configure_compare(p: argparse.ArgumentParser) -> None:
    p.add_argument("config", metavar="CONFIG.toml", help="the scenario (a run configuration, see mmac.config)")
    p.add_argument("--controllers", default=None, metavar="A,B,...",
                   help="single, multiple and registered kinds (default: every one the configuration can build)")
    p.add_argument("--t-final", type=float, default=None, help="override the configuration's horizon t_final (s)")
    p.add_argument("--dt", type=float, default=None, help="override the configuration's control period dt (s)")
    p.add_argument("--tol", type=float, default=0.02, help="‖e‖∞ tolerance of the recovery time (default: %(default)s)")
    _add_output_options(p, "mmac-compare")


def _run_compare(args: argparse.Namespace) -> int:
    from . import compare

    names = None if args.controllers is None else [n.strip() for n in args.controllers.split(",") if n.strip()]
    out = Path(args.out)
    _prepare_out(out)
    with _lock(out, args):
        from . import artifacts

        reuse = {}  # the file's build, certified once for the check of the files and the runs
        artifacts.refuse_overwrite(compare.planned_paths(args.config, out, names, replay=not args.no_replay, reuse=reuse),
                                   force=args.force)
        bar = _progress(args, "simulating")
        notice = CompileNotice()
        hook = notice.wrap(bar)
        try:
            c = compare.compare(args.config, controllers=names, t_final=args.t_final, dt=args.dt, tol=args.tol,
                                progress=lambda n, d, t: hook(d, t), reuse=reuse)
        finally:
            notice.done()
            if bar is not None:
                bar.close()
        written = compare.write_comparison(c, out, force=args.force, replay=not args.no_replay)
    print(compare.markdown(c), end="")
    print(f"wrote {len(written)} file(s) in {out}: compare.json, compare.md, overlay figures"
          + (", replay pages" if not args.no_replay else ""))
    return 0


# ====================================================================== mmac check-bounds
def _configure_check_bounds(p: argparse.ArgumentParser) -> None:
    p.add_argument("config", nargs="?", metavar="CONFIG.toml", help="a run configuration: its arm, parametrization and bounds.theta_D")
    p.add_argument("--robot", metavar="NAME", help="instead of a config: a robot name or URDF path")
    p.add_argument("--lock", nargs="+", action="extend", default=[], metavar="JOINT", help="joints to lock (with --robot)")
    p.add_argument("--known", nargs="+", action="extend", default=[], metavar="LINK",
                   help="links (or link parameters) known from the URDF (with --robot, default parametrization)")
    p.add_argument("--parametrization", choices=("auto", "thesis", "default"), default="auto",
                   help="with --robot: the thesis's (3.46)-(3.49) or the default numeric one; auto: thesis for "
                        "thesis_2link, else default")
    p.add_argument("--lo", nargs="+", type=float, metavar="X", help="lower bounds of θ_D (with --robot)")
    p.add_argument("--hi", nargs="+", type=float, metavar="X", help="upper bounds of θ_D (with --robot)")
    p.add_argument("--relative", type=float, metavar="R",
                   help="with --robot, instead of --lo/--hi: the box θ_D* ± R |θ_D*| about the URDF's values")
    p.add_argument("--samples", type=int, default=2000, help="configurations q sampled (default: %(default)s)")


def _run_check_bounds(args: argparse.Namespace) -> int:
    from . import load_robot, parametrize, thesis
    from .certificate import certify_inertia_box
    from .errors import ConfigurationError, check_scalar, check_vector

    if args.config is not None:
        if args.robot or args.lo or args.hi or args.lock or args.known or args.relative is not None:
            raise ConfigurationError("give either CONFIG.toml or --robot with --lo and --hi, not both")
        from .config import load_config

        cfg = load_config(args.config, certify=False)  # a box failing Assumption 3.1 is what to report, not refuse
        eps = getattr(cfg.controller, "theta_D_physical", None)
        if cfg.theta_D_bounds is None and eps is not None:  # nothing to certify (docs/physical.md)
            print(f"bounds.theta_D.physical: every adapted body's pseudo-inertia is kept ⪰ {eps:g}·1, so D̂(q) ≻ 0 at "
                  "every q by construction; there is no box to certify (docs/physical.md)")
            return 0
        if cfg.theta_D_bounds is None:
            raise ConfigurationError(f"{cfg.source}: no bounds.theta_D to check")
        par, (lo, hi) = cfg.par, cfg.theta_D_bounds
    else:
        if args.relative is not None and (args.lo is not None or args.hi is not None):
            raise ConfigurationError("give --relative or --lo and --hi, not both")
        if args.robot is None or (args.relative is None and (args.lo is None or args.hi is None)):
            raise ConfigurationError("give a CONFIG.toml, or --robot NAME with --lo and --hi (the θ_D box) or --relative R")
        robot = load_robot(args.robot, locked_joints=tuple(args.lock))
        kind = args.parametrization
        if kind == "auto":
            kind = "thesis" if robot.name == "thesis_2link" and not args.known else "default"
        if kind == "thesis" and args.known:
            raise ConfigurationError("--known applies to the default parametrization only")
        par = thesis.parametrization(robot) if kind == "thesis" else parametrize(robot, known=tuple(args.known))
        if args.relative is not None:
            r = check_scalar(args.relative, "--relative", nonnegative=True)
            lo, hi = par.theta_D - r * np.abs(par.theta_D), par.theta_D + r * np.abs(par.theta_D)
        else:
            names = ", ".join(par.theta_D_names)
            lo = check_vector(args.lo, par.m_D, f"--lo (θ_D: {names})")
            hi = check_vector(args.hi, par.m_D, f"--hi (θ_D: {names})")
    print("θ_D box: " + ", ".join(f"{n} ∈ [{a:.6g}, {b:.6g}]" for n, a, b in zip(par.theta_D_names, lo, hi)))
    free = int(np.sum(np.asarray(hi) > np.asarray(lo)))
    print(f"checking D̂(q, θ_D) ≻ 0 over the box ({free} interval(s)) and {args.samples} sampled q and more; "
          "a large box takes seconds …", flush=True)
    cert = certify_inertia_box(par, lo, hi, samples=args.samples)
    print(cert.summary())
    return 0 if cert.passed else 1


# ====================================================================== mmac replay
def _configure_replay(p: argparse.ArgumentParser) -> None:
    p.add_argument("result", metavar="RESULT.npz", help="a saved result (.npz, .json or their common stem)")
    how = p.add_mutually_exclusive_group()
    how.add_argument("--html", metavar="FILE", help="write a self-contained HTML replay page (default: next to the result)")
    how.add_argument("--live", action="store_true",
                     help="play it on a live meshcat server: prints the URL, waits for a browser, plays (Ctrl-C stops)")
    p.add_argument("--fps", type=int, default=30, help="frames per second of the replay (default: %(default)s)")
    p.add_argument("--loop", action="store_true", help="with --live: play in a loop")
    p.add_argument("--open", action="store_true", help="with --live: open the browser")
    p.add_argument("--force", action="store_true", help="overwrite an existing HTML file")
    p.add_argument("--host", default="127.0.0.1",
                   help="with --live: the address the server listens on (default: %(default)s, this machine only; "
                        "0.0.0.0 opens it to the network)")
    p.add_argument("--allow-outside-meshes", action="store_true",
                   help="embed mesh files from outside the robot's own folder and packages")


def _run_replay(args: argparse.Namespace) -> int:
    from . import artifacts, replay
    from .results import load_result

    res = load_result(args.result)
    if args.live:  # serve() prints the URL, waits for a browser, plays, and stops the server
        replay.serve(res, fps=args.fps, loop=args.loop, open_browser=args.open, host=args.host,
                     allow_outside_meshes=args.allow_outside_meshes)
        return 0
    stem = Path(args.result)
    if stem.suffix in (".npz", ".json"):
        stem = stem.with_suffix("")
    path = Path(args.html) if args.html else stem.with_name(stem.name + ".html")
    _prepare_out(path.parent)
    artifacts.refuse_overwrite([path], force=args.force, elsewhere="another --html file")
    path = replay.save_html(res, path, fps=args.fps, allow_outside_meshes=args.allow_outside_meshes)
    print(f"wrote {path}")
    return 0


# ====================================================================== mmac sweep
def _configure_sweep(p: argparse.ArgumentParser) -> None:
    p.add_argument("sweep", metavar="SWEEP.toml", help="the sweep: a base run config and what varies (docs/sweeps.md)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="worker processes of the local Dask cluster (default: the CPU count)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run on an existing Dask cluster, e.g. tcp://10.0.0.5:8786, instead of a local one")
    p.add_argument("--out", default=None, metavar="DIR", help="output folder (default: sweep-out/NAME, NAME the sweep's name)")
    p.add_argument("--draws", type=int, default=None, metavar="N",
                   help="instead of the file's draws: the first N draws of each grid point (the same inputs)")
    p.add_argument("--keep-results", action="store_true", help="also keep every run's result (DIR/results/*.npz + .json)")
    p.add_argument("--force", action="store_true", help="discard the rows of another sweep in DIR (refused otherwise)")
    p.add_argument("--no-report", action="store_true", help="do not write summary.json, summary.md and the figures")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")


def _run_sweep(args: argparse.Namespace) -> int:
    from . import sweep_report
    from .errors import ConfigurationError
    from .sweep_spec import load_sweep, with_draws
    from .sweeps import sweep

    if args.workers is not None and args.workers < 1:
        raise ConfigurationError(f"--workers: expected an integer ≥ 1, got {args.workers}")
    if args.workers is not None and args.scheduler:
        raise ConfigurationError("give --workers (a local cluster) or --scheduler (an existing one), not both")
    spec = load_sweep(args.sweep)
    if args.draws is not None:
        spec = with_draws(spec, args.draws)
    out = Path(args.out) if args.out else Path("sweep-out") / spec.name
    print(f"{spec.source}: {spec.samples} sample(s) ({spec.points} grid point(s) × {spec.draws} draw(s)) × "
          f"{len(spec.schemes)} scheme(s) ({', '.join(s.name for s in spec.schemes)}); rows in {out}/runs.parquet",
          flush=True)
    bar = None if args.no_progress else ProgressBar("sweep", unit="runs", delay=0.0)

    def progress(done, failed, total):
        if bar is not None:
            bar.unit = f"runs ({failed} diverged or failed)"
            bar(done, total)

    def started(link):
        print(f"Dask dashboard: {link or 'not available (install bokeh for it)'}", file=sys.stderr, flush=True)

    try:
        outcome = sweep(spec, out=out, workers=args.workers, scheduler=args.scheduler, keep_results=args.keep_results,
                        force=args.force, progress=progress, on_start=started)
    finally:
        if bar is not None:
            bar.close()
    print(f"{outcome.computed} run(s) computed, {outcome.skipped} already in {out / 'runs.parquet'}; "
          f"{outcome.diverged} diverged, {outcome.failed} failed")
    if not args.no_report:
        summary = sweep_report.report(out, spec)
        print(f"wrote {out / 'summary.md'} (+ summary.json, {len(summary['figures'])} figure(s) in {out / 'figures'})")
    return 0


# ====================================================================== registry
#: Every subcommand, by name, in the order ``mmac --help`` lists them.
COMMANDS: dict[str, Command] = {
    "thesis": Command("run the thesis scenarios (Cases I-III): claims table, Figures 3.1-4.10, results, replay pages",
                      _configure_thesis, _run_thesis),
    "run": Command("run the configuration CONFIG.toml (any arm) and write its results, figures and replay page",
                   _configure_run, _run_run),
    "replay": Command("replay a saved result: a self-contained HTML page, or live meshcat", _configure_replay, _run_replay),
    "compare": Command("run one scenario with each controller: per-phase metrics (compare.json, compare.md), overlay figures",
                       _configure_compare, _run_compare),
    "check-bounds": Command("check Assumption 3.1 (D-hat positive definite on the θ_D box) for a config or a robot",
                            _configure_check_bounds, _run_check_bounds),
    "sweep": Command("run a Monte Carlo or sensitivity sweep on Dask: a Parquet dataset of runs and a win-rate report",
                     _configure_sweep, _run_sweep),
    "demo": Command("a robot's parametrization: its sizes and parameters with their URDF values (default: the thesis arm's (3.46)-(3.49))", _configure_demo, _run_demo),
    "robots": Command("list the robot names mmac can load", _configure_robots, _run_robots),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mmac",
        description="Adaptive multiple-model switching control of robot manipulators (Pinocchio).",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, cmd in COMMANDS.items():
        p = sub.add_parser(name, help=cmd.help, description=cmd.help)
        cmd.configure(p)
    return parser


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    print(f"mmac: warning: {' '.join(str(message).split())}", file=sys.stderr)


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread by the ``mmac`` command's handler: it unwinds
    like Ctrl-C (worker processes ended, temporary files removed, partial results kept)."""


def _on_sigterm(signum, frame) -> None:
    raise Terminated()


def _kept(written) -> str:
    """What an interrupted command leaves behind, in one phrase."""
    if not written:
        return "nothing was written"
    names = ", ".join(str(p) for p in written[:4]) + (f" and {len(written) - 4} more" if len(written) > 4 else "")
    return f"kept {len(written)} complete file(s): {names}"


def _detach_stdout() -> None:
    """Point stdout at /dev/null after its reader closed the pipe, so that the interpreter's
    last flush at exit does not raise BrokenPipeError again (Python's documented recipe,
    the ``signal`` module's note on SIGPIPE)."""
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):  # not a file (a test's StringIO)
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, fd)
    os.close(devnull)


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``mmac`` with ``argv`` (default ``sys.argv[1:]``); returns the exit code.

    Usage errors raise ``SystemExit(2)`` (argparse); :class:`mmac.MmacError` is
    printed as ``mmac: error: ...`` on stderr and gives 2. A reader that closes the pipe
    early (``mmac ... | head``) ends the command quietly with 141. Ctrl-C (exit code 130) and
    SIGTERM (143) stop the command: worker processes are ended, no partial file is left
    (every artifact is written atomically), and one line says what was kept.
    """
    from .files import record_writes

    args = build_parser().parse_args(None if argv is None else list(argv))
    handled = threading.current_thread() is threading.main_thread()  # (signal handlers live there only)
    if handled:
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        with warnings.catch_warnings(), record_writes() as written:
            warnings.showwarning = _show_warning
            try:
                return COMMANDS[args.command].run(args)
            except MmacError as exc:
                message = " ".join(str(exc).split("\n"))
                print(f"mmac: error: {message}", file=sys.stderr)
                return 2
            except BrokenPipeError:
                _detach_stdout()
                return 141  # the reader went away (`mmac ... | head`): as a shell reports SIGPIPE
            except KeyboardInterrupt as exc:
                term = isinstance(exc, Terminated)
                print(f"\nmmac: interrupted by {'SIGTERM' if term else 'Ctrl-C'}: {_kept(written)}; "
                      "no partial file left", file=sys.stderr)
                return 143 if term else 130
    finally:
        if handled:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":  # python -m mmac.cli
    sys.exit(main())
