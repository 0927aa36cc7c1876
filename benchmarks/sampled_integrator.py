"""The sampled loop's two integrators (``Controller.integrator``) side by side: figures for
docs/performance.md, "The sampled loop's integrator". Nothing is asserted.

1. The thesis arm: max |Δq| of the sampled loop against the continuous-time loop at
   dt = 0.5 ms, the integrated squared error, and the largest one-tick rise of any model's
   V_(i) (Lemma 4.1 says none), at dt = 2, 1, 0.5 ms.
2. The Kinova of ``tests/data/kinova_sampled.toml`` (last link adapted, physically
   consistent with margin ε, three payload models) for 3 s under measurement noise and
   delay: whether the run completes, and the largest factor by which a model's V grew
   from its start.

3. With ``--draws N``: the Kinova at ε = 1e-4 over N random payloads and q̇ noise levels,
   how many runs stop and in how many a model's V grew more than 10×, per integrator.

    python benchmarks/sampled_integrator.py [--skip-thesis] [--skip-kinova] [--draws N]
"""

from __future__ import annotations

import argparse
import re
import tempfile
import warnings
from pathlib import Path

import numpy as np

import mmac
from mmac import thesis as th
from mmac.config import load_config
from mmac.simulation import simulate

ROOT = Path(__file__).resolve().parents[1]
KINOVA = ROOT / "tests" / "data" / "kinova_sampled.toml"

#: (label, [plant] lines) of the Kinova's measurement cases
PERTURBATIONS = (
    ("none", ""),
    ("q̇ noise 1e-3", "noise = {dq = 1e-3, seed = 0}"),
    ("q̇ noise 1e-2", "noise = {dq = 1e-2, seed = 3}"),
    ("q noise 1e-4, q̇ noise 1e-2", "noise = {q = 1e-4, dq = 1e-2, seed = 3}"),
    ("delay 1 tick", "delay = 1"),
    ("q 1e-4, q̇ 1e-2, delay 1", "noise = {q = 1e-4, dq = 1e-2, seed = 3}\ndelay = 1"),
)


def _max_rise(V: np.ndarray) -> float:
    return float(np.diff(V, axis=0).max())


def thesis_table() -> None:
    robot = mmac.load_robot("thesis_2link")

    def run(case, scheme, dt, method, integrator=None, T=10.0):
        c = th.controller(case, scheme, robot=robot, dt=dt)
        if integrator:
            c.integrator = integrator
        return simulate(robot, c, c.trajectory, th.Q0, th.DQ0, t_final=T, dt=dt, method=method)

    print("thesis arm: max |Δq| against the continuous loop at 0.5 ms / ISE (continuous: ...) / largest V rise, "
          "at dt = 2 / 1 / 0.5 ms")
    for case, scheme, T in (("I", "single", 2.0), ("I", "multiple", 10.0), ("II", "multiple", 10.0)):
        ref = run(case, scheme, 5e-4, "rk4", T=T)
        cont = {dt: run(case, scheme, dt, "rk4", T=T).ise().sum() for dt in (2e-3, 1e-3, 5e-4)}
        print(f"  Case {case} {scheme}, {T:g} s; continuous ISE " + " / ".join(f"{v:.4f}" for v in cont.values()))
        for integrator in ("ab2", "rk4"):
            dq, ise, rise = [], [], []
            for dt in (2e-3, 1e-3, 5e-4):
                s = run(case, scheme, dt, "sampled", integrator, T=T)
                dq.append(np.abs(s.q - ref.q[:: round(dt / 5e-4)]).max())
                ise.append(s.ise().sum())
                rise.append(_max_rise(s.signals["V"]))
            print(f"    {integrator}: |Δq| {' / '.join(f'{v:.2g}' for v in dq)};  ISE {' / '.join(f'{v:.4f}' for v in ise)};"
                  f"  V rise {' / '.join(f'{v:.1g}' for v in rise)}", flush=True)


def kinova_table() -> None:
    base = KINOVA.read_text().replace("t_final = 0.3", "t_final = 3.0")
    print("Kinova, 3 s: completes? / the largest V_(i)(end or failure) / V_(i)(0) of any model (integrator)")
    with tempfile.TemporaryDirectory() as tmp:
        for eps in ("1e-5", "1e-4"):
            for label, lines in PERTURBATIONS:
                row = []
                for integrator in ("ab2", "rk4"):
                    text = re.sub(r"^physical = .*$", f"physical = {eps}", base, flags=re.MULTILINE)
                    text = text.replace('method = "sampled"', f'method = "sampled"\nintegrator = "{integrator}"')
                    text = text.replace("[plant]\n", f"[plant]\n{lines}\n")
                    path = Path(tmp) / "k.toml"
                    path.write_text(text)
                    cfg = load_config(path)
                    try:
                        res, end = cfg.simulate(), "completes"
                    except mmac.Diverged as exc:
                        res, end = exc.partial, f"stops at {exc.partial.t[-1]:.2f} s"
                    V = res.signals["V"]
                    split = f", {res.info['split_ticks']} ticks split" if res.info.get("split_ticks") else ""
                    row.append(f"{integrator}: {end}, V × {np.max(V[-1] / V[0]):.2g} (max rise {_max_rise(V):.2g}){split}")
                print(f"  ε = {eps}, {label:28s} " + "  |  ".join(row), flush=True)


def kinova_draws(draws: int, seed: int = 0) -> None:
    """The same Kinova task at ε = 1e-4 (the margin hint's 30%) over random plants and
    measurements: payload mass U(0, 1.2) kg at z U(−0.15, −0.05) m, q̇ noise σ drawn from
    {0, 1e-3, 1e-2}, noise seeds drawn; each draw run under both integrators. Counted: the
    runs that stop, and those in which some model's V grew more than 10× (Lemma 4.1)."""
    rng = np.random.default_rng(seed)
    base = re.sub(r"^physical = .*$", "physical = 1e-4", KINOVA.read_text().replace("t_final = 0.3", "t_final = 3.0"),
                  flags=re.MULTILINE)
    counts = {i: {"stops": 0, "V > 10×": 0, "ise": {}, "bad": [], "split": 0, "ticks": 0} for i in ("ab2", "rk4")}
    with tempfile.TemporaryDirectory() as tmp:
        for d in range(draws):
            mass, z = rng.uniform(0.0, 1.2), rng.uniform(-0.15, -0.05)
            sigma, nseed = rng.choice([0.0, 1e-3, 1e-2]), int(rng.integers(1 << 30))
            plant = f"payload = {{mass = {mass:.4f}, com = [0.0, 0.0, {z:.4f}], inertia = 0.0005}}"
            noise = f"noise = {{dq = {sigma:g}, seed = {nseed}}}\n" if sigma else ""
            for integrator in ("ab2", "rk4"):
                text = base.replace('method = "sampled"', f'method = "sampled"\nintegrator = "{integrator}"')
                text = re.sub(r"^payload = \{mass = 0\.7.*$", noise + plant, text, flags=re.MULTILINE)
                path = Path(tmp) / "k.toml"
                path.write_text(text)
                c = counts[integrator]
                try:
                    res = load_config(path).simulate()
                except mmac.Diverged as exc:
                    res = exc.partial
                    c["stops"] += 1
                else:
                    c["ise"][d] = res.ise().sum()
                V = res.signals["V"]
                c["split"] += res.info.get("split_ticks", 0)
                c["ticks"] += len(res.t)
                grew = float(np.max(V / V[0]))
                c["V > 10×"] += grew > 10
                if grew > 10:
                    c["bad"].append(f"{mass:.2f} kg, σ = {sigma:g}: V × {grew:.2g}"
                                    + ("" if d in c["ise"] else f", stopped at {res.t[-1]:.2f} s"))
    print(f"Kinova at ε = 1e-4, {draws} random plants and measurements (seed {seed}), 3 s each:")
    both = sorted(set(counts["ab2"]["ise"]) & set(counts["rk4"]["ise"]))
    for integrator, c in counts.items():
        print(f"  {integrator}: {c['stops']} stopped, {c['V > 10×']} with a model's V grown more than 10×"
              + (f"; {c['split']} of {c['ticks']} ticks split" if integrator == "rk4" else ""))
        for line in c["bad"]:
            print(f"      {line}")
    if both:
        ratio = np.array([counts["rk4"]["ise"][d] / counts["ab2"]["ise"][d] for d in both])
        print(f"  the {len(both)} draws both completed: ISE rk4 / ab2 median {np.median(ratio):.3g} "
              f"(range {ratio.min():.3g} … {ratio.max():.3g})")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--skip-thesis", action="store_true")
    ap.add_argument("--skip-kinova", action="store_true")
    ap.add_argument("--draws", type=int, default=0, help="also the Kinova over this many random plants (default: none)")
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")  # (the thesis's clipped starts, said once per run)
    if not args.skip_thesis:
        thesis_table()
    if not args.skip_kinova:
        kinova_table()
    if args.draws:
        kinova_draws(args.draws)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
