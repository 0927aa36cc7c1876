"""How often a θ_D box built from payload hypotheses fails to certify (docs/physical.md#box-or-physical).

For the payload scenarios of examples/compare/ (the Panda's link 7 with a grasp 0.2 m along
its z axis, the UR5's wrist 3 with a grasp 0.1 m along its z axis), random payload hypotheses
(mass 0–5 kg, principal moments 0–0.01 kg m², a COM region inside ±5 cm of the grasp, a
known COM point there, or a known COM at the grasp origin) are turned into the box :func:`mmac.payload.payload_box` starts from,
their interval hull, and checked as it checks it: every corner physical, then Assumption 3.1
for its θ_D image (:func:`mmac.payload.certification_study`). No simulation. Physically
consistent adaptation ([bounds.theta_D] physical = true) needs no such box.

    python examples/payload_certificate_study.py [--draws 100] [--samples 500] [--seed 2026]
"""

from __future__ import annotations

import argparse
import time

import mmac
from mmac.payload import certification_study, payload_parametrization

ARMS = (("Panda", "panda", "panda_link7", (0.0, 0.0, 0.2), ("panda_finger_joint1", "panda_finger_joint2")),
        ("UR5", "ur5", "wrist_3_link", (0.0, 0.0, 0.1), ()))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--draws", type=int, default=100)
    ap.add_argument("--samples", type=int, default=500, help="q samples of each certificate (mmac.certify_inertia_box)")
    ap.add_argument("--seed", type=int, default=2026)
    args = ap.parse_args(argv)
    print("| arm | COM | draws | fail | non-physical corner | Assumption 3.1 fails | failure rate | Wilson 95% | time (s) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for label, name, link, grasp, locked in ARMS:
        par = payload_parametrization(mmac.load_robot(name, locked_joints=locked), link=link, grasp=grasp)
        for what, known, com in (("region in ±5 cm", False, 0.05), ("known point in ±5 cm", True, 0.05),
                                 ("known, at the grasp", True, 0.0)):
            t0 = time.perf_counter()
            st = certification_study(par, draws=args.draws, seed=args.seed, known_com=known, com=com, samples=args.samples)
            lo, hi = st.wilson95
            print(f"| {label} | {what} | {st.n} | {st.failures} | {st.corner_failures} | "
                  f"{st.certificate_failures} | {st.rate:.2f} | [{lo:.2f}, {hi:.2f}] | {time.perf_counter() - t0:.0f} |")


if __name__ == "__main__":
    main()
