"""Panda with an unknown payload: adapt the last link, switch among payload guesses.

The use case mmac is for (not a thesis figure; the scheme is that of Ch. 4): a
Franka Panda (fingers locked, nv = 7) picks up an object of unknown mass. Links 1–6
are known from the URDF; only the last body (link 7 with the hand merged into it)
is adapted, ``mmac.parametrize(robot, known=robot.link_names[:-1])``. N = 4 models
start from the parameters the arm would have with a 0, 1, 2 or 3 kg point payload
at the grasp point, θ_(i)(0) = ``par.thetas_of(robot.with_payload(m_i, com=p)
.dynamic_parameters())``, and the switching rule (4.17) (λ, T_min) applies the model
whose prediction error cost (4.16) is smallest. The plant carries a payload that is
none of the guesses (default 1.8 kg, slightly off the grasp point, with its own
inertia). The run is a minimum-jerk point-to-point move followed by a hold.

The θ_D box (Assumption 3.1). A box that holds all four guesses in the raw link-7
parameters (m, mx, …, Izz about the joint origin, the default numeric θ_D here) is
printed too: it FAILS the certificate, because its vertices combine a small mass
with a large first moment (an inertia no body has). So θ_D is declared instead in
coordinates about the grasp point p (m, h = m c − m p, and the inertia about p,
``payload_coordinates``): a payload at p changes only m, the guesses differ in one
coordinate, and a box with small margins on the others passes
``mmac.certify_inertia_box`` (exact over the box vertices, sampled in q). θ and θ_C
keep the default numeric parametrization.

It compares the single model that guesses 0 kg with the four switched models and
prints which model is applied over time, the switch log with the costs J, and the
tracking metrics of both, with how far the applied model's θ_D mass coordinate moved;
``--out DIR`` saves both runs, the ŝ(0) run below and ``panda_overlay.png`` (the runs
overlaid).

ŝ(0) and θ_D. With ŝ(0) = 0 the applied model's predictor gives ŝ̇ = −Λ1 ŝ
(3.41)–(3.42): ŝ stays 0, and the laws (3.19)–(3.20), driven by Y_D(q, ŝ̇)ᵀ s̃ and
Y_C(q, q̇, ŝ)ᵀ s̃, leave θ_D and θ_C where they started (the table's change is exactly
0). A short third run (the single model with ŝ(0) = 0.1·1 rad/s over the first second,
by when ŝ(t) = e^{−Λ1 t} ŝ(0) is down to e^{−5}) shows what a nonzero ŝ(0) does:
measured (dt = 1 ms), θ_D's mass moves by −0.0003 kg against a 1.8 kg payload, and the
first second's ISE grows from 2.56e-3 to 2.66e-3 rad² s. A model that starts near the payload (the switched run's
2 kg guess) is what brings D̂ near the plant's. See ``docs/notes_s_hat.md``.

    python examples/panda_payload.py [--payload-mass 1.8] [--t-final 4] [--dt 1e-3] [--out DIR] [--quick]

Gains (chosen by measuring runs of this example): K0 = 30·diag(D(q0)),
Λ = 5, Λ1 = 5, Γ = 2, Γ_D = Γ_C = 0.1, λ = 2, T_min = 0.1 s. The benefit of switching
depends on how slowly a single model adapts: with ``--gamma 20`` the single model
alone fixes its gravity error within a few tenths of a second and tracks *better*
than the switched models (measured, 4 s at 1 ms: ISE 9.4e-5 against 2.2e-4 rad² s,
max ‖e‖∞ 15.9 against 18.8 mrad).
``--quick`` (for CI) runs 1.5 s at dt = 2 ms with a coarser certificate.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

import mmac
from mmac import AdaptiveController, AdaptiveModel, MinimumJerk, simulate

LOCKED_JOINTS = ("panda_finger_joint1", "panda_finger_joint2")
#: Grasp point in panda_link7's joint frame: flange 0.107 m + hand to fingertip centre ≈ 0.103 m.
GRASP_POINT = np.array([0.0, 0.0, 0.21])
GUESSES = (0.0, 1.0, 2.0, 3.0)  # payload masses the N models assume (kg)
#: The true payload: mass given on the command line, this centre of mass (link-7 frame),
#: and the inertia of a 6 cm cube of that mass about it.
TRUE_COM = np.array([0.003, -0.002, 0.215])
Q_START = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])  # Panda's "ready" pose
Q_GOAL = np.array([0.5, -0.3, -0.4, -1.8, 0.3, 1.9, 0.3])
MOVE_DURATION = 1.5  # s, then the goal is held
#: Margins of the θ_D box beyond the guesses, per payload coordinate (see payload_coordinates).
MASS_MARGIN = (0.3, 0.5)  # kg below the lightest and above the heaviest guess
MARGINS = {"h": 0.01, "hz": 0.015, "I": 0.003, "Ioff": 0.001, "Izz": 0.0015}
GAINS = {"kappa": 30.0, "Lambda": 5.0, "Lambda1": 5.0, "Gamma": 2.0, "Gamma_D": 0.1, "Gamma_C": 0.1}
TOLERANCES = (0.005, 0.01)
S_HAT0 = 0.1  # rad/s: ŝ(0) = S_HAT0·1 in the short ŝ(0) run (0 in the others)
S_HAT_HORIZON = 1.0  # s, the ŝ(0) run: ŝ(t) = exp(−Λ1 t) ŝ(0) is down to exp(−5) by then


# ============================================================================ parameters
def payload_coordinates(link: str, p) -> dict:
    """θ_D declared as link ``link``'s inertia about the point p (its joint frame):

    m;  h = (mx, my, mz) − m p (first moment about p);  I_p = I_o − (2 h_o·p − m|p|²) 1
    + h_o pᵀ + p h_oᵀ − m p pᵀ (inertia about p, from the one about the joint origin, I_o).

    An invertible linear map of the link's 10 parameters, so it parametrizes D exactly
    (mmac checks it); a point mass added at p changes m only.
    """
    p = np.asarray(p, float)
    n = {s: f"{link}.{s}" for s in ("m", "mx", "my", "mz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")}
    axis = dict(zip("xyz", p))
    h_o = {a: n[f"m{a}"] for a in "xyz"}
    out = {"m": {n["m"]: 1.0}}
    for a in "xyz":
        out[f"h{a}"] = {h_o[a]: 1.0, n["m"]: -float(axis[a])}
    for ab in ("xx", "xy", "yy", "xz", "yz", "zz"):
        a, b = ab
        terms = [(n[f"I{ab}"], 1.0), (h_o[a], axis[b]), (h_o[b], axis[a]), (n["m"], -axis[a] * axis[b])]
        if a == b:
            terms += [(h_o[k], -2.0 * axis[k]) for k in "xyz"] + [(n["m"], float(p @ p))]
        c: dict[str, float] = {}
        for key, val in terms:
            c[key] = c.get(key, 0.0) + float(val)
        out[f"I{ab}@p"] = {k: v for k, v in c.items() if v != 0.0}
    return out


def guess_thetas(par, robot, guesses, com) -> list:
    """(θ, θ_D, θ_C) of the arm carrying a point payload of each guessed mass at ``com``."""
    out = []
    for m in guesses:
        arm = robot.with_payload(m, com=com)
        out.append(par.thetas_of(arm.dynamic_parameters()))
    return out


def theta_D_box(par, thetas) -> tuple[np.ndarray, np.ndarray]:
    """The hull of the guesses' θ_D, widened by MASS_MARGIN / MARGINS per coordinate."""
    TD = np.array([t[1] for t in thetas])
    lo, hi = TD.min(axis=0), TD.max(axis=0)
    pad = np.empty(par.m_D)
    for j, name in enumerate(par.theta_D_names):
        if name == "m":
            pad[j] = 0.0
        elif name in ("hx", "hy"):
            pad[j] = MARGINS["h"]
        elif name == "hz":
            pad[j] = MARGINS["hz"]
        elif name in ("Ixx@p", "Iyy@p"):
            pad[j] = MARGINS["I"]
        elif name == "Izz@p":
            pad[j] = MARGINS["Izz"]
        else:
            pad[j] = MARGINS["Ioff"]
    lo, hi = lo - pad, hi + pad
    k = par.theta_D_names.index("m")
    lo[k] -= MASS_MARGIN[0]
    hi[k] += MASS_MARGIN[1]
    return lo, hi


def raw_box(par_raw, robot, com) -> tuple[np.ndarray, np.ndarray]:
    """The same kind of box on the raw link-7 parameters: hull of the guesses + 10% of its width + 1e-3."""
    TD = np.array([t[1] for t in guess_thetas(par_raw, robot, GUESSES, com)])
    lo, hi = TD.min(axis=0), TD.max(axis=0)
    pad = 0.1 * (hi - lo) + 1e-3
    return lo - pad, hi + pad


# ============================================================================ control
def make_controller(par, robot, thetas, box, *, dt, lam, T_min, gains=GAINS, s_hat=None) -> AdaptiveController:
    """An AdaptiveController with one model per (θ, θ_D, θ_C) in ``thetas``, all with the same
    gains and ŝ(0) = ``s_hat`` (default 0)."""
    K0 = np.diag(gains["kappa"] * np.diag(robot.mass_matrix(Q_START)))  # ≈ a 30/s bandwidth per joint
    models = [
        AdaptiveModel(theta, theta_D, theta_C, s_hat=s_hat, K0=K0, Lambda1=gains["Lambda1"], Gamma=gains["Gamma"],
                      Gamma_D=gains["Gamma_D"], Gamma_C=gains["Gamma_C"])
        for theta, theta_D, theta_C in thetas
    ]
    return AdaptiveController(par, models, Lambda=gains["Lambda"], theta_D_bounds=box, lam=lam, T_min=T_min, dt=dt)


def payload_estimate(par, res, link: str, m_link: float) -> float:
    """The payload mass the applied model's gravity parameters imply at the end (kg)."""
    k = par.theta_names.index(f"{link}.m", par.gravity.start)
    return float(res.theta[-1, res.sigma[-1], k] - m_link)


def theta_D_mass(par, res, t_end: float | None = None) -> tuple[float, float]:
    """(start, change up to ``t_end`` (default: the end)) of the applied model's θ_D mass coordinate ``m`` (kg)."""
    k = par.theta_D_names.index("m")
    n = res.t.size if t_end is None else int(np.searchsorted(res.t, t_end + 1e-12))
    i = res.sigma[n - 1]
    return float(res.theta_D[0, i, k]), float(res.theta_D[n - 1, i, k] - res.theta_D[0, i, k])


def s_hat_report(par, runs: dict, true_m: float, t_end: float) -> list[str]:
    """Lines comparing ŝ(0) = 0 with ŝ(0) ≠ 0 over [0, ``t_end``]: the applied model's θ_D mass
    coordinate's change, ‖Δθ_C‖∞ and the ISE (``runs``: {label: result})."""
    lines = [f"ŝ(0) and θ_D over the first {t_end:g} s (the plant's θ_D mass coordinate is {true_m:.4f} kg):"]
    w = max(len(label) for label in runs)
    for label, r in runs.items():
        n = int(np.searchsorted(r.t, t_end + 1e-12))
        i = r.sigma[n - 1]
        start, change = theta_D_mass(par, r, t_end)
        dC = float(np.abs(r.theta_C[n - 1, i] - r.theta_C[0, i]).max())
        ise = float(np.trapezoid(np.sum(r.e[:n] ** 2, axis=1), r.t[:n]))
        lines.append(f"  {label:{w}}  θ_D mass {start:.4f} kg, change {change:+.2e} kg; ‖Δθ_C‖∞ {dC:.2e}; ISE {ise:.3e} rad² s")
    lines.append("With ŝ(0) = 0 the applied model's predictor keeps ŝ = 0 (3.41)–(3.42), so its θ_D and θ_C do not move\n"
                 f"(3.19)–(3.20); a nonzero ŝ(0) moves them only while ŝ(t) = exp(−Λ1 t) ŝ(0) lasts (1/Λ1 = "
                 f"{1 / GAINS['Lambda1']:g} s). The switched\nrun applies a model whose θ_D starts near the plant's.")
    return lines


def timeline(res, times) -> str:
    """The applied model (1-based) at the given times."""
    idx = np.clip(np.searchsorted(res.t, np.asarray(times) - 1e-12), 0, res.t.size - 1)
    return ", ".join(f"t = {res.t[i]:.2f} s: {res.sigma[i] + 1}" for i in idx)


def _row(label, vals, fmt):
    return (label, *(fmt(v) for v in vals))


def report(runs: dict, par, link: str, m_link: float, guesses, t_move: float) -> None:
    """Print the model timeline, the switch log and a metrics table of both runs."""
    names = list(runs)
    res = runs["multiple"]
    marks = sorted({0.0, *[float(x) for x in np.arange(0.05, 0.31, 0.05)], 0.5, 1.0, t_move, *np.arange(2.0, res.t[-1] + 1e-9, 1.0), float(res.t[-1])})
    print("applied model over time (multiple; model i guesses " + ", ".join(f"{i + 1}: {m:g} kg" for i, m in enumerate(guesses)) + "):")
    print("  " + timeline(res, [t for t in marks if t <= res.t[-1]]))
    print("switch log (J = costs (4.16) of models 1..N at the switch):")
    for sw in res.switches or [None]:
        if sw is None:
            print("  no switch")
        else:
            print(f"  t = {sw['t']:.3f} s: model {sw['from_model'] + 1} → {sw['to_model'] + 1}, J = "
                  + "[" + ", ".join(f"{j:.3g}" for j in sw["J"]) + "]")
    print("final J: [" + ", ".join(f"{j:.3g}" for j in res.J[-1]) + "]")
    print()
    err = {k: np.abs(r.e).max(axis=1) for k, r in runs.items()}
    k_move = {k: int(np.searchsorted(r.t, min(t_move, r.t[-1]) - 1e-12)) for k, r in runs.items()}
    rows = [
        _row("max ‖e‖∞ (mrad)", [err[k].max() for k in names], lambda v: f"{1e3 * v:.2f}"),
        _row(f"‖e‖∞ at t = {min(t_move, res.t[-1]):g} s, end of move (mrad)", [err[k][k_move[k]] for k in names], lambda v: f"{1e3 * v:.2f}"),
        _row("final ‖e‖∞ (mrad)", [err[k][-1] for k in names], lambda v: f"{1e3 * v:.3f}"),
        _row("RMS ‖e‖₂ (mrad)", [np.sqrt(np.mean(np.sum(runs[k].e ** 2, axis=1))) for k in names], lambda v: f"{1e3 * v:.2f}"),
        _row("ISE ∫‖e‖² dt (rad² s)", [runs[k].ise().sum() for k in names], lambda v: f"{v:.3e}"),
    ]
    for tol in TOLERANCES:
        rows.append(_row(f"convergence time, ‖e‖∞ ≤ {1e3 * tol:g} mrad", [runs[k].convergence_time(tol) for k in names],
                         lambda v: "not within run" if v is None else f"{v:.3f} s"))
    rows += [
        _row("peak |u| over joints (N m)", [np.abs(runs[k].u).max() for k in names], lambda v: f"{v:.2f}"),
        _row("final applied model", [runs[k].sigma[-1] + 1 for k in names], str),
        _row("payload implied by θ̂ (gravity part, kg)", [payload_estimate(par, runs[k], link, m_link) for k in names], lambda v: f"{v:.3f}"),
        _row("θ_D mass coordinate m at t = 0 (kg)", [theta_D_mass(par, runs[k])[0] for k in names], lambda v: f"{v:.4f}"),
        _row("θ_D mass coordinate's change over the run (kg)", [theta_D_mass(par, runs[k])[1] for k in names],
             lambda v: f"{v:+.2e}"),
        _row("wall time (s)", [runs[k].info["wall_time_s"] for k in names], lambda v: f"{v:.1f}"),
    ]
    heads = [HEADS[k].format(N=len(guesses), s=S_HAT0) for k in names]
    w0 = max(len(r[0]) for r in rows)
    w = [max(len(h), *(len(r[i + 1]) for r in rows)) for i, h in enumerate(heads)]
    print(f"  {'':{w0}}" + "".join(f"  {h:>{wi}}" for h, wi in zip(heads, w)))
    for r in rows:
        print(f"  {r[0]:{w0}}" + "".join(f"  {v:>{wi}}" for v, wi in zip(r[1:], w)))


#: column heads of the runs' table
HEADS = {"single": "single (guess 0 kg)", "multiple": "multiple (N = {N})"}


# ============================================================================ main
def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--payload-mass", type=float, default=1.8, help="the plant's (unknown) payload in kg (default: %(default)s)")
    ap.add_argument("--t-final", type=float, default=None, help="horizon in s (default 4, or 1.5 with --quick)")
    ap.add_argument("--dt", type=float, default=None, help="control period and RK4 step in s (default 1e-3, or 2e-3 with --quick)")
    ap.add_argument("--lam", type=float, default=2.0, help="forgetting factor λ of the cost (4.16) (default: %(default)s)")
    ap.add_argument("--T-min", type=float, default=0.1, help="dwell time between switches in s (default: %(default)s)")
    ap.add_argument("--gamma", type=float, default=GAINS["Gamma"], help="adaptation gain Γ of every model (default: %(default)s)")
    ap.add_argument("--samples", type=int, default=None, help="configurations the certificate samples (default 2000, or 200 with --quick)")
    ap.add_argument("--out", type=Path, default=None, metavar="DIR", help="save the runs there (panda_single/single_s_hat/multiple .npz + .json) and their overlay")
    ap.add_argument("--quick", action="store_true", help="a short run for CI (1.5 s at dt = 2 ms, coarse certificate)")
    args = ap.parse_args(argv)
    t_final = args.t_final if args.t_final is not None else (1.5 if args.quick else 4.0)
    dt = args.dt if args.dt is not None else (2e-3 if args.quick else 1e-3)
    samples = args.samples if args.samples is not None else (200 if args.quick else 2000)

    robot = mmac.load_robot("panda", locked_joints=LOCKED_JOINTS)
    link = robot.link_names[-1]
    known = robot.link_names[:-1]
    par = mmac.parametrize(robot, known=known, D=payload_coordinates(link, GRASP_POINT))
    print(f"{robot!r}; adapting {link} only (known: {', '.join(known)}): m = {par.m}, m_D = {par.m_D}, m_C = {par.m_C}")
    print(f"θ_D about the grasp point p = {GRASP_POINT.tolist()} m: {', '.join(par.theta_D_names)}")

    thetas = guess_thetas(par, robot, GUESSES, GRASP_POINT)
    lo, hi = theta_D_box(par, thetas)

    # Assumption 3.1: first the naive box on the raw parameters, then ours
    par_raw = mmac.parametrize(robot, known=known)
    cert_raw = mmac.certify_inertia_box(par_raw, *raw_box(par_raw, robot, GRASP_POINT), samples=min(samples, 300))
    print(f"\nnaive box on the raw link parameters ({', '.join(par_raw.theta_D_names)}), hull of the guesses + 10%: "
          f"{cert_raw.verdict.upper()}, min λ(D̂) = {cert_raw.min_eigenvalue:.4g} (so it is not used)")
    t0 = time.perf_counter()
    cert = mmac.certify_inertia_box(par, lo, hi, samples=samples)
    print("our box: " + ", ".join(f"{n} ∈ [{a:.4g}, {b:.4g}]" for n, a, b in zip(par.theta_D_names, lo, hi)))
    print(cert.summary() + f" ({time.perf_counter() - t0:.1f} s)")
    if not cert.passed:
        print("WARNING: the box does not pass the certificate; D̂ may become singular (this run is only a bound check)")

    inertia = args.payload_mass * 0.06**2 / 6 * np.eye(3)  # a 6 cm cube
    plant = robot.with_payload(args.payload_mass, com=TRUE_COM, inertia=inertia)
    true_D = par.thetas_of(plant.dynamic_parameters())[1]
    inside = bool(np.all((true_D >= lo) & (true_D <= hi)))
    closest = int(np.argmin([abs(args.payload_mass - m) for m in GUESSES]))
    print(f"\nplant: payload {args.payload_mass:g} kg at {TRUE_COM.tolist()} m (link-7 frame), own inertia of a 6 cm cube; "
          f"its θ_D is {'inside' if inside else 'OUTSIDE'} the box; closest guess: model {closest + 1} ({GUESSES[closest]:g} kg)")
    traj = MinimumJerk(Q_START, Q_GOAL, MOVE_DURATION)
    print(f"trajectory: minimum-jerk move ‖Δq‖∞ = {np.abs(Q_GOAL - Q_START).max():.3f} rad in {MOVE_DURATION:g} s, then hold; "
          f"{t_final:g} s at dt = {dt:g} s (rk4); λ = {args.lam:g}, T_min = {args.T_min:g} s, Γ = {args.gamma:g}\n")

    runs = {}
    for name, idx in (("single", [0]), ("multiple", list(range(len(GUESSES))))):
        ctrl = make_controller(par, robot, [thetas[i] for i in idx], (lo, hi), dt=dt, lam=args.lam, T_min=args.T_min,
                               gains={**GAINS, "Gamma": args.gamma})
        path = None if args.out is None else args.out / f"panda_{name}"
        t0 = time.perf_counter()
        runs[name] = simulate(plant, ctrl, traj, Q_START, np.zeros(robot.nv), t_final=t_final, dt=dt, save_path=path)
        runs[name].info["wall_time_s"] = time.perf_counter() - t0
    t_s = min(t_final, S_HAT_HORIZON)  # the ŝ(0) ≠ 0 run: the single model, while ŝ lasts
    ctrl = make_controller(par, robot, [thetas[0]], (lo, hi), dt=dt, lam=args.lam, T_min=args.T_min,
                           gains={**GAINS, "Gamma": args.gamma}, s_hat=S_HAT0 * np.ones(robot.nv))
    probe = simulate(plant, ctrl, traj, Q_START, np.zeros(robot.nv), t_final=t_s, dt=dt,
                     save_path=None if args.out is None else args.out / "panda_single_s_hat")

    m_link = float(robot.dynamic_parameters()[10 * (robot.nv - 1)])
    report(runs, par, link, m_link, GUESSES, MOVE_DURATION)
    labels = {"single": "ŝ(0) = 0, single model", "single_s_hat": f"ŝ(0) = {S_HAT0:g}·1, single model",
              "multiple": f"ŝ(0) = 0, {len(GUESSES)} models"}
    three = {labels["single"]: runs["single"], labels["single_s_hat"]: probe, labels["multiple"]: runs["multiple"]}
    print("\n" + "\n".join(s_hat_report(par, three, float(true_D[par.theta_D_names.index("m")]), t_s)))
    if args.out is not None:
        from mmac.plots import overlay, save_figure

        fig = overlay(three, signals=("q", "e", "u"), robot=robot, title="Panda with an unknown payload: the runs overlaid")
        save_figure(fig, args.out / "panda_overlay.png")
        print(f"\nsaved: {args.out / 'panda_single'}.npz/.json, {args.out / 'panda_single_s_hat'}.npz/.json, "
              f"{args.out / 'panda_multiple'}.npz/.json, {args.out / 'panda_overlay.png'}")
    return 0 if all(r.complete for r in (*runs.values(), probe)) else 1


if __name__ == "__main__":
    raise SystemExit(main())
