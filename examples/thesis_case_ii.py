"""Thesis Case II: the single-model scheme against three switched models.

Reproduces the Case II simulations of the thesis on the shipped 2-link arm
(``robots/thesis_2link.urdf``), with every setting of docs/conventions.md#reproduction-case:

- single model (Ch. 3.5, Figures 3.4–3.6): model 1 alone;
- multiple models (Ch. 4.5, Figures 4.5–4.8): models 1, 2, 3 with the switching
  rule (4.17), λ = 0.5, T_min = 0.5 s;

both tracking q_d = [π/3 + sin t, π/6 + cos t] from q(0) = [π/6, π/3], q̇(0) = [π/4, π/4],
with K0 = I, Λ = I, Λ1 = 0.8 I, Γ = 10 I, Γ_D = 0.1 I, Γ_C = 0.1 and the box (3.51).

The figures themselves are not in the text; what the text claims about them is:
Case II converges after about 10 s with overshoot about 0.3 (Ch. 3.5); with multiple
models it converges faster with much smaller overshoot, and σ goes 1 → 3 after a
short time and stays, J_3 staying smallest (Ch. 4.5). The example prints our numbers
for each of these (convergence times at ‖e‖∞ ≤ 0.02 and 0.05 rad, overshoot, ISE,
peak |u|, the switch log with the costs J, the final J) and saves both runs.
``mmac thesis`` evaluates every claim of the text with a stated criterion.

    python examples/thesis_case_ii.py [--t-final 20] [--dt 1e-3] [--out runs/case_ii] [--quick]

``--quick`` (for CI) runs 6 s at dt = 2 ms instead of 20 s at 1 ms.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

import mmac.thesis

SCHEMES = ("single", "multiple")
TOLERANCES = (0.02, 0.05)
#: What the text says about Case II (Ch. 3.5 and 4.5), printed beside our numbers.
THESIS = {
    "single": "converges after about 10 s; overshoot about 0.3 (Ch. 3.5)",
    "multiple": "faster than single, much smaller overshoot; σ: 1 → 3 once, J_3 smallest (Ch. 4.5)",
}


def _fmt_time(t) -> str:
    return "not within run" if t is None else f"{t:.2f} s"


def _vec(x, fmt="{:.3f}") -> str:
    return "[" + ", ".join(fmt.format(v) for v in np.asarray(x)) + "]"


def run_case_ii(*, t_final: float, dt: float, out: Path | None) -> dict:
    """Run Case II with both schemes; returns {scheme: SimulationResult} (saved under ``out``)."""
    runs = {}
    for scheme in SCHEMES:
        path = None if out is None else out / f"case_II_{scheme}"
        t0 = time.perf_counter()
        runs[scheme] = mmac.thesis.run("II", scheme, t_final=t_final, dt=dt, save_path=path)
        runs[scheme].info["wall_time_s"] = time.perf_counter() - t0
    return runs


def report(runs: dict) -> None:
    """Print the metrics table, the switch log and the final costs."""
    m = {s: r.metrics(TOLERANCES) for s, r in runs.items()}
    rows = []
    for tol in TOLERANCES:
        rows.append((f"convergence time, ‖e‖∞ ≤ {tol:g} rad", *(_fmt_time(m[s]["convergence_time"][f"{tol:g}"]) for s in SCHEMES)))
    rows += [
        ("overshoot [e1, e2] (rad)", *(_vec(m[s]["overshoot"]) for s in SCHEMES)),
        ("largest overshoot (rad)", *(f"{max(m[s]['overshoot']):.3f}" for s in SCHEMES)),
        ("ISE ∫‖e‖² dt (rad² s)", *(f"{m[s]['ise_total']:.4f}" for s in SCHEMES)),
        ("peak |u| [u1, u2] (N m)", *(_vec(m[s]["peak_abs_u"], "{:.2f}") for s in SCHEMES)),
        ("final ‖e‖∞ (rad)", *(f"{np.abs(runs[s].e[-1]).max():.4f}" for s in SCHEMES)),
        ("final σ (model)", *(str(m[s]["final_sigma"] + 1) for s in SCHEMES)),
        ("switches", *(str(len(m[s]["switches"])) for s in SCHEMES)),
        ("wall time (s)", *(f"{runs[s].info['wall_time_s']:.1f}" for s in SCHEMES)),
    ]
    w0 = max(len(r[0]) for r in rows)
    w = [max(len(r[i]) for r in rows + [("", *SCHEMES)]) for i in (1, 2)]
    r0 = runs["single"]
    print(f"Case II, {r0.info['t_final']:g} s at dt = {r0.info['dt']:g} s ({r0.info['method']}); "
          "e = q − q_d, convergence time = first time after which ‖e‖∞ stays ≤ tol")
    print(f"  {'':{w0}}  {'single (Figs 3.4–3.6)':>{w[0]}}  {'multiple (Figs 4.5–4.8)':>{w[1]}}")
    for label, a, b in rows:
        print(f"  {label:{w0}}  {a:>{w[0]}}  {b:>{w[1]}}")
    print()
    for s in SCHEMES:
        print(f"thesis, {s}: {THESIS[s]}")
    print()
    res = runs["multiple"]
    print("switch log (multiple models; J = costs (4.16) of models 1..N at the switch):")
    if not res.switches:
        print("  no switch")
    for sw in res.switches:
        print(f"  t = {sw['t']:.3f} s: model {sw['from_model'] + 1} → {sw['to_model'] + 1}, J = {_vec(sw['J'], '{:.4g}')}")
    print(f"final J: {_vec(res.J[-1], '{:.4g}')} (single model: {_vec(runs['single'].J[-1], '{:.4g}')})")
    after = res.t >= mmac.thesis.T_MIN
    smallest = np.argmin(res.J[after], axis=1)
    print(f"model with the smallest J from t = {mmac.thesis.T_MIN:g} s on: "
          + ", ".join(f"model {k + 1} {100 * np.mean(smallest == k):.1f}% of the time" for k in np.unique(smallest)))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t-final", type=float, default=None, help="horizon in s (default 20, or 6 with --quick)")
    ap.add_argument("--dt", type=float, default=None, help="control period and RK4 step in s (default 1e-3, or 2e-3 with --quick)")
    ap.add_argument("--out", type=Path, default=None, metavar="DIR",
                    help="save both runs there (case_II_single/multiple .npz + .json)")
    ap.add_argument("--quick", action="store_true", help="a short run for CI (6 s at dt = 2 ms)")
    args = ap.parse_args(argv)
    t_final = args.t_final if args.t_final is not None else (6.0 if args.quick else 20.0)
    dt = args.dt if args.dt is not None else (2e-3 if args.quick else 1e-3)

    runs = run_case_ii(t_final=t_final, dt=dt, out=args.out)
    report(runs)
    if args.out is not None:
        print(f"\nsaved: {', '.join(str(args.out / f'case_II_{s}') + '.npz/.json' for s in SCHEMES)}")
    return 0 if all(r.complete for r in runs.values()) else 1


if __name__ == "__main__":
    raise SystemExit(main())
