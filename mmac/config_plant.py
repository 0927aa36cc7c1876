"""The ``[plant]`` keys of a run configuration that act while it runs: events, friction,
sensors and the engine (docs/config.md, ``[plant]``; :mod:`mmac.plant`).

    [plant]
    friction = "urdf"                       # or {viscous = [...], coulomb = [...], eps = 1e-3}
    noise = {q = 1e-4, dq = 1e-3, seed = 1} # the controller's measurements (method = "sampled")
    delay = 2                               # ticks
    engine = "mujoco"                       # or "pinocchio" (the default)
    saturate = true                         # torque clipped to the URDF's effort limits

    [[plant.events]]
    t = 2.0
    payload = {mass = 1.5, com = [0, 0, 0.05], link = "link2"}   # picked up
    [[plant.events]]
    t = 6.0
    drop = true                                                   # put down
    [[plant.events]]
    t = 8.0
    scale = {"link2" = 1.1}                                       # link parameters scaled
"""

from __future__ import annotations

import numpy as np

from .config_values import Table, combined, number, vector
from .errors import ConfigurationError, MmacError, check_matrix, without_path
from .plant import Friction, Noise, Payload, PlantEvent, PlantPhases
from .robot import Robot

__all__ = ["payload_table", "plant_options", "with_payloads"]

#: The keys of ``[plant]`` (the arm's own, then what acts while the run goes).
PLANT_KEYS = ("payload", "scale", "events", "friction", "noise", "delay", "engine", "saturate")


def payload_table(value, robot: Robot, where: str) -> Payload:
    """A :class:`~mmac.Payload` from ``{mass, com, inertia, link}`` (inertia: a number k
    for k I, a diagonal of 3, or 3 × 3)."""
    p = Table(value, where, ("mass", "com", "inertia", "link"))
    mass = p.number("mass", nonnegative=True)
    com = tuple(vector(p.get("com", [0.0, 0.0, 0.0]), 3, p.where("com")))
    inertia = None
    if p.has("inertia"):
        raw = p.get("inertia")
        vals = ([[number(x, p.where("inertia")) for x in row] if isinstance(row, list) else number(row, p.where("inertia"))
                 for row in raw] if isinstance(raw, list) else number(raw, p.where("inertia")))
        inertia = check_matrix(vals, (3, 3), p.where("inertia"))
    link = p.string("link", robot.link_names, default=robot.link_names[-1])
    return Payload(mass, com, inertia, link)


def with_payloads(robot: Robot, value, where: str) -> Robot:
    """``robot`` carrying one payload table (:func:`payload_table`) or each of a list of
    them; an arm that is then not physical is blamed on the key ``where``, not on the URDF."""
    items = value if isinstance(value, list) else [value]
    for k, item in enumerate(items):
        w = f"{where}[{k}]" if isinstance(value, list) else where
        payload = payload_table(item, robot, w)
        try:
            robot = payload.on(robot)
        except MmacError as exc:
            raise ConfigurationError(f"{w}: the arm carrying this payload ({payload.mass:g} kg on link '{payload.link}') is "
                                     f"not physical: {without_path(exc, robot.urdf_path)}") from exc
    return robot


def _events(raw, robot: Robot) -> list[PlantEvent]:
    if not isinstance(raw, list) or not all(isinstance(e, dict) for e in raw):
        raise ConfigurationError("plant.events: expected [[plant.events]] tables (t = ..., and payload, drop or scale)")
    out = []
    for i, item in enumerate(raw):
        e = Table(item, f"plant.events[{i}]", ("t", "payload", "drop", "scale"))
        t = e.number("t", nonnegative=True)
        given = [k for k in ("payload", "drop", "scale") if e.has(k)]
        if len(given) != 1:
            raise ConfigurationError(f"plant.events[{i}]: give exactly one of payload = {{...}}, drop = true or scale = ..., "
                                     f"got {', '.join(given) or 'none'}")
        if e.has("payload"):
            out.append(PlantEvent(t, payload=payload_table(e.get("payload"), robot, e.where("payload"))))
        elif e.has("drop"):
            if e.get("drop") is not True:
                raise ConfigurationError(f"{e.where('drop')}: expected true (the payloads picked up so far are put down), "
                                         f"got {e.get('drop')!r}")
            out.append(PlantEvent(t, drop=True))
        else:
            scale = e.get("scale")
            if isinstance(scale, dict):
                scale = {k: number(v, f"{e.where('scale')}.{k}") for k, v in scale.items()}
            else:
                scale = number(scale, e.where("scale"))
            out.append(PlantEvent(t, scale=scale))
    return out


def _friction(raw, robot: Robot) -> Friction:
    if raw == "urdf":
        return Friction.from_urdf(robot)
    if isinstance(raw, str):
        raise ConfigurationError(f"plant.friction: expected \"urdf\" or a table {{viscous, coulomb, eps}}, got {raw!r}")
    f = Table(raw, "plant.friction", ("viscous", "coulomb", "eps"))

    def coefficients(key):
        if not f.has(key):
            return 0.0
        val = f.get(key)
        return vector(val, robot.nv, f.where(key)) if isinstance(val, list) else f.number(key, nonnegative=True)

    friction = Friction(coefficients("viscous"), coefficients("coulomb"), f.number("eps", 1e-3, positive=True))
    friction.vectors(robot.nv)  # non-negative, the right size
    return friction


def _noise(raw, nv: int) -> Noise:
    n = Table(raw, "plant.noise", ("q", "dq", "seed"))

    def sigma(key):
        if not n.has(key):
            return 0.0
        val = n.get(key)
        return vector(val, nv, n.where(key)) if isinstance(val, list) else n.number(key, nonnegative=True)

    seed = n.number("seed", 0.0, nonnegative=True)
    if seed != int(seed):
        raise ConfigurationError(f"plant.noise.seed: expected an integer ≥ 0, got {seed:g}")
    return Noise(sigma("q"), sigma("dq"), int(seed))


def _saturate(value, plant: Robot) -> bool:
    """``plant.saturate``: clip the applied torque to the URDF's effort limits (:func:`~mmac.simulate`'s
    ``saturate``), which must then be positive and finite for every joint."""
    if not isinstance(value, bool):
        raise ConfigurationError(f"plant.saturate: expected true or false, got {value!r}")
    limit = np.asarray(plant.model.effortLimit, dtype=float)
    bad = [name for name, x in zip(plant.joint_names, limit) if not (np.isfinite(x) and x > 0)]
    if value and bad:
        raise ConfigurationError(f"plant.saturate = true needs a positive finite <limit effort=...> for every joint "
                                 f"in {plant.name!r}'s URDF; joint(s) {', '.join(map(repr, bad))} have "
                                 f"{', '.join(f'{x:g}' for x, n in zip(limit, plant.joint_names) if n in bad)}")
    return value


def plant_options(top: Table, plant: Robot, *, method: str, dt: float, t_final: float) -> dict:
    """The keyword arguments of :func:`~mmac.simulate` that ``[plant]`` sets (events,
    friction, noise, delay, plant, saturate), checked against the run (``plant``: the arm with
    ``[plant]``'s payload and scale)."""
    p = top.table("plant", PLANT_KEYS)
    out: dict = {}
    errors: list[MmacError] = []

    def attempt(key, fn):
        try:
            out[key] = fn()
        except MmacError as exc:
            errors.append(exc)

    if p.has("events"):
        attempt("events", lambda: _events(p.get("events"), plant))
    if p.has("friction"):
        attempt("friction", lambda: _friction(p.get("friction"), plant))
    if p.has("noise"):
        attempt("noise", lambda: _noise(p.get("noise"), plant.nv))
    if p.has("delay"):
        def delay():
            k = p.number("delay", nonnegative=True)
            if k != int(k):
                raise ConfigurationError(f"plant.delay: expected a whole number of ticks ≥ 0, got {k:g}")
            return int(k)
        attempt("delay", delay)
    if p.has("engine"):
        attempt("plant", lambda: p.string("engine", ("pinocchio", "mujoco")))
    if p.has("saturate"):
        attempt("saturate", lambda: _saturate(p.get("saturate"), plant))
    if not errors and (out.get("noise") is not None or out.get("delay")) and method != "sampled":
        errors.append(ConfigurationError("plant.noise / plant.delay act on the measurements of a sampled loop: "
                                         "set method = \"sampled\""))
    if not errors and out.get("plant", "pinocchio") != "pinocchio" and method != "sampled":
        errors.append(ConfigurationError("plant.engine = \"mujoco\" is driven through the controller's update(): "
                                         "set method = \"sampled\""))
    if not errors and out.get("events"):
        try:  # the order of the events (a put-down after a pick-up), their times, their arms
            PlantPhases(plant, out["events"], dt, round(t_final / dt))
        except MmacError as exc:
            errors.append(ConfigurationError(f"plant.events: {exc}"))
    if errors:
        raise combined(errors)
    if out.get("plant") == "pinocchio":
        del out["plant"]
    return out
