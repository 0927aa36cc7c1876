"""Payloads in the replay: a payload picked up by a plant event (``info["events"]``,
:mod:`mmac.plant`) is drawn as a sphere at its centre of mass on the link that carries
it, shown only between its pick-up and the next put-down (:func:`add_payloads`, keyed
in the page's animation; :func:`show_payloads` for live playback)."""

from __future__ import annotations

from dataclasses import dataclass

import meshcat.geometry as mg
import numpy as np
import pinocchio as pin

__all__ = ["PayloadShape", "add_payloads", "payload_shapes", "show_payloads"]

#: Colour of a carried payload.
PAYLOAD_COLOR = 0x3a3a3a
#: Density (kg/m³) that sizes a payload's sphere from its mass (within [1.5, 8] cm radius).
DENSITY = 2000.0


@dataclass(frozen=True)
class PayloadShape:
    """One picked-up payload: where it sits (the joint id of its link and its centre of
    mass in that joint's frame), the sphere's radius, and [t_on, t_off) while carried."""

    joint: int
    point: np.ndarray
    radius: float
    t_on: float
    t_off: float


def payload_shapes(events, link_names: list[str]) -> list[PayloadShape]:
    """The payloads of ``events`` (the result's ``info["events"]``): each pick-up carried
    until the next put-down (or the end). Entries that are not well formed are skipped."""
    out, carried = [], []
    for e in events or []:
        if not isinstance(e, dict) or not isinstance(e.get("t"), (int, float)):
            continue
        t = float(e["t"])
        if e.get("what") == "pick-up" and e.get("link") in link_names:
            try:
                com = np.asarray(e.get("com", [0, 0, 0]), dtype=float).reshape(3)
                mass = float(e.get("mass", 0.0))
            except (TypeError, ValueError):
                continue
            if not (np.all(np.isfinite(com)) and np.isfinite(mass) and mass >= 0):
                continue
            radius = float(np.clip((3 * mass / (4 * np.pi * DENSITY)) ** (1 / 3), 0.015, 0.08))
            carried.append((link_names.index(e["link"]) + 1, com, radius, t))
        elif e.get("what") == "put-down":
            out += [PayloadShape(j, c, r, t0, t) for j, c, r, t0 in carried]
            carried = []
    return out + [PayloadShape(j, c, r, t0, np.inf) for j, c, r, t0 in carried]


def _node(viewer, i: int):
    return viewer[f"mmac/payload/{i}"]


def _placement(data, shape: PayloadShape) -> np.ndarray:
    return data.oMi[shape.joint].act(pin.SE3(np.eye(3), shape.point)).homogeneous


def add_payloads(viewer, model, configurations, t, animation, events, link_names) -> list[PayloadShape]:
    """Draw the payloads of ``events`` under ``viewer``: a sphere each, placed at every
    frame (``configurations``: Pinocchio q of each frame time ``t``) and visible in the
    animation only while carried."""
    shapes = payload_shapes(events, link_names)
    if not shapes:
        return shapes
    data = model.createData()
    for i, s in enumerate(shapes):
        node = _node(viewer, i)
        node.set_object(mg.Sphere(s.radius), mg.MeshLambertMaterial(color=PAYLOAD_COLOR))
        on = (t >= s.t_on - 1e-12) & (t < s.t_off - 1e-12)
        for k, qk in enumerate(configurations):
            pin.forwardKinematics(model, data, qk)
            animation.at_frame(node, k).set_transform(_placement(data, s))
        # visibility steps at the frames where it changes (boolean keys hold until the next)
        for k in [0, *(np.flatnonzero(np.diff(on.astype(int))) + 1)]:
            animation.at_frame(node, int(k)).set_property("visible", "boolean", bool(on[k]))
        node.set_property("visible", bool(on[0]))
        pin.forwardKinematics(model, data, configurations[0])
        node.set_transform(_placement(data, s))
    return shapes


def show_payloads(viewer, shapes, data, t: float) -> None:
    """Live playback: each payload at its place for the arm's current kinematics ``data``
    (``oMi`` up to date), visible only while carried at time ``t``."""
    for i, s in enumerate(shapes):
        node = _node(viewer, i)
        node.set_property("visible", bool(s.t_on - 1e-12 <= t < s.t_off - 1e-12))
        node.set_transform(_placement(data, s))
