"""Franka Panda tracking sinusoids with a hand heavier than its URDF: three models, switched.

Not a thesis figure: the scheme of Ch. 4 ((4.1), (4.9)–(4.11), (4.13), (4.16)–(4.17))
on a 7-joint arm. The Panda (fingers locked, so the hand merges into link 7) tracks
q_d(t) = q_ready + a ∘ sin(ω t) on every joint, from rest at q_d(0). Links 1–6 are
known from the URDF, ``mmac.parametrize(robot, known=links 1-6)``; link 7 (hand
included) is adapted. The real hand is heavier than the URDF's: every link-7
parameter is scaled by 1.15 in the plant. Three models start from the URDF's link-7
parameters scaled by 0.8, 1.2, and a random draw inside the θ_D box. The box,
θ_D* ± (25 % |θ_D*| + 0.002), holds the plant's θ_D and passes the Assumption 3.1
certificate (``mmac.certify_inertia_box``), which is printed.

The same run is ``examples/panda.toml`` (``mmac run examples/panda.toml``). Printed:
the certificate, the tracking metrics, the switch log and the final costs J; with
``--out DIR`` the run is saved (``panda_sinusoid.npz`` + ``.json``) with its figures
(``panda_sinusoid_<kind>.png``: tracking errors, θ − θ*, θ_D − θ_D* and θ_C − θ_C*,
σ and J).

    python examples/panda_sinusoid.py [--t-final 4] [--dt 1e-3] [--out DIR] [--quick]

``--quick`` (for CI) runs 0.6 s at dt = 2 ms with a coarser certificate.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

import mmac
from mmac import AdaptiveController, AdaptiveModel, Sinusoid, simulate
from mmac.plots import run_figures

LOCKED_JOINTS = ("panda_finger_joint1", "panda_finger_joint2")
Q_READY = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
AMPLITUDE = np.array([0.4, 0.3, 0.4, 0.3, 0.4, 0.3, 0.5])  # rad
OMEGA = np.array([1.0, 1.3, 0.9, 1.1, 1.5, 1.2, 1.7])  # rad/s
HAND_SCALE = 1.15  # the plant's link 7 (with the hand) against the URDF's
GUESSES = {"20% light": 0.8, "20% heavy": 1.2}  # models: the URDF's link 7 scaled by these
BOX = {"relative": 0.25, "absolute": 0.002}  # θ_D box: θ_D* ± (relative |θ_D*| + absolute)
GAINS = {"kappa": 30.0, "Lambda": 5.0, "Lambda1": 5.0, "Gamma": 2.0, "Gamma_D": 0.1, "Gamma_C": 0.1}
LAM, T_MIN = 2.0, 0.1
SEED = 7


def make_models(par, lo, hi, K0) -> tuple[list[str], list[AdaptiveModel]]:
    """The scaled guesses and one random model (θ, θ_C: true × U(0.7, 1.3); θ_D uniform in the box)."""
    g = GAINS
    gains = {"K0": K0, "Lambda1": g["Lambda1"], "Gamma": g["Gamma"], "Gamma_D": g["Gamma_D"], "Gamma_C": g["Gamma_C"]}
    labels, models = [], []
    for label, f in GUESSES.items():
        labels.append(label)
        models.append(AdaptiveModel(par.theta * f, par.theta_D * f, par.theta_C * f, **gains))
    rng = np.random.default_rng  # one generator per vector, seeded as in examples/panda.toml
    labels.append("random")
    models.append(AdaptiveModel(par.theta * rng(SEED).uniform(0.7, 1.3, par.m), lo + (hi - lo) * rng(SEED).random(par.m_D),
                                par.theta_C * rng(SEED + 1).uniform(0.7, 1.3, par.m_C), **gains))
    return labels, models


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t-final", type=float, default=None, help="horizon in s (default 4, or 0.6 with --quick)")
    ap.add_argument("--dt", type=float, default=None, help="control period and RK4 step in s (default 1e-3, or 2e-3 with --quick)")
    ap.add_argument("--samples", type=int, default=None, help="configurations the certificate samples (default 2000, or 200 with --quick)")
    ap.add_argument("--out", type=Path, default=None, metavar="DIR", help="save the run and its figures there")
    ap.add_argument("--quick", action="store_true", help="a short run for CI (0.6 s at dt = 2 ms, coarse certificate)")
    args = ap.parse_args(argv)
    t_final = args.t_final if args.t_final is not None else (0.6 if args.quick else 4.0)
    dt = args.dt if args.dt is not None else (2e-3 if args.quick else 1e-3)
    samples = args.samples if args.samples is not None else (200 if args.quick else 2000)

    robot = mmac.load_robot("panda", locked_joints=LOCKED_JOINTS)
    link = robot.link_names[-1]
    par = mmac.parametrize(robot, known=robot.link_names[:-1])
    print(f"{robot!r}; adapting {link} (hand merged in): θ: {par.m}, θ_D: {par.m_D}, θ_C: {par.m_C} parameters")

    half = BOX["relative"] * np.abs(par.theta_D) + BOX["absolute"]
    lo, hi = par.theta_D - half, par.theta_D + half
    t0 = time.perf_counter()
    cert = mmac.certify_inertia_box(par, lo, hi, samples=samples)
    print(f"θ_D box θ_D* ± ({100 * BOX['relative']:g}% |θ_D*| + {BOX['absolute']:g}): {cert.verdict.upper()}, "
          f"min λ(D̂) = {cert.min_eigenvalue:.4g} over {cert.n_q_samples} sampled q ({time.perf_counter() - t0:.1f} s)")

    pi = robot.dynamic_parameters()
    k = robot.link_names.index(link)
    pi[10 * k:10 * k + 10] *= HAND_SCALE
    plant = robot.with_parameters(pi)
    truth = par.thetas_of(plant.dynamic_parameters())
    inside = bool(np.all((truth[1] >= lo) & (truth[1] <= hi)))
    print(f"plant: {link} × {HAND_SCALE:g} (mass {pi[10 * k]:.3f} kg against the URDF's {robot.dynamic_parameters()[10 * k]:.3f}); "
          f"its θ_D is {'inside' if inside else 'OUTSIDE'} the box")

    traj = Sinusoid(Q_READY, AMPLITUDE, OMEGA)
    q0 = traj(0.0)[0]
    K0 = np.diag(GAINS["kappa"] * np.diag(robot.mass_matrix(q0)))  # ≈ a 30/s bandwidth per joint
    labels, models = make_models(par, lo, hi, K0)
    ctrl = AdaptiveController(par, models, Lambda=GAINS["Lambda"], theta_D_bounds=(lo, hi), lam=LAM, T_min=T_MIN, dt=dt)
    print(f"{len(models)} models ({', '.join(labels)}); {t_final:g} s at dt = {dt:g} s; λ = {LAM:g}, T_min = {T_MIN:g} s\n")

    t0 = time.perf_counter()
    res = simulate(plant, ctrl, traj, q0, np.zeros(robot.nv), t_final=t_final, dt=dt)
    res.info.update(models=labels, wall_time_s=time.perf_counter() - t0)
    err = np.abs(res.e).max(axis=1)
    tail = res.t >= 0.5 * res.t[-1]
    print(f"max ‖e‖∞ = {1e3 * err.max():.2f} mrad; over the second half {1e3 * err[tail].max():.2f} mrad; "
          f"final {1e3 * err[-1]:.3f} mrad; ISE = {res.ise().sum():.3e} rad² s ({res.info['wall_time_s']:.1f} s wall)")
    print("switch log: " + ("; ".join(f"t = {s['t']:.3f} s: model {s['from_model'] + 1} → {s['to_model'] + 1}"
                                        for s in res.switches) or "no switch"))
    print("final J: [" + ", ".join(f"{j:.3g}" for j in res.J[-1]) + f"]; final model {res.sigma[-1] + 1} ({labels[res.sigma[-1]]})")
    th_err = np.abs(res.theta[-1, res.sigma[-1]] - truth[0]).max()
    print(f"applied model's final ‖θ − θ*‖∞ = {th_err:.4g} (the plant's θ*)")
    if args.out is not None:
        npz, js = res.save(args.out / "panda_sinusoid")
        figs = run_figures(res, args.out, "panda_sinusoid", truth=truth, par=par)  # legends name the parameters
        print(f"\nsaved: {npz}, {js}; figures: {', '.join(p.name for p in figs.values())}")
    return 0 if res.complete and cert.passed else 1


if __name__ == "__main__":
    raise SystemExit(main())
