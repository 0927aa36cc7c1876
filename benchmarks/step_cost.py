"""Benchmark: cost of one controller evaluation (the hot path) and of a thesis run.

Prints, per arm and per number of models N, the mean wall time of
``AdaptiveController.rhs`` (one evaluation of (4.1), (4.9)-(4.11), (4.13), (4.16) for
all N models, with its shared ``Parametrization.step``), of ``update()``, and of the
regressor work alone. Figures only; nothing is asserted.

    python benchmarks/step_cost.py [--repeat 300]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import mmac
import mmac.thesis as th

LOCKS = {"panda": ("panda_finger_joint1", "panda_finger_joint2")}


def _timeit(f, repeat: int) -> float:
    f()
    t0 = time.perf_counter()
    for _ in range(repeat):
        f()
    return (time.perf_counter() - t0) / repeat


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=300)
    ap.add_argument("--skip-run", action="store_true", help="skip the 20 s thesis run")
    args = ap.parse_args(argv)
    print(f"{'arm':14s} {'nv':>3s} {'N':>3s} {'step() us':>10s} {'rhs() us':>10s} {'update() us':>12s}")
    for name in ("thesis_2link", "ur5", "panda"):
        robot = mmac.load_robot(name, locked_joints=LOCKS.get(name, ()))
        par = th.parametrization(robot) if name == "thesis_2link" else mmac.parametrize(robot)
        q, dq = robot.random_configuration(np.random.default_rng(0)), np.full(robot.nv, 0.3)
        traj = mmac.Sinusoid(q, 0.2, 1.0)
        for N in (1, 3, 10):
            models = [mmac.AdaptiveModel(par.theta, par.theta_D, par.theta_C, s_hat=np.full(robot.nv, 0.1))] * N
            ctrl = mmac.AdaptiveController(par, models, dt=1e-3, trajectory=traj)
            x = ctrl.initial_state()
            _, _, _, dv, _ = ctrl.signals(0.0, q, dq)
            t_step = _timeit(lambda: par.step(q, dq, dq, dv), args.repeat)
            t_rhs = _timeit(lambda: ctrl.rhs(0.0, q, dq, x, 0), args.repeat)
            ctrl.reset()
            k = [0]

            def upd():
                ctrl.update(k[0] * 1e-3, q, dq)
                k[0] += 1

            t_upd = _timeit(upd, args.repeat)
            print(f"{name:14s} {robot.nv:3d} {N:3d} {1e6 * t_step:10.1f} {1e6 * t_rhs:10.1f} {1e6 * t_upd:12.1f}")
    if not args.skip_run:
        t0 = time.perf_counter()
        th.run("I", "multiple", t_final=20.0, dt=1e-3)
        print(f"thesis Case I, 3 models, 20 s at dt = 1 ms (RK4, 80k evaluations): {time.perf_counter() - t0:.1f} s wall")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
