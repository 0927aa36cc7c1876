"""UR5 point-to-point motion with a payload the controller does not know.

Not a thesis figure: the single-model scheme of Ch. 3 against the switched models of
Ch. 4 on a 6-joint arm. The UR5 makes a minimum-jerk move (2 s, then holds the goal)
carrying a 1.5 kg payload (slightly off the tool axis, with the inertia of a 6 cm
cube) that is not in its URDF. Links 1–5 are known, ``mmac.parametrize(robot,
known=links 1-5)``; the last link (wrist 3 with the tool) is adapted. The models start
from the URDF arm carrying a guessed point payload at the tool, 0, 1 or 2 kg:
θ_(i)(0) = ``par.thetas_of(robot.with_payload(m_i, com=tool).dynamic_parameters())``.
The θ_D box is the hull of the three guesses widened by 10 % of its width + 0.01; it
holds the plant's θ_D and passes the Assumption 3.1 certificate (printed).

Two runs: the single model that guesses 0 kg (what a controller that trusts the URDF
does), and the three models switched by (4.16)–(4.17). The switched run is
``examples/ur5.toml`` (``mmac run examples/ur5.toml``). Printed: the certificate, a
metrics table of both runs (tracking errors, ISE, the payload mass the applied model's
gravity parameters imply at the end, how far the applied model's θ_D mass entry
moved), the switch log, and what a nonzero ŝ(0) does (below); ``--out DIR`` saves the
runs (``ur5_single``, ``ur5_multiple``, ``ur5_single_s_hat``: ``.npz`` + ``.json``), their
figures and ``ur5_overlay.png`` (the runs overlaid).

ŝ(0) and θ_D. With ŝ(0) = 0 the applied model's predictor gives ŝ̇ = −Λ1 ŝ
(3.41)–(3.42), so ŝ(t) = 0 and the laws (3.19)–(3.20), driven by Y_D(q, ŝ̇)ᵀ s̃ and
Y_C(q, q̇, ŝ)ᵀ s̃, leave θ_D and θ_C where they started: the single model's θ_D mass
entry moves by exactly 0 kg. A third, short run (the single model with ŝ(0) =
0.1·1 rad/s, over the first second, by when ŝ(t) = e^{−Λ1 t} ŝ(0) is down to e^{−5})
shows what a nonzero ŝ(0) does: θ_D and θ_C move, but only while ŝ lasts, and the
mismatch ŝ(0) ≠ s(0) costs tracking early on. Measured (dt = 1 ms): the θ_D mass entry
moves by +0.0006 kg against a 1.5 kg payload, and the first second's ISE grows from
1.06e-3 to 1.15e-3 rad² s. What brings D̂ near the plant's is a model that starts
near it: the switched run applies the 2 kg guess's θ_D. See ``docs/notes_s_hat.md``.

    python examples/ur5_payload.py [--payload-mass 1.5] [--t-final 3] [--dt 1e-3] [--out DIR] [--quick]

``--quick`` (for CI) runs 1 s at dt = 2 ms with a coarser certificate.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

import mmac
from mmac import AdaptiveController, AdaptiveModel, MinimumJerk, simulate
from mmac.plots import overlay, run_figures, save_figure

TOOL = np.array([0.0, 0.12, 0.0])  # payload point in wrist_3_link's frame (the flange is at y = 0.0823)
GUESSES = (0.0, 1.0, 2.0)  # kg, one model each
S_HAT0 = 0.1  # rad/s: ŝ(0) = S_HAT0·1 in the short ŝ(0) run (0 in the others)
S_HAT_HORIZON = 1.0  # s, the ŝ(0) run: ŝ(t) = exp(−Λ1 t) ŝ(0) is down to exp(−5) by then
TRUE_COM = np.array([0.004, 0.125, -0.003])
CUBE = 0.06  # m: the payload's inertia is that of a cube of this side
Q_START = np.array([0.0, -1.571, 1.571, -1.571, -1.571, 0.0])
Q_GOAL = np.array([0.8, -1.2, 1.0, -1.2, -1.3, 0.6])
MOVE_DURATION = 2.0  # s, then held
PAD = {"relative": 0.1, "absolute": 0.01}  # of the hull of the guesses
GAINS = {"kappa": 30.0, "Lambda": 5.0, "Lambda1": 5.0, "Gamma": 2.0, "Gamma_D": 0.1, "Gamma_C": 0.1}
LAM, T_MIN = 2.0, 0.1


def guess_box(par, robot) -> tuple[list, np.ndarray, np.ndarray]:
    """(θ, θ_D, θ_C) of each guess, and the padded hull of their θ_D."""
    thetas = [par.thetas_of(robot.with_payload(m, com=TOOL).dynamic_parameters()) for m in GUESSES]
    TD = np.array([t[1] for t in thetas])
    lo, hi = TD.min(axis=0), TD.max(axis=0)
    pad = PAD["relative"] * (hi - lo) + PAD["absolute"]
    return thetas, lo - pad, hi + pad


def controller(par, robot, thetas, box, *, dt: float, s_hat=None) -> AdaptiveController:
    """One model per (θ, θ_D, θ_C) of ``thetas``, all with ŝ(0) = ``s_hat`` (default 0)."""
    g = GAINS
    K0 = np.diag(g["kappa"] * np.diag(robot.mass_matrix(Q_START)))  # ≈ a 30/s bandwidth per joint
    models = [AdaptiveModel(*th, s_hat=s_hat, K0=K0, Lambda1=g["Lambda1"], Gamma=g["Gamma"], Gamma_D=g["Gamma_D"],
                            Gamma_C=g["Gamma_C"]) for th in thetas]
    return AdaptiveController(par, models, Lambda=g["Lambda"], theta_D_bounds=box, lam=LAM, T_min=T_MIN, dt=dt)


def implied_payload(par, res, link: str, m_link: float) -> float:
    """The payload mass the applied model's gravity parameters imply at the end (kg)."""
    k = par.theta_names.index(f"{link}.m", par.gravity.start)
    return float(res.theta[-1, res.sigma[-1], k] - m_link)


def theta_D_mass_change(par, res, link: str, t_end: float | None = None) -> tuple[float, float]:
    """(start, change up to ``t_end`` (default: the end)) of the applied model's θ_D mass entry (``<link>.m``, kg)."""
    k = par.theta_D_names.index(f"{link}.m")
    n = res.t.size if t_end is None else int(np.searchsorted(res.t, t_end + 1e-12))
    i = res.sigma[n - 1]
    return float(res.theta_D[0, i, k]), float(res.theta_D[n - 1, i, k] - res.theta_D[0, i, k])


def s_hat_report(par, runs: dict, link: str, true_mD: float, t_end: float) -> list[str]:
    """Lines comparing ŝ(0) = 0 with ŝ(0) ≠ 0 over [0, ``t_end``]: the applied model's θ_D mass
    entry's change, ‖Δθ_C‖∞ and the ISE (``runs``: {label: result})."""
    lines = [f"ŝ(0) and θ_D over the first {t_end:g} s (the plant's θ_D mass entry is {true_mD:.4f} kg):"]
    w = max(len(label) for label in runs)
    for label, r in runs.items():
        n = int(np.searchsorted(r.t, t_end + 1e-12))
        i = r.sigma[n - 1]
        start, change = theta_D_mass_change(par, r, link, t_end)
        dC = float(np.abs(r.theta_C[n - 1, i] - r.theta_C[0, i]).max())
        ise = float(np.trapezoid(np.sum(r.e[:n] ** 2, axis=1), r.t[:n]))
        lines.append(f"  {label:{w}}  θ_D mass entry {start:.4f} kg, change {change:+.2e} kg; ‖Δθ_C‖∞ {dC:.2e}; "
                     f"ISE {ise:.3e} rad² s")
    lines.append(f"With ŝ(0) = 0 the applied model's predictor keeps ŝ = 0 (3.41)–(3.42), so its θ_D and θ_C do not move\n"
                 f"(3.19)–(3.20); a nonzero ŝ(0) moves them only while ŝ(t) = exp(−Λ1 t) ŝ(0) lasts (1/Λ1 = "
                 f"{1 / GAINS['Lambda1']:g} s). The switched\nrun applies a model whose θ_D starts near the plant's (the "
                 "models not applied predict ŝ ≠ 0, so they adapt θ_D and θ_C).")
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--payload-mass", type=float, default=1.5, help="the real (unknown) payload in kg (default: %(default)s)")
    ap.add_argument("--t-final", type=float, default=None, help="horizon in s (default 3, or 1 with --quick)")
    ap.add_argument("--dt", type=float, default=None, help="control period and RK4 step in s (default 1e-3, or 2e-3 with --quick)")
    ap.add_argument("--samples", type=int, default=None, help="configurations the certificate samples (default 2000, or 200 with --quick)")
    ap.add_argument("--out", type=Path, default=None, metavar="DIR", help="save the runs, their figures and ur5_overlay.png there")
    ap.add_argument("--quick", action="store_true", help="a short run for CI (1 s at dt = 2 ms, coarse certificate)")
    args = ap.parse_args(argv)
    t_final = args.t_final if args.t_final is not None else (1.0 if args.quick else 3.0)
    dt = args.dt if args.dt is not None else (2e-3 if args.quick else 1e-3)
    samples = args.samples if args.samples is not None else (200 if args.quick else 2000)

    robot = mmac.load_robot("ur5")
    link = robot.link_names[-1]
    par = mmac.parametrize(robot, known=robot.link_names[:-1])
    thetas, lo, hi = guess_box(par, robot)
    t0 = time.perf_counter()
    cert = mmac.certify_inertia_box(par, lo, hi, samples=samples)
    print(f"{robot!r}; adapting {link}: θ: {par.m}, θ_D: {par.m_D}, θ_C: {par.m_C} parameters")
    print(f"θ_D box: hull of the guesses {', '.join(f'{m:g}' for m in GUESSES)} kg at {TOOL.tolist()} m, padded: "
          f"{cert.verdict.upper()}, min λ(D̂) = {cert.min_eigenvalue:.4g} over {cert.n_q_samples} sampled q "
          f"({time.perf_counter() - t0:.1f} s)")

    plant = robot.with_payload(args.payload_mass, com=TRUE_COM, inertia=args.payload_mass * CUBE**2 / 6 * np.eye(3))
    truth = par.thetas_of(plant.dynamic_parameters())
    inside = bool(np.all((truth[1] >= lo) & (truth[1] <= hi)))
    print(f"plant: {args.payload_mass:g} kg at {TRUE_COM.tolist()} m on {link}, unknown to the controller; "
          f"its θ_D is {'inside' if inside else 'OUTSIDE'} the box")
    traj = MinimumJerk(Q_START, Q_GOAL, MOVE_DURATION)
    print(f"minimum-jerk move ‖Δq‖∞ = {np.abs(Q_GOAL - Q_START).max():.2f} rad in {MOVE_DURATION:g} s, then held; "
          f"{t_final:g} s at dt = {dt:g} s\n")

    runs = {}
    for name, idx in (("single", [0]), ("multiple", list(range(len(GUESSES))))):
        ctrl = controller(par, robot, [thetas[i] for i in idx], (lo, hi), dt=dt)
        t0 = time.perf_counter()
        res = simulate(plant, ctrl, traj, Q_START, np.zeros(robot.nv), t_final=t_final, dt=dt)
        res.info.update(models=[f"{GUESSES[i]:g} kg" for i in idx], wall_time_s=time.perf_counter() - t0)
        runs[name] = res
    t_s = min(t_final, S_HAT_HORIZON)  # the ŝ(0) ≠ 0 run: the single model, while ŝ lasts
    ctrl = controller(par, robot, [thetas[0]], (lo, hi), dt=dt, s_hat=S_HAT0 * np.ones(robot.nv))
    probe = simulate(plant, ctrl, traj, Q_START, np.zeros(robot.nv), t_final=t_s, dt=dt)
    probe.info.update(models=[f"{GUESSES[0]:g} kg"])

    m_link = float(robot.dynamic_parameters()[10 * (robot.nv - 1)])
    rows = [
        ("max ‖e‖∞ (mrad)", lambda r: f"{1e3 * np.abs(r.e).max():.2f}"),
        ("final ‖e‖∞ (mrad)", lambda r: f"{1e3 * np.abs(r.e[-1]).max():.3f}"),
        ("ISE ∫‖e‖² dt (rad² s)", lambda r: f"{r.ise().sum():.3e}"),
        ("peak |u| (N m)", lambda r: f"{np.abs(r.u).max():.1f}"),
        ("final applied model", lambda r: r.info["models"][r.sigma[-1]]),
        ("payload implied by θ̂ (kg)", lambda r: f"{implied_payload(par, r, link, m_link):.3f}"),
        ("θ_D mass entry at t = 0 (kg)", lambda r: f"{theta_D_mass_change(par, r, link)[0]:.4f}"),
        ("θ_D mass entry's change over the run (kg)", lambda r: f"{theta_D_mass_change(par, r, link)[1]:+.2e}"),
        ("wall time (s)", lambda r: f"{r.info['wall_time_s']:.1f}"),
    ]
    heads = ("single (guess 0 kg)", f"multiple (N = {len(GUESSES)})")
    w0 = max(len(label) for label, _ in rows)
    print(f"  {'':{w0}}  {heads[0]:>20}  {heads[1]:>20}")
    for label, f in rows:
        print(f"  {label:{w0}}  {f(runs['single']):>20}  {f(runs['multiple']):>20}")
    true_mD = truth[1][par.theta_D_names.index(f"{link}.m")]
    labels = {"single": "ŝ(0) = 0, single model", "single_s_hat": f"ŝ(0) = {S_HAT0:g}·1, single model",
              "multiple": f"ŝ(0) = 0, {len(GUESSES)} models"}
    print("\n" + "\n".join(s_hat_report(par, {labels["single"]: runs["single"], labels["single_s_hat"]: probe,
                                               labels["multiple"]: runs["multiple"]}, link, true_mD, t_s)))
    res = runs["multiple"]
    print("\nswitch log: " + ("; ".join(f"t = {s['t']:.3f} s: {res.info['models'][s['from_model']]} → "
                                          f"{res.info['models'][s['to_model']]}" for s in res.switches) or "no switch"))
    print("final J: [" + ", ".join(f"{j:.3g}" for j in res.J[-1]) + "]")
    if args.out is not None:
        for name, r in {**runs, "single_s_hat": probe}.items():
            r.save(args.out / f"ur5_{name}")
            run_figures(r, args.out, f"ur5_{name}", truth=truth, par=par)
        both = {labels["single"]: runs["single"], labels["single_s_hat"]: probe, labels["multiple"]: runs["multiple"]}
        save_figure(overlay(both, signals=("q", "e", "u"), robot=robot, title="UR5 with an unknown payload: the runs overlaid"),
                    args.out / "ur5_overlay.png")
        print(f"\nsaved: {args.out}/ur5_single, ur5_multiple, ur5_single_s_hat (.npz + .json), their figures "
              "(ur5_*_<kind>.png) and ur5_overlay.png")
    return 0 if all(r.complete for r in (*runs.values(), probe)) and cert.passed else 1


if __name__ == "__main__":
    raise SystemExit(main())
