"""Units and names for the figures: joint units from the joint types, parameter labels
and units from the parametrization (:mod:`mmac.parameter_table`).

A result's arm is found from ``result.info["robot"]`` (its URDF, else its name), as
:func:`mmac.replay.robot_of` does, but a figure that cannot find it still draws, with
the generic "rad or m".
"""

from __future__ import annotations

import json
import re
from pathlib import Path

from .errors import MmacError

__all__ = ["FORCE_UNITS", "POSITION_UNITS", "common_unit", "joint_units", "model_name", "parameter_labels",
           "parameter_unit_label", "robot_of"]

_NAME_TERMS = 1  # terms of a long combination kept in a legend (then "…")
_ROBOTS: dict = {}


def model_name(info, i: int) -> str:
    """Model ``i``'s (0-based) name in the figures and the replay page: "model i+1", and
    its label from the config (``info["models"]``, e.g. "model 1 (0 kg)") when it has one
    other than that."""
    labels = info.get("models") if isinstance(info, dict) else None
    label = labels[i] if isinstance(labels, (list, tuple)) and 0 <= i < len(labels) else None
    default = f"model {i + 1}"
    return default if label is None or str(label) in ("", default) else f"{default} ({label})"


def robot_of(result, robot=None):
    """The arm of ``result`` (for joint kinds): ``robot`` if given, else reloaded from
    ``result.info["robot"]`` (its URDF, else its name; cached), None if that fails."""
    if robot is not None:
        return robot
    info = result.info.get("robot") if isinstance(result.info, dict) else None
    if not isinstance(info, dict):
        return None
    key = json.dumps(info, sort_keys=True, default=str)
    if key not in _ROBOTS:
        from .robot import load_robot

        found = None
        for source in (info.get("urdf"), info.get("name")):
            if not source or (source == info.get("urdf") and not Path(source).is_file()):
                continue
            try:
                found = load_robot(source, locked_joints=tuple(info.get("locked_joints") or ()))
                break
            except MmacError:
                continue
        _ROBOTS[key] = found
    robot = _ROBOTS[key]
    return robot if robot is not None and robot.nv == result.q.shape[1] else None


def joint_units(result, robot=None) -> list[str | None]:
    """Per joint: "rad" (revolute, continuous) or "m" (prismatic); None when the arm is unknown."""
    robot = robot_of(result, robot)
    if robot is None:
        return [None] * result.q.shape[1]
    return ["m" if j.kind == "prismatic" else "rad" for j in robot.joints]


def common_unit(units, each: dict, mixed: str) -> str:
    """One axis label for several joints: their common unit, else ``mixed``."""
    kinds = set(units)
    return each[kinds.pop()] if len(kinds) == 1 and None not in kinds else mixed


POSITION_UNITS = {"rad": "rad", "m": "m"}
FORCE_UNITS = {"rad": "N·m", "m": "N"}


def _math(sym: str) -> str:
    """θ1 → $\\theta_{1}$, θ_D2 → $\\theta_{D2}$, θ_C → $\\theta_{C}$ (the figures' symbols)."""
    return "$\\theta_{" + sym[1:].lstrip("_") + "}$" if sym[1:] else "$\\theta$"


def _short(name: str, terms: int) -> str:
    """The first ``terms`` terms of a combination "a + 0.3*b - c" (then " …")."""
    parts = re.split(r" (?=[+-] )", name)
    return name if len(parts) <= terms else " ".join(parts[:terms]) + " …"


def parameter_labels(par, vector: str, *, names: bool = True) -> list[str]:
    """Legend labels of θ (``vector`` "theta"), θ_D or θ_C of ``par``: the symbol, the
    entry's name shortened to its leading term(s) plus "…" (more terms where two would
    read alike; a θ-gravity entry named like a θ-inertial one is marked "(gravity)"), and
    its unit in brackets. A declared label without a link parameter in it (the thesis's
    "theta1") shows its combination instead. ``names=False``: symbol and unit only."""
    from .parameter_table import parameter_rows

    rows = [r for r in parameter_rows(par) if r.vector == vector]
    full = [r.name if "." in r.name or r.block == "θ friction" else r.combination for r in rows]
    if not names:
        return [f"{_math(r.symbol)} [{r.unit}]" for r in rows]
    short = []
    for k, name in enumerate(full):
        terms = _NAME_TERMS
        text = _short(name, terms)
        while any(_short(o, terms) == text for j, o in enumerate(full) if j != k and o != name) and text != name:
            terms += 1
            text = _short(name, terms)
        short.append(text)
    seen = {}
    for k, r in enumerate(rows):
        if short[k] in seen and r.block == "θ gravity":
            short[k] += " (gravity)"
        seen.setdefault(short[k], k)
    return [f"{_math(r.symbol)} {s} [{r.unit}]" for r, s in zip(rows, short)]


def parameter_unit_label(par, vector: str) -> str:
    """The unit of a panel of ``vector``'s entries: their common unit, else a pointer to the legend."""
    if par is None:
        return ""
    from .parameter_table import parameter_rows

    units = {r.unit for r in parameter_rows(par) if r.vector == vector}
    return f" ({units.pop()})" if len(units) == 1 else " (units in legend)"
