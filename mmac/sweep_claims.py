"""The thesis claims at every grid point of a sensitivity sweep (examples/sweeps/sensitivity_*.toml).

A sensitivity sweep runs the five thesis runs (:data:`mmac.thesis.RUNS`) as its schemes,
named ``I_single``, ``I_multiple``, ``II_single``, ``II_multiple``, ``III_multiple``, at
every grid point of one reading the thesis leaves open, with ``--keep-results``. Here
:func:`mmac.thesis.claims` — the same criteria as the claims table — is evaluated on the
kept results of each grid point, so the verdicts are comparable with the faithful
reading's. The claims that use the constant T_min of Ch. 4.5 (the switch at the first
allowed tick, J_3 from t = T_min) are evaluated as the table states them.
"""

from __future__ import annotations

from pathlib import Path

from .errors import MmacError

__all__ = ["NOT_REPRODUCED", "SCHEME_RUNS", "claims_by_point", "claims_markdown"]

#: The scheme names of a sensitivity sweep and the thesis run each one is.
SCHEME_RUNS = {"I_single": ("I", "single"), "I_multiple": ("I", "multiple"), "II_single": ("II", "single"),
               "II_multiple": ("II", "multiple"), "III_multiple": ("III", "multiple")}


def claims_by_point(out, spec) -> list[dict]:
    """For every grid point (its first draw): ``{"point", "grid", "claims": [Claim, ...], "left_out"}``
    from the results the sweep kept in ``out/results``. A run that is missing or did not
    complete (a diverged run's partial result) is left out, with its claims; ``left_out``
    says which and why."""
    from . import thesis
    from .results import load_result
    from .sweep_spec import grid_points
    from .sweeps import RESULTS_DIR

    names = [s.name for s in spec.schemes]
    unknown = [n for n in names if n not in SCHEME_RUNS]
    if unknown:
        raise MmacError(f"{spec.source}: schemes {', '.join(unknown)} are not thesis runs ({', '.join(SCHEME_RUNS)})")
    out = Path(out)
    points = []
    for p, grid in enumerate(grid_points(spec)):
        k = p * spec.draws
        runs, left_out = {}, {}
        for name in names:
            path = out / RESULTS_DIR / f"sample{k:06d}_{name}.npz"
            if not path.is_file():
                left_out[name] = "no result kept"
                continue
            res = load_result(path)
            if res.info.get("status") != "complete":  # a diverged run's partial result: no claim from it
                left_out[name] = str(res.info.get("status"))
                continue
            runs[SCHEME_RUNS[name]] = res
        points.append({"point": p, "grid": grid, "claims": thesis.claims(runs), "left_out": left_out})
    return points


#: The claims of the table that the faithful reading does not reproduce (README's claims table).
NOT_REPRODUCED = ("ch3_II_convergence", "ch3_I_parameters", "ch3_II_parameters", "ch4_I_single_10s", "ch4_II_faster",
                  "ch4_I_overshoot_avoided", "ch4_II_overshoot_smaller", "ch4_III_model2", "ch4_III_no_better")


def claims_markdown(points: list[dict], keys=None, *, numbers: bool = True) -> str:
    """A table: one row per grid point, one column per claim (``keys``: those claims only),
    each cell the verdict and (``numbers``) our number."""
    keys = keys or ([c.key for c in points[0]["claims"]] if points else [])
    lines = ["| reading | " + " | ".join(keys) + " |", "|---" * (len(keys) + 1) + "|"]
    for p in points:
        by = {c.key: c for c in p["claims"]}
        cells = [("**yes**" if by[k].reproduced else "no") + (f": {by[k].ours}" if numbers else "") if k in by else "—"
                 for k in keys]
        reading = ", ".join(f"{name} = {value}" for name, value in p["grid"].items())
        lines.append(f"| {reading} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
