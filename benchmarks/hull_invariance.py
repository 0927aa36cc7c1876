"""How far the thesis's models break the hull invariance second-level adaptation assumes.

Han & Narendra (IEEE TAC 57(1), 2012) need θ* = Σ α*_i θ_(i)(0) (Σ α*_i = 1) to imply
Σ α*_i θ_(i)(t) = θ* for all t. This runs three thesis models on the 2-link arm whose
initial estimates θ_all = [θ | θ_D | θ_C] hold θ* in their hull with α* = (1/3, 1/3, 1/3),
all with the same gains, under second-level adaptation from α(0) = α* (γ = 0: α held at α*, so
the control is at Σ α*_i θ_(i)(t), θ* while the invariance holds; γ = 1, 10), and prints the drift
max_t |Σ α*_i θ_(i),j(t) − θ*_j| / |θ*_j| over the entries j of θ, θ_D, θ_C, without and with a projection box on
θ_D (the models' own predictors ŝ_(i) differ in both). docs/second_level.md reports it.

    python benchmarks/hull_invariance.py [--t-final 5] [--thesis-s-hat] [--gammas 0 1 10]
"""

from __future__ import annotations

import argparse
import itertools
import warnings

import numpy as np

import mmac
import mmac.thesis as th
from mmac.control.second_level import SecondLevelController


def hull_models(par, s0, spread: float = 0.3, seed: int = 0):
    """Three models with θ*_all = (1/3) Σ θ_all(i)(0): θ* ⊙ (1 + d), θ* ⊙ (1 − d/2 ± f), and
    ŝ_(i)(0) = s(0) (so ε_i(0) = 0, as Han & Narendra's identifiers start at the plant's state)."""
    rng = np.random.default_rng(seed)
    true = np.concatenate([par.theta, par.theta_D, par.theta_C])
    d, f = spread * rng.uniform(-1, 1, true.size), 0.5 * spread * rng.uniform(-1, 1, true.size)
    rows = [true * (1 + d), true * (1 - d / 2 + f), true * (1 - d / 2 - f)]
    m, mD = par.m, par.m_D
    models = [mmac.AdaptiveModel(r[:m], r[m:m + mD], r[m + mD:], s_hat=s0, K0=1.0, Lambda1=0.8, Gamma=10.0,
                                 Gamma_D=0.1, Gamma_C=0.1) for r in rows]
    return models, np.full(3, 1.0 / 3.0), true, np.array(rows)


def drift(t_final: float, bounds, gamma: float, method: str = "rk4", s_hat0=None) -> dict:
    robot = mmac.load_robot("thesis_2link")
    par = th.parametrization(robot)
    traj = th.trajectory("II")
    qd, dqd, _ = traj(0.0)
    s0 = th.DQ0 - dqd + th.LAMBDA * (th.Q0 - qd)  # s(0) of (3.1)
    models, alpha_star, true, rows = hull_models(par, s0 if s_hat0 is None else np.asarray(s_hat0, float))
    assert np.abs(alpha_star @ rows - true).max() < 1e-12 * np.abs(true).max()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        inner = mmac.AdaptiveController(par, models, Lambda=th.LAMBDA, theta_D_bounds=bounds, trajectory=traj)
    ctrl = SecondLevelController(inner, gamma=gamma, alpha0=alpha_star)
    try:
        res, stopped = mmac.simulate(robot, ctrl, traj, th.Q0, th.DQ0, t_final=t_final, dt=1e-3, method=method), None
    except mmac.Diverged as exc:  # measured up to where it stopped
        res, stopped = exc.partial, exc.t
    est = np.concatenate([res.theta, res.theta_D, res.theta_C], axis=2)  # (T, N, M)
    combo = np.einsum("n,tnm->tm", alpha_star, est)
    rel = np.abs(combo - true) / np.abs(true)  # (T, M): each entry's drift, relative to its true value
    own = (np.abs(est - true) / np.abs(true)).max(axis=1)  # (T, M): the worst model's own error
    on = np.zeros(res.t.size, bool) if bounds is None else np.any(
        (res.theta_D <= bounds[0] + 1e-12) | (res.theta_D >= bounds[1] - 1e-12), axis=(1, 2))
    m, mD = par.m, par.m_D
    out = {"stopped": stopped, "t_end": float(res.t[-1]), "projected": float(on.mean()),
           "first_projected": float(res.t[on][0]) if on.any() else None, "final_e": float(np.abs(res.e[-1]).max()),
           "alpha_final": res.alpha[-1].tolist()}
    for name, sl in (("theta", slice(0, m)), ("theta_D", slice(m, m + mD)), ("theta_C", slice(m + mD, None))):
        r = rel[:, sl].max(axis=1)
        k = int(np.argmax(r))
        out[name] = {"max_drift": float(r.max()), "at_t": float(res.t[k]), "own_error_at_t": float(own[k, sl].max()),
                     "final_drift": float(r[-1])}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t-final", type=float, default=5.0)
    ap.add_argument("--thesis-s-hat", action="store_true",
                    help="start every predictor at the thesis's ŝ(0) = [1, 1] instead of s(0) (ε_i(0) ≠ 0)")
    ap.add_argument("--gammas", type=float, nargs="+", default=[0.0, 1.0, 10.0])
    args = ap.parse_args(argv)
    robot = mmac.load_robot("thesis_2link")
    par = th.parametrization(robot)
    lo, hi = par.theta_D * 0.65, par.theta_D * 1.35  # holds every θ_D(i)(0); the estimates reach it
    for (label, bounds), gamma in itertools.product((("no projection", None), ("projection, θ_D ∈ θ_D* (1 ± 0.35)", (lo, hi))),
                                                    args.gammas):
        r = drift(args.t_final, bounds, gamma, s_hat0=[1.0, 1.0] if args.thesis_s_hat else None)
        end = f"diverged at t = {r['stopped']:.3g} s" if r["stopped"] is not None else f"ran to t = {r['t_end']:g} s"
        if bounds is not None:
            end += f", some θ_D(i) on its bound at {100 * r['projected']:.0f}% of instants (first t = {r['first_projected']})"
        print(f"{label}, γ = {gamma:g} ({end}); final |e| {r['final_e']:.3g}; α(T) = {np.round(r['alpha_final'], 3).tolist()}")
        for name in ("theta", "theta_D", "theta_C"):
            d = r[name]
            print(f"    {name}: max drift {d['max_drift']:.3g} at t = {d['at_t']:.3g} s (the worst model's own error "
                  f"then {d['own_error_at_t']:.3g}); at the end {d['final_drift']:.3g}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
