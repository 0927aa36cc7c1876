"""The models' tables of a run configuration: initial estimates, projection boxes and
gains (``[[models]]``, ``[bounds]``, ``[gains]``; docs/config.md). A mixin of
:mod:`mmac.config`'s builder, which provides ``self.top`` (the checked top table),
``self.errors`` and ``self.attempt``."""

from __future__ import annotations

import re

import numpy as np

from .config_values import Table, number, vector
from .errors import ConfigurationError, check_matrix
from .parametrization import Parametrization
from .physical import EPS
from .robot import Robot

#: the estimates of a model, in the order of θ_all
ESTIMATES = ("theta", "theta_D", "theta_C")
#: the keys of a ``[bounds.<estimate>]`` table
BOX_KEYS = ("lower", "upper", "center", "relative", "absolute", "hull", "physical", "payload")
_D_DIAG = re.compile(r"^\s*(.+?)\s*\*\s*diag\(\s*D\(\s*q0\s*\)\s*\)\s*$")
_TRUE = re.compile(r"^\s*true\s*(?:\*\s*(.+?))?\s*$")


def is_hull(value) -> bool:
    """Whether a ``[bounds.<estimate>]`` value is a hull of the models' estimates."""
    return isinstance(value, dict) and "hull" in value


class EstimateTables:
    """The builder's parsing of estimates, boxes and gains (see the module doc)."""

    def estimate(self, mt: Table, key: str, size, true: np.ndarray, box):
        """An initial estimate: numbers, "true", "true*f", or {random = {...}}; None for "random
        within a hull box" (an error reported by the caller)."""
        n, names = size
        where = mt.where(key)
        value = mt.get(key, "true")
        if isinstance(value, str) and _TRUE.match(value):
            factor = _TRUE.match(value).group(1)
            return true * (1.0 if factor is None else number(factor, where))
        if isinstance(value, dict):
            r = Table(value, where, ("random",))
            spec = Table(r.require("random"), f"{where}.random", ("seed", "within", "scale"))
            seed = spec.require("seed")
            if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
                raise ConfigurationError(f"{spec.where('seed')}: expected a non-negative integer, got {seed!r}")
            rng = np.random.default_rng(seed)
            if spec.has("scale"):
                if spec.has("within"):
                    raise ConfigurationError(f"{where}.random: give either 'within' or 'scale', not both")
                a, b = vector(spec.get("scale"), 2, spec.where("scale"))
                return true * rng.uniform(a, b, n)
            spec.string("within", ("bounds",), default="bounds")
            if box is None:
                if is_hull(self.top.get("bounds", {}).get(key)):
                    return None
                raise ConfigurationError(f"{where}: random within 'bounds' needs bounds.{key}")
            lo, hi = box
            return lo + (hi - lo) * rng.random(n)
        if isinstance(value, str):
            raise ConfigurationError(f"{where}: expected numbers, \"true\", \"true*<factor>\" or "
                                     f"{{random = {{seed = .., within = \"bounds\"}}}}, got {value!r}")
        return vector(value, n, where, names=names)

    def physical(self) -> float | None:
        """ε of ``bounds.theta_D.physical`` (true: mmac.physical.EPS), None if not given or false."""
        raw = self.top.get("bounds", {})
        raw = raw.get("theta_D") if isinstance(raw, dict) else None
        if not isinstance(raw, dict) or "physical" not in raw:
            return None
        value = raw["physical"]
        if value is True or value is False:
            return EPS if value else None
        eps = number(value, "bounds.theta_D.physical")
        if not eps > 0:
            raise ConfigurationError(f"bounds.theta_D.physical: expected true, false or a margin ε > 0, got {value!r}")
        return eps

    def box(self, bounds_t: Table, key: str, size, par: Parametrization, estimates):
        """(lower, upper) of bounds.<key>, or None; ``estimates``: the models' initial ones (for a hull)."""
        if not bounds_t.has(key):
            return None
        n, names = size
        b = Table(bounds_t.get(key), bounds_t.where(key), BOX_KEYS)
        if b.has("physical"):
            if key != "theta_D":
                raise ConfigurationError(f"{b.where('physical')}: only bounds.theta_D can be physical (link parameters)")
            other = [k for k in b.data if k != "physical"]
            if other:
                raise ConfigurationError(f"{b.where(other[0])}: physical = true replaces the box of bounds.theta_D; "
                                         "remove it")
            self.physical()  # checks its value
            return None
        given = [k for k in ("lower", "upper", "center", "hull", "payload") if b.has(k)]
        forms = {"lower": "lower/upper", "upper": "lower/upper", "center": "center", "hull": "hull", "payload": "payload"}

        if len({forms[k] for k in given}) != 1:
            raise ConfigurationError(f"{b.path}: give lower and upper, or center (with relative/absolute), "
                                     f"or hull = \"models\" (with relative/absolute); got {', '.join(given) or 'none'}")
        true = dict(zip(ESTIMATES, (par.theta, par.theta_D, par.theta_C)))[key]  # of the URDF

        def values(k):
            v = b.get(k)
            if isinstance(v, str) and _TRUE.match(v):
                f = _TRUE.match(v).group(1)
                return true * (1.0 if f is None else number(f, b.where(k)))
            return vector(v, n, b.where(k), names=names, broadcast=True)

        if "payload" in given:  # a box from payload hypotheses (mmac.payload.payload_box), theta_D's image
            return self.payload_box(b, key, par)
        if "lower" in given:
            for k in ("relative", "absolute"):
                if b.has(k):
                    raise ConfigurationError(f"{b.where(k)}: only with center or hull")
            b.require("lower")
            b.require("upper")
            lo, hi = values("lower"), values("upper")
        else:
            rel = vector(b.get("relative", 0.0), n, b.where("relative"), broadcast=True)
            ab = vector(b.get("absolute", 0.0), n, b.where("absolute"), broadcast=True)
            if np.any(rel < 0) or np.any(ab < 0):
                raise ConfigurationError(f"{b.path}: relative and absolute margins must be ≥ 0")
            if "center" in given:
                c = values("center")
                lo, hi = c - rel * np.abs(c) - ab, c + rel * np.abs(c) + ab
            else:
                b.string("hull", ("models",))
                if not estimates:  # (a kind without [[models]], e.g. "nominal" or "pd-gravity")
                    raise ConfigurationError(f"{b.where('hull')}: a hull of the models needs [[models]] tables, and there "
                                             "are none: give lower and upper, or center")
                E = np.array(estimates)
                lo, hi = E.min(axis=0), E.max(axis=0)
                pad = rel * (hi - lo) + ab
                lo, hi = lo - pad, hi + pad
        bad = np.flatnonzero(lo > hi)
        if bad.size:
            j = bad[0]
            raise ConfigurationError(f"{b.path}: lower > upper for {names[j]} (index {j}): {lo[j]:.6g} > {hi[j]:.6g}")
        return lo, hi

    def payload_box(self, b: Table, key: str, par: Parametrization):
        from .payload import payload_box

        h = Table(b.get("payload"), b.where("payload"), ("mass", "com", "com_lower", "com_upper", "inertia"))
        mass = vector(h.require("mass"), 2, h.where("mass"))
        com = ((vector(h.require("com_lower"), 3, h.where("com_lower")), vector(h.require("com_upper"), 3, h.where("com_upper")))
               if h.has("com_lower") or h.has("com_upper") else vector(h.get("com", [0.0, 0.0, 0.0]), 3, h.where("com")))
        inertia = h.get("inertia", 0.0)
        inertia = vector(inertia, 2, h.where("inertia")) if isinstance(inertia, list) else h.number("inertia", 0.0)
        try:
            box = payload_box(par, mass=mass, com=com, inertia=inertia)
        except ConfigurationError as exc:
            raise ConfigurationError(f"{h.path}: {exc}") from exc
        return {"theta": box.theta, "theta_D": box.theta_D, "theta_C": box.theta_C}[key]

    def gain(self, table: Table, key: str, n: int, robot: Robot, q0, default):
        value = table.get(key, default)
        where = table.where(key)
        if isinstance(value, str):
            m = _D_DIAG.match(value)
            if not m:
                raise ConfigurationError(f"{where}: expected a number, a list (diagonal), a matrix, or \"<k>*diag(D(q0))\", "
                                         f"got {value!r}")
            if n != robot.nv:
                raise ConfigurationError(f"{where}: \"{value}\" is only for joint-space gains (K0, Lambda1, Lambda)")
            return number(m.group(1), where) * np.diag(np.diag(robot.mass_matrix(q0)))
        if isinstance(value, list):
            value = [[number(x, where) for x in row] if isinstance(row, list) else number(row, where) for row in value]
        else:
            value = number(value, where)
        return check_matrix(value, (n, n), where)


__all__ = ["BOX_KEYS", "ESTIMATES", "EstimateTables", "is_hull"]
