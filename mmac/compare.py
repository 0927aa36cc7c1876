"""``mmac compare``: one scenario run with each controller, and the metrics that compare them.

A run configuration (:mod:`mmac.config`) is run once per controller: the thesis's scheme
with its first model only (``"single"``, Ch. 3) and with all its models (``"multiple"``,
Ch. 4), and every other kind registered in :data:`mmac.control.registry.KINDS`
(``"nominal"`` (3.5) and any baseline registered since), each built from the same
tables. The plant, its events, the trajectory, the horizon are the configuration's.

The metrics work on one :class:`~mmac.results.SimulationResult` and are what a sweep
calls per run:

- :func:`phase_bounds` (result, events) → [(t0, t1), ...]: the phases, which lie between
  the plant's events (``result.info["events"]``, each with a time ``t``); one phase
  without events. A phase holds the samples t0 ≤ t < t1 (the last one also t1).
- :func:`phase_metrics` (result, *, events, tol, mass, mass_truth) → one dict per phase:
  ``phase`` (0-based), ``t0``, ``t1``, ``rms_e`` = sqrt(mean ‖e(t)‖²) and ``peak_e`` =
  max ‖e(t)‖ over the phase's samples (‖·‖ Euclidean over the joints, rad or m),
  ``recovery_time``: the time from the phase's start until ‖e‖∞ stays ≤ ``tol`` to the
  phase's end (0: never above; None: not within the phase), ``rms_u`` = sqrt(mean ‖u‖²)
  (N·m or N), and, given the payload-mass estimate ``mass`` (K,) and the true mass of each
  phase ``mass_truth``, ``mass_error_end`` = m̂(t1) − m and ``mass_error_rms`` over the phase
  (kg); None without them.
- :func:`period_rms` (result, period) → (P, nv): the RMS of each joint's error over each
  whole period of a periodic trajectory; its mean over joints is the metric of Lee, Kwon &
  Park (IROS 2018), the mean RMS joint error per period.
- :func:`payload_mass_estimate` (result, par) → (K,) the applied model's payload-mass
  estimate, for a payload parametrization (:mod:`mmac.payload`) whose θ has the mass as
  one of its entries; None otherwise.
"""

from __future__ import annotations

import copy
import itertools
import json
import math
import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import (
    ConfigurationError,
    MmacError,
    SimulationError,
    check_scalar,
    unknown_name,
)
from .results import SimulationResult

__all__ = ["Comparison", "available_controllers", "compare", "comparison_paths", "controller_names", "event_times", "markdown",
           "payload_mass_estimate", "period_rms", "phase_bounds", "phase_metrics", "planned_paths", "write_comparison"]

SCHEMES = ("single", "multiple")


# ====================================================================== metrics on one result
def event_times(result: SimulationResult, events=None) -> list[float]:
    """Times of the plant's events: ``events`` (dicts with ``t``, or numbers) if given, else
    ``result.info["events"]``; sorted, inside the run."""
    raw = result.info.get("events", []) if events is None else events
    times = []
    for ev in raw or []:
        t = ev.get("t") if isinstance(ev, dict) else ev
        try:
            t = float(t)
        except (TypeError, ValueError) as exc:
            raise ConfigurationError(f"events: expected times (or dicts with 't'), got {ev!r}") from exc
        if result.t.size and result.t[0] < t <= result.t[-1]:
            times.append(t)
    return sorted(set(times))


def phase_bounds(result: SimulationResult, events=None) -> list[tuple[float, float]]:
    """The phases [(t0, t1), ...] between the plant's events (see :func:`event_times`)."""
    if result.t.size == 0:
        return []
    edges = [float(result.t[0]), *event_times(result, events), float(result.t[-1])]
    return list(itertools.pairwise(edges))


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum(x * x, axis=1)))) if x.size else float("nan")


def phase_metrics(result: SimulationResult, *, events=None, tol: float = 0.02, mass=None, mass_truth=None) -> list[dict]:
    """One dict per phase (module doc: names, definitions, units)."""
    if not tol > 0:
        raise ConfigurationError(f"tol: expected a positive tolerance, got {tol!r}")
    phases = phase_bounds(result, events)
    if mass is not None:
        mass = np.asarray(mass, float)
        if mass.shape != result.t.shape:
            raise ConfigurationError(f"mass: expected one estimate per sample, shape {result.t.shape}, got {mass.shape}")
    truths = list(mass_truth) if mass_truth is not None else None
    if truths is not None and len(truths) != len(phases):
        raise ConfigurationError(f"mass_truth: expected one true mass per phase ({len(phases)}), got {len(truths)}")
    t, e, u = result.t, result.e, result.u
    out = []
    for k, (t0, t1) in enumerate(phases):
        sel = (t >= t0) & ((t < t1) if k + 1 < len(phases) else (t <= t1))  # an event's own sample opens its phase
        idx = np.flatnonzero(sel)
        err = np.abs(e[idx]).max(axis=1)
        above = np.flatnonzero(err > tol)
        if above.size == 0:
            recovery = 0.0
        elif above[-1] + 1 >= idx.size:
            recovery = None
        else:
            recovery = float(t[idx[above[-1] + 1]] - t0)
        row = {"phase": k, "t0": t0, "t1": t1, "rms_e": _rms(e[idx]), "peak_e": float(np.linalg.norm(e[idx], axis=1).max()),
               "recovery_time": recovery, "rms_u": _rms(u[idx]) if u.size else float("nan"),
               "mass_error_end": None, "mass_error_rms": None}
        if mass is not None and truths is not None and truths[k] is not None:
            d = mass[idx] - truths[k]
            row["mass_error_end"] = float(d[-1])
            row["mass_error_rms"] = float(np.sqrt(np.mean(d * d)))
        out.append(row)
    return out


def period_rms(result: SimulationResult, period: float, *, t0: float = 0.0) -> np.ndarray:
    """(P, nv): RMS of e_j over each whole period [t0 + p T, t0 + (p + 1) T) inside the run."""
    if not period > 0:
        raise ConfigurationError(f"period: expected > 0, got {period!r}")
    t = result.t
    P = math.floor((t[-1] - t0) / period + 1e-9) if t.size else 0
    rows = []
    for p in range(P):
        sel = (t >= t0 + p * period - 1e-12) & (t < t0 + (p + 1) * period - 1e-12)
        rows.append(np.sqrt(np.mean(result.e[sel] ** 2, axis=0)))
    return np.array(rows).reshape(P, result.e.shape[1])


def payload_mass_estimate(result: SimulationResult, par) -> np.ndarray | None:
    """The applied model's payload-mass estimate m̂(t) (K,), or None (module doc)."""
    from .payload import payload_mass

    if "theta" not in result.signals or not getattr(par, "free", ()) or par.free[-1] != "payload.Izz":
        return None
    theta = result.signals["theta"]  # (K, N, m) of N models, or (K, m) of a law with one estimate
    if theta.ndim == 2:
        applied = theta
    else:
        k = np.arange(theta.shape[0])
        applied = theta[k, np.clip(result.sigma.astype(int), 0, theta.shape[1] - 1)]
    m = payload_mass(par, applied)
    return None if m is None else np.asarray(m, float)


# ====================================================================== the runs
def _variant(data: dict, name: str) -> dict:
    """The configuration ``data`` with controller ``name`` (a scheme or a registered kind)."""
    from .control import registry

    d = copy.deepcopy(data)
    table = dict(d.get("controller", {})) if isinstance(d.get("controller"), dict) else {}
    kind = registry.DEFAULT if name in SCHEMES else name
    options = registry.kind(kind).options
    d["controller"] = {"kind": kind, **{k: v for k, v in table.items() if k in options}}
    if (name == "single" or not registry.kind(kind).multiple) and isinstance(d.get("models"), list):
        d["models"] = d["models"][:1]  # the single model, and a kind of one set of estimates: the first
    if name not in SCHEMES and not registry.kind(kind).multiple and isinstance(d.get("bounds"), dict):
        # the θ_D / θ_C boxes are the thesis scheme's (its predictors invert D̂): the baselines adapt θ only,
        # and a kind that reads bounds.theta_D.physical (Slotine–Li) keeps that key (docs/physical.md#slotineli)
        keep = _physical_only(d["bounds"].get("theta_D")) and registry.kind(kind).physical
        d["bounds"] = {k: v for k, v in d["bounds"].items() if k == "theta" or (k == "theta_D" and keep)}
    return d


def _physical_only(table) -> bool:
    """Whether a bounds.theta_D table is ``physical = ...`` alone (no box)."""
    return isinstance(table, dict) and set(table) == {"physical"}


def available_controllers(data: dict) -> list[str]:
    """Every controller a configuration can be compared with: "single", "multiple" (with two or
    more [[models]]), and each registered kind other than the thesis scheme whose needs are met."""
    from .control import registry

    models = data.get("models") if isinstance(data.get("models"), list) else []
    out = [s for s, ok in (("single", bool(models)), ("multiple", len(models) > 1)) if ok]
    out += [k for k, kind in registry.kinds().items() if k != registry.DEFAULT and (models or not kind.needs_models)]
    return out


def controller_names(data: dict, controllers, label: str) -> list[str]:
    """The controllers to compare: ``controllers`` (a list of names, each a scheme or a registered
    kind whose needs ``data`` meets), or every one available (None)."""
    from .control import registry

    valid = available_controllers(data)
    if controllers is None:
        return valid
    known = [*SCHEMES, *(k for k in registry.kinds() if k != registry.DEFAULT)]
    if isinstance(controllers, str) or not isinstance(controllers, (list, tuple)) or not controllers:
        raise ConfigurationError(f"controllers: expected a non-empty list of names ({', '.join(known)}), got {controllers!r}")
    for n in controllers:
        if not isinstance(n, str) or n not in known:
            raise ConfigurationError(f"controllers: {unknown_name('controller', n, known)}")
        if n not in valid:
            raise ConfigurationError(f"{label}: controller {n!r}: this configuration does not meet its needs "
                                     f"({'two or more [[models]]' if n == 'multiple' else '[[models]] tables'})")
    return list(dict.fromkeys(controllers))


@dataclass
class Comparison:
    """What :func:`compare` ran: ``runs`` {controller: RunConfig}, ``results`` {controller:
    SimulationResult}, ``metrics`` {controller: [phase dicts]}, ``periods`` {controller: (P, nv)}
    (periodic trajectories), ``skipped`` {controller: why}, ``failed`` {controller: the
    divergence or failure that stopped its run (its metrics are of the partial result, up
    to there)}, ``mass_truth`` per phase or None."""

    name: str
    runs: dict = field(default_factory=dict)
    results: dict = field(default_factory=dict)
    metrics: dict = field(default_factory=dict)
    periods: dict = field(default_factory=dict)
    period: float | None = None
    skipped: dict = field(default_factory=dict)
    failed: dict = field(default_factory=dict)
    mass_truth: list | None = None
    tol: float = 0.02
    events: list = field(default_factory=list)

    def events_of(self, result: SimulationResult):
        """The events that split ``result`` into phases: its own ``info["events"]`` (recorded
        by the simulation), else the configuration's [[plant.events]]."""
        return None if "events" in result.info else self.events


def _period(traj) -> float | None:
    from .trajectories import Sinusoid

    if isinstance(traj, Sinusoid):
        w = np.asarray(traj.omega, float)[np.asarray(traj.amplitude, float) != 0]
        if w.size and np.all(w == w[0]) and w[0] > 0:
            return float(2 * np.pi / w[0])
    return None


def _mass_truth(data: dict, cfg, phases: int) -> list | None:
    """The payload mass held on the adapted link in each phase, from [plant] and its events
    (as the run configuration read them: a mass or a time may be arithmetic, "3/2")."""
    from .config_plant import payload_table

    par = data.get("parametrization", {})
    if not isinstance(par, dict) or "payload" not in par:
        return None
    last = cfg.robot.link_names[-1]
    link = par["payload"].get("link", last)
    raw = (data.get("plant", {}) or {}).get("payload", [])

    def mass_of(payloads):
        return float(sum(p.mass for p in payloads if p.link == link))

    base = held = mass_of(payload_table(p, cfg.robot, "plant.payload") for p in (raw if isinstance(raw, list) else [raw]))
    truths = [held]  # the arm's own payload, from the start
    for ev in sorted(cfg.plant_options.get("events") or [], key=lambda ev: ev.t):
        if ev.payload is not None:  # picked up: held with what is held already (mmac.PlantEvent)
            held += mass_of([ev.payload])
        elif ev.drop:  # every payload picked up so far is put down
            held = base
        truths.append(held)
    return truths[:phases] + [held] * max(0, phases - len(truths))


def compare(source, *, controllers=None, t_final=None, dt=None, tol: float = 0.02, progress=None,
            reuse: dict | None = None) -> Comparison:
    """Run the configuration ``source`` (a TOML path or a parsed dict) with each controller.

    ``controllers``: names (a scheme or a kind); default: :func:`available_controllers`,
    ``progress(controller, done, total)`` optional;
    where a default one that cannot be built from this configuration is skipped (its reason
    kept in ``skipped``) and a named one that cannot is an error. ``reuse``: the build
    cache of :func:`~mmac.config.parse_config`, shared with :func:`planned_paths` (the
    command line's check of the files), so that the arm is built and its box certified once."""
    from .config import parse_config

    tol = check_scalar(tol, "tol", positive=True)  # (before the runs, not after the first one)
    # the overrides once, not once per controller (a bad --t-final was reported 9 times)
    t_final = None if t_final is None else check_scalar(t_final, "t_final (--t-final)", positive=True)
    dt = None if dt is None else check_scalar(dt, "dt (--dt)", positive=True)
    reuse = {} if reuse is None else reuse  # (the arm, parametrization and θ_D box: built and certified once)
    data, base, label = (source, ".", "<config>") if isinstance(source, dict) else _read(source, reuse)
    names = controller_names(data, controllers, label)
    asked = controllers is not None
    out = Comparison(name=str(data.get("name", Path(label).stem if label != "<config>" else "compare")), tol=tol)
    for n in names:
        try:
            out.runs[n] = parse_config(_variant(data, n), base_dir=base, source=f"{label} [{n}]", t_final=t_final, dt=dt,
                                       reuse=reuse)
        except MmacError as exc:
            if asked:
                raise
            out.skipped[n] = str(exc)
    if not out.runs:
        raise ConfigurationError(f"{label}: no controller could be built: " + "; ".join(f"{k}: {v}" for k, v in out.skipped.items()))
    out.events = [{"t": ev.t} for ev in next(iter(out.runs.values())).plant_options.get("events") or []]
    for n, cfg in out.runs.items():
        try:
            res = cfg.simulate(progress=None if progress is None else (lambda d, t, n=n: progress(n, d, t)))
        except SimulationError as exc:  # a controller that diverges is a result too: kept up to there
            if exc.partial is None or exc.partial.t.size == 0:
                out.skipped[n] = f"failed at once: {exc}"
                continue
            res, out.failed[n] = exc.partial, str(exc)
        out.results[n] = res
        events = out.events_of(res)
        phases = phase_bounds(res, events)
        if out.mass_truth is None:
            out.mass_truth = _mass_truth(data, cfg, len(phases))
        mass = payload_mass_estimate(res, cfg.par)
        out.metrics[n] = phase_metrics(res, events=events, tol=tol, mass=mass, mass_truth=out.mass_truth if mass is not None else None)
        out.period = _period(cfg.trajectory)
        if out.period is not None:
            out.periods[n] = period_rms(res, out.period)
    return out


# ====================================================================== the files
def _fmt(x, unit="") -> str:
    if x is None:
        return "—"
    return f"{x:.4g}{unit}"


def planned_paths(source, out_dir, controllers=None, *, replay: bool = True, reuse: dict | None = None) -> list[Path]:
    """Every file :func:`write_comparison` may write for ``source`` (checked before the runs;
    ``reuse`` as :func:`compare`'s)."""
    data, _, label = (source, ".", "<config>") if isinstance(source, dict) else _read(source, reuse)
    names = controller_names(data, controllers, label)
    par = data.get("parametrization", {})
    return comparison_paths(out_dir, names, payload=isinstance(par, dict) and "payload" in par, replay=replay)


def _read(source, reuse: dict | None = None):
    """(data, base folder, label) of a TOML path, after the file's own checks (those of
    :func:`mmac.config.load_config`; ``reuse`` as :func:`~mmac.config.parse_config`'s)."""
    from .config import parse_config
    from .config_values import read_toml

    if not isinstance(source, (str, os.PathLike)):
        raise ConfigurationError(f"source: expected the path of a TOML run configuration or its tables (a dict), "
                                 f"got {type(source).__name__} {source!r}")
    path = Path(source)
    data = read_toml(path, "config")
    base = path.resolve().parent
    with warnings.catch_warnings():  # its warnings come again with each controller
        warnings.simplefilter("ignore")
        parse_config(copy.deepcopy(data), base_dir=base, source=str(path), reuse=reuse)
    return data, base, str(path)


def comparison_paths(out_dir, names, *, payload: bool, replay: bool) -> list[Path]:
    out_dir = Path(out_dir)
    paths = [out_dir / "compare.json", out_dir / "compare.md", *(out_dir / f"compare_{s}.png" for s in ("e", "u", "q"))]
    if payload:
        paths.append(out_dir / "compare_payload.png")
    for n in names:
        paths += [out_dir / f"{n}.npz", out_dir / f"{n}.json"] + ([out_dir / f"{n}.html"] if replay else [])
    return paths


def markdown(c: Comparison) -> str:
    """compare.md: one row per controller and phase; the per-period table for a periodic trajectory."""
    lines = [f"# {c.name}: controllers compared", "",
             (f"Phases lie between the plant's events. RMS and peak of ‖e‖ (rad or m), recovery: the time from the "
              f"phase's start until ‖e‖∞ stays ≤ {c.tol:g} (— : not within the phase), RMS of ‖u‖ (N·m or N), the "
              "payload-mass estimate's error at the phase's end (kg; — : no payload adapted)."), "",
             "| controller | phase | t (s) | RMS ‖e‖ | peak ‖e‖ | recovery (s) | RMS ‖u‖ | mass error (kg) |",
             "|---|---|---|---|---|---|---|---|"]
    for n, rows in c.metrics.items():
        for r in rows:
            lines.append(f"| {n} | {r['phase'] + 1} | {r['t0']:.3g}–{r['t1']:.3g} | {_fmt(r['rms_e'])} | {_fmt(r['peak_e'])} | "
                         f"{_fmt(r['recovery_time'])} | {_fmt(r['rms_u'])} | {_fmt(r['mass_error_end'])} |")
    P = max((v.shape[0] for v in c.periods.values()), default=0)
    if c.periods and P == 0:
        lines += ["", f"The trajectory is periodic (T = {c.period:.4g} s), but the run is shorter than one period: no "
                  "per-period errors."]
    elif c.periods:
        lines += ["", (f"Mean over the joints of each joint's RMS error over period p (T = {c.period:.4g} s; Lee, Kwon & "
                       "Park 2018's metric), rad:"), "", "| controller | " + " | ".join(f"p = {p + 1}" for p in range(P)) + " |",
                  "|---|" + "---|" * P]
        for n, v in c.periods.items():
            means = [f"{x:.4g}" for x in v.mean(axis=1)]  # a run stopped early has fewer whole periods
            lines.append(f"| {n} | " + " | ".join(means + ["—"] * (P - len(means))) + " |")
    if c.failed:
        lines += ["", "Stopped (the rows above are up to there): " + "; ".join(f"{k} ({v})" for k, v in c.failed.items())]
    if c.skipped:
        lines += ["", "Skipped: " + "; ".join(f"{k} ({v})" for k, v in c.skipped.items())]
    return "\n".join(lines) + "\n"


def _payload_figure(c: Comparison, masses: dict):
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.0, 3.0), layout="constrained")
    ax = fig.add_subplot()
    for n, m in masses.items():
        ax.plot(c.results[n].t, m, lw=1.1, label=n)
    first = next(iter(c.results.values()))
    phases = phase_bounds(first, c.events_of(first))
    if c.mass_truth is not None:
        for (t0, t1), m in zip(phases, c.mass_truth):
            ax.plot([t0, t1], [m, m], "--", color="k", lw=1.0, label="true" if t0 == phases[0][0] else None)
    for t0, _ in phases[1:]:
        ax.axvline(t0, color="0.5", lw=0.6)
    ax.set_xlabel("t (s)")
    ax.set_ylabel(r"$\hat m$ (kg)")
    ax.set_title("payload-mass estimate of the applied model", fontsize=9)
    ax.legend(fontsize=8)
    return fig


def write_comparison(c: Comparison, out_dir, *, force: bool = False, replay: bool = True) -> list[Path]:
    """DIR/compare.json, compare.md, compare_{e,u,q}.png (+ compare_payload.png), and each
    controller's result (<name>.npz/.json) and replay page (<name>.html)."""
    from . import artifacts, plots
    from .files import write_text_atomic

    masses = {n: m for n in c.results if (m := payload_mass_estimate(c.results[n], c.runs[n].par)) is not None}
    paths = comparison_paths(out_dir, list(c.results), payload=bool(masses), replay=replay)
    artifacts.refuse_overwrite(paths, force=force)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for n, res in c.results.items():
        written += list(res.save(out_dir / n))
        if replay:
            written.append(artifacts.write_replay(res, out_dir / f"{n}.html", robot=c.runs[n].plant))
    for s in ("e", "u", "q"):
        fig = plots.overlay(c.results, signals=(s,), title=f"{c.name}: {plots_title(s)}", robot=next(iter(c.runs.values())).robot)
        written.append(plots.save_figure(fig, out_dir / f"compare_{s}.png"))
    if masses:
        written.append(plots.save_figure(_payload_figure(c, masses), out_dir / "compare_payload.png"))
    doc = {"name": c.name, "tol": c.tol, "controllers": list(c.results), "skipped": c.skipped, "failed": c.failed,
           "mass_truth": c.mass_truth,
           "metrics": c.metrics, "period": c.period,
           "period_rms": {n: {"per_joint": v.tolist(), "mean_over_joints": v.mean(axis=1).tolist()} for n, v in c.periods.items()},
           "metric_definitions": {"rms_e": "sqrt(mean ||e||^2) over the phase", "peak_e": "max ||e||", "recovery_time":
                                  f"from the phase start until max_j |e_j| <= {c.tol:g} to its end", "rms_u": "sqrt(mean ||u||^2)",
                                  "mass_error_end": "payload-mass estimate minus the true mass at the phase end"}}
    written.append(write_text_atomic(out_dir / "compare.json", json.dumps(doc, indent=1, default=float), what="comparison"))
    written.append(write_text_atomic(out_dir / "compare.md", markdown(c), what="comparison"))
    return written


def plots_title(signal: str) -> str:
    return {"e": "tracking errors e(t)", "u": "torques u(t)", "q": "q against q_d"}[signal]
