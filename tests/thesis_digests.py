"""Digests of the thesis runs, for the bit-identical check of tests/test_digests.py.

``python tests/thesis_digests.py --write`` runs every thesis scenario (Cases I, II,
III; single and multiple models; rk4 and sampled) and stores a SHA-256 of each
result's arrays in ``tests/data/thesis_digests.json``, with the CPU it ran on: the
compiled small products may reassociate their sums for the host's vector width, so
bits are compared only on the CPU that wrote them (elsewhere the final state is
compared to 1e-9 relative). Rewrite the file only for a change that is meant to
move the bits, and say so in its commit message.
"""

from __future__ import annotations

import argparse
import hashlib
import json
from pathlib import Path

import numpy as np

ARRAYS = ("t", "q", "dq", "e", "u", "sigma", "J", "theta", "theta_D", "theta_C", "s_hat", "s_tilde", "V")
FILE = Path(__file__).with_name("data") / "thesis_digests.json"
#: (case, scheme) of the stored runs and their horizons: the quick suite runs the short
#: ones (past the first switch at T_min = 0.5 s), the slow suite the thesis's 20 s
RUNS = (("I", "single"), ("I", "multiple"), ("II", "single"), ("II", "multiple"), ("III", "multiple"))
HORIZONS = {"short": 2.0, "full": 20.0}
METHODS = ("rk4", "sampled")


def cpu() -> str:
    """The host CPU as LLVM names it (the target numba compiles for)."""
    import llvmlite.binding as llvm

    return llvm.get_host_cpu_name()


def digest(result) -> str:
    """SHA-256 of the result's arrays, in the order of :data:`ARRAYS` (dtype and shape included)."""
    h = hashlib.sha256()
    for name in ARRAYS:
        a = np.ascontiguousarray(getattr(result, name))
        h.update(f"{name}:{a.dtype.str}:{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def summary(result) -> list[float]:
    """The last tick's q, q̇ and estimates (for the cross-CPU comparison)."""
    return np.concatenate([result.q[-1], result.dq[-1], result.theta[-1].ravel(), result.theta_D[-1].ravel(),
                           result.theta_C[-1].ravel(), result.J[-1].ravel()]).tolist()


def key(case: str, scheme: str, method: str, horizon: str) -> str:
    return f"{case}/{scheme}/{method}/{horizon}"


def compute(horizons=tuple(HORIZONS)) -> dict:
    import mmac

    out = {}
    for horizon in horizons:
        for case, scheme in RUNS:
            for method in METHODS:
                res = mmac.thesis.run(case, scheme, t_final=HORIZONS[horizon], method=method)
                out[key(case, scheme, method, horizon)] = {"sha256": digest(res), "final": summary(res)}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write", action="store_true", help="store the digests of this checkout")
    args = ap.parse_args()
    runs = compute()
    text = json.dumps({"cpu": cpu(), "runs": runs}, indent=1)
    if args.write:
        FILE.parent.mkdir(exist_ok=True)
        FILE.write_text(text + "\n")
        print(f"wrote {FILE} ({len(runs)} runs, cpu {cpu()})")
    else:
        print(text)


if __name__ == "__main__":
    main()
