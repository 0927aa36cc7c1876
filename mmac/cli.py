"""The ``mmac`` command line (console script ``mmac = mmac.cli:main``).

    mmac demo [--robot NAME|URDF] [--lock JOINT ...]   a short tour of the library
    mmac robots                                        the robot names mmac knows
    mmac thesis [--dt DT] [--t-final T] [--out DIR]    the thesis reproduction (SPEC §5)

Each subcommand is one :class:`Command` in :data:`COMMANDS`: a name, a one-line
help, a function that adds its arguments to its parser, and a function that runs
it and returns the exit code. To add a subcommand (e.g. ``mmac thesis``), write
those two functions and add an entry to :data:`COMMANDS`; nothing else changes.

Errors that mmac raises on purpose (:class:`mmac.MmacError`) are printed as one
line ``mmac: error: ...`` on stderr with exit code 2, without a traceback. Usage
errors are argparse's own (also exit code 2).
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from .errors import MmacError


@dataclass(frozen=True)
class Command:
    """One subcommand: ``configure(parser)`` adds its arguments, ``run(args)`` returns the exit code."""

    help: str
    configure: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]


def _version() -> str:
    import importlib.metadata

    try:
        return importlib.metadata.version("mmac")
    except importlib.metadata.PackageNotFoundError:  # a source checkout without install
        return "unknown"


# ====================================================================== mmac demo
def _configure_demo(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--robot",
        default="thesis_2link",
        metavar="NAME",
        help="a robot name (see `mmac robots`) or a URDF path (default: %(default)s)",
    )
    p.add_argument(
        "--lock",
        nargs="+",
        action="extend",
        default=[],
        metavar="JOINT",
        help="joints to lock at their neutral position, e.g. panda_finger_joint1 panda_finger_joint2",
    )


def _run_demo(args: argparse.Namespace) -> int:
    from . import load_robot, parametrize, thesis

    # load everything first: a bad --robot fails before anything is printed
    robot = load_robot(args.robot, locked_joints=tuple(args.lock))
    default = parametrize(robot)
    arm = load_robot("thesis_2link")
    par = thesis.parametrization(arm)

    print(f"Thesis arm: {arm!r}")
    print("Thesis parametrization (3.46), (3.48), (3.49), true values from the URDF:")
    print(par.describe())
    print(f"theta* = {np.array2string(par.theta, precision=6, suppress_small=True, separator=', ')}")
    print()

    locked = f" (locked: {', '.join(args.lock)})" if args.lock else ""
    print(f"Robot {robot.name!r}{locked}")
    print(f"  nv = {robot.nv}")
    print(f"  joints: {', '.join(robot.joint_names)}")
    print("  default parametrization (identifiable base parameters):")
    print(f"    m = {default.m}, m_D = {default.m_D}, m_C = {default.m_C}")
    return 0


# ====================================================================== mmac robots
def _configure_robots(p: argparse.ArgumentParser) -> None:
    pass


def _run_robots(args: argparse.Namespace) -> int:
    from . import available_robots

    for name in available_robots():
        print(name)
    return 0


# ====================================================================== mmac thesis
def _configure_thesis(p: argparse.ArgumentParser) -> None:
    p.add_argument("--dt", type=float, default=1e-3, help="control period and RK4 step in s (default: %(default)s)")
    p.add_argument("--t-final", type=float, default=20.0, help="horizon of every run in s (default: %(default)s)")
    p.add_argument("--out", default="runs/thesis", help="folder for the saved runs (.npz + .json) (default: %(default)s)")
    p.add_argument("--jobs", type=int, default=2, help="runs in parallel processes (default: %(default)s)")
    p.add_argument("--markdown", action="store_true", help="print the claims as a Markdown table")


def _run_thesis(args: argparse.Namespace) -> int:
    import time

    from . import thesis

    t0 = time.perf_counter()
    items, runs = thesis.reproduce(t_final=args.t_final, dt=args.dt, save_dir=args.out, jobs=max(1, args.jobs))
    if args.markdown:
        print(thesis.claims_table(items))
    else:
        print(f"Thesis reproduction (SPEC §5): {len(runs)} runs of {args.t_final:g} s at dt = {args.dt:g} s, "
              f"saved in {args.out}/ ({time.perf_counter() - t0:.0f} s)")
        for c in items:
            verdict = "reproduced    " if c.reproduced else "NOT reproduced"
            print(f"  [{verdict}] {c.claim} ({c.source}): thesis {c.thesis}; ours {c.ours}  [{c.criterion}]")
    n_ok = sum(c.reproduced for c in items)
    print(f"{n_ok} of {len(items)} claims reproduced")
    return 0


# ====================================================================== registry
#: Every subcommand, by name, in the order ``mmac --help`` lists them.
COMMANDS: dict[str, Command] = {
    "demo": Command("a short demo: the thesis arm's parameters and a robot's parametrization sizes", _configure_demo, _run_demo),
    "robots": Command("list the robot names mmac can load", _configure_robots, _run_robots),
    "thesis": Command("run the thesis scenarios (Cases I-III) and report every claim as reproduced or not", _configure_thesis, _run_thesis),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mmac",
        description="Adaptive multiple-model switching control of robot manipulators (Pinocchio).",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, cmd in COMMANDS.items():
        p = sub.add_parser(name, help=cmd.help, description=cmd.help)
        cmd.configure(p)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``mmac`` with ``argv`` (default ``sys.argv[1:]``); returns the exit code.

    Usage errors raise ``SystemExit(2)`` (argparse); :class:`mmac.MmacError` is
    printed as ``mmac: error: ...`` on stderr and gives 2.
    """
    args = build_parser().parse_args(None if argv is None else list(argv))
    try:
        return COMMANDS[args.command].run(args)
    except MmacError as exc:
        message = " ".join(str(exc).split("\n"))
        print(f"mmac: error: {message}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # python -m mmac.cli
    sys.exit(main())
