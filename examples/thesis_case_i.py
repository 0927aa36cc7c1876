"""Thesis Case I: set-point control of the 2-link arm, single model vs three models.

Reproduces the runs behind Figures 3.1–3.3 (single-model scheme, Ch. 3.4) and
Figures 4.1–4.4 (multiple-model scheme, Ch. 4.5) of the thesis: q_d = [π, π/2],
q(0) = [π/6, π/3], q̇(0) = [π/4, π/4], ŝ(0) = [1, 1], the gains of Ch. 3.4, the box
(3.51), λ = 0.5, T_min = 0.5 s (docs/conventions.md#reproduction-case). The text says (Ch. 3.5, 4.5): with one model
the tracking and parameter errors converge after about 6 s with an overshoot of about
0.2; with three models, about 4 s and no overshoot, σ switching 1 → 3 once, J_3
staying smallest. The example prints our numbers beside those, evaluates the claims
that these two runs allow (``mmac.thesis.claims``), and with ``--out`` saves both runs
and writes the thesis figures of Case I (``figures/figure_3_1.png`` ... ``figure_4_4.png``) and the figures beside them.

    python examples/thesis_case_i.py [--t-final 20] [--dt 1e-3] [--out DIR] [--quick]

``--quick`` (for CI) runs 4 s at dt = 2 ms (the convergence claims then fail: the
text's times are longer than the run).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

import mmac.thesis
from mmac.artifacts import claims_text
from mmac.thesis_figures import thesis_figures

SCHEMES = ("single", "multiple")
THESIS = {
    "single": "converges after about 6 s, overshoot about 0.2 (Ch. 3.5; Ch. 4.5 says about 10 s)",
    "multiple": "converges in about 4 s, overshoot avoided; σ: 1 → 3 once, J_3 smallest (Ch. 4.5)",
}


def run_case_i(*, t_final: float, dt: float) -> dict:
    """{("I", scheme): SimulationResult} for both schemes."""
    runs = {}
    for scheme in SCHEMES:
        t0 = time.perf_counter()
        runs[("I", scheme)] = mmac.thesis.run("I", scheme, t_final=t_final, dt=dt)
        runs[("I", scheme)].info["wall_time_s"] = time.perf_counter() - t0
    return runs


def report(runs: dict) -> None:
    """Our numbers beside the thesis's, the switch log, and the claims these runs allow."""
    for scheme in SCHEMES:
        res = runs[("I", scheme)]
        t2, t5 = res.convergence_time(0.02), res.convergence_time(0.05)
        fmt = lambda t: "not within the run" if t is None else f"{t:.2f} s"
        print(f"Case I, {scheme} model{'s' if scheme == 'multiple' else ''} ({res.info['t_final']:g} s at dt = "
              f"{res.info['dt']:g} s, {res.info['wall_time_s']:.1f} s wall):")
        print(f"  convergence time ‖e‖∞ ≤ 0.02: {fmt(t2)};  ≤ 0.05: {fmt(t5)}")
        print(f"  overshoot [e1, e2]: {np.array2string(res.overshoot(), precision=3)};  final ‖e‖∞ = {np.abs(res.e[-1]).max():.4f}")
        print(f"  thesis: {THESIS[scheme]}")
    res = runs[("I", "multiple")]
    print("switch log: " + ("; ".join(f"t = {s['t']:.3f} s: model {s['from_model'] + 1} → {s['to_model'] + 1}"
                                        for s in res.switches) or "no switch"))
    print(f"final J: {np.array2string(res.J[-1], precision=4)}")
    print()
    print(claims_text(mmac.thesis.claims(runs)))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t-final", type=float, default=None, help="horizon in s (default 20, or 4 with --quick)")
    ap.add_argument("--dt", type=float, default=None, help="control period and RK4 step in s (default 1e-3, or 2e-3 with --quick)")
    ap.add_argument("--out", type=Path, default=None, metavar="DIR",
                    help="save both runs (case_I_single/multiple .npz + .json) and Figs 3.1-3.3, 4.1-4.4 there")
    ap.add_argument("--quick", action="store_true", help="a short run for CI (4 s at dt = 2 ms)")
    args = ap.parse_args(argv)
    t_final = args.t_final if args.t_final is not None else (4.0 if args.quick else 20.0)
    dt = args.dt if args.dt is not None else (2e-3 if args.quick else 1e-3)

    runs = run_case_i(t_final=t_final, dt=dt)
    report(runs)
    if args.out is not None:
        for (case, scheme), res in runs.items():
            res.save(args.out / f"case_{case}_{scheme}")
        figures = thesis_figures(runs, args.out / "figures")
        print(f"\nsaved: {args.out}/case_I_single, case_I_multiple (.npz + .json); "
              f"Figures {', '.join(figures)} in {args.out / 'figures'}/")
    return 0 if all(r.complete for r in runs.values()) else 1


if __name__ == "__main__":
    raise SystemExit(main())
