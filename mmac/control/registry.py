"""The controller kinds a run configuration can name: ``[controller] kind = "..."``.

A kind is a name, a builder and the options it reads from the ``[controller]`` table.
:mod:`mmac.config` parses what every kind shares (the arm, the parametrization, the
trajectory, the models' estimates and gains, the boxes, the switching settings) into a
:class:`BuildSpec`; the kind's builder makes its controller from it. A control law in
its own file registers its kind with :func:`register` at import; ``"mmac"`` (the
thesis's scheme) is the default.

A law outside mmac reaches ``mmac run``, ``compare`` and ``sweep`` (and their Dask
workers) through an entry point of its package in the group :data:`ENTRY_POINTS`, naming
a module that calls :func:`register` when imported, or a function of no arguments that
does (docs/architecture.md, "Adding a controller"): :func:`kinds` loads them once.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..errors import ConfigurationError, unknown_name
from .adaptive import AdaptiveController
from .base import Controller
from .nominal import NominalController


@dataclass(frozen=True)
class BuildSpec:
    """What a run configuration gives a kind's builder.

    par: the parametrization;  robot: the controller's model (a Robot).
    models: the [[models]] tables as :class:`~mmac.AdaptiveModel` (initial estimates and gains),
    in order;  labels: their names.  Lambda: (nv, nv) Λ of (3.1).
    boxes: {"theta", "theta_D", "theta_C"}: (lower, upper) or None each; "theta_D_physical":
        ε of ``bounds.theta_D.physical`` or None (docs/physical.md).
    lam, T_min, eps0: the [switching] settings;  dt: the control period.
    trajectory: the desired trajectory;  q0: (nv,) the initial joint positions.
    options: the [controller] table (``number``, ``string``, ``get``, ``has``, ``where``);
    truth: (θ*, θ_D*, θ_C*) of the controller's model (its URDF).
    """

    par: object
    robot: object
    models: list
    labels: tuple
    Lambda: np.ndarray
    boxes: dict
    lam: float
    T_min: float
    eps0: float
    dt: float
    trajectory: object
    q0: np.ndarray
    options: object
    truth: tuple = field(default=())


@dataclass(frozen=True)
class Kind:
    """A controller kind: its builder, the [controller] options it reads, whether it needs
    [[models]] tables and whether it runs several of them (``multiple``: else it takes one
    set of estimates, and ``mmac compare`` gives it the first model), whether it reads
    ``bounds.theta_D.physical`` (``physical``: else ``mmac compare`` drops that key for it),
    and one line for docs/config.md."""

    name: str
    build: Callable[[BuildSpec], Controller]
    options: tuple[str, ...] = ()
    needs_models: bool = True
    summary: str = ""
    multiple: bool = False
    physical: bool = False


KINDS: dict[str, Kind] = {}
DEFAULT = "mmac"


def register(name: str, build: Callable[[BuildSpec], Controller], *, options=(), needs_models: bool = True,
             summary: str = "", multiple: bool = False, physical: bool = False) -> None:
    """Make ``name`` a kind that run configurations can select (``multiple``: it runs every
    [[models]] table, not one; ``physical``: it reads ``bounds.theta_D.physical``)."""
    if name in KINDS and KINDS[name].build is not build:
        raise ConfigurationError(f"controller kind {name!r} is registered twice")
    KINDS[name] = Kind(name, build, tuple(options), needs_models, summary, multiple, physical)


def kind(name: str) -> Kind:
    """The registered kind ``name`` (an unknown one is named with the nearest)."""
    known = kinds()
    if name not in known:
        raise ConfigurationError(unknown_name("controller.kind", name, sorted(known)))
    return known[name]


#: The entry-point group of controller kinds from other packages, e.g. in their pyproject.toml
#: ``[project.entry-points."mmac.controllers"] my-law = "my_package.my_law"``.
ENTRY_POINTS = "mmac.controllers"
_plugins = {"loaded": False}


def kinds() -> dict[str, Kind]:
    """Every kind: mmac's own and, loaded at the first call, those of installed packages'
    :data:`ENTRY_POINTS`. A plugin that fails to load is left out with a warning naming
    it and its error (someone else's code must not stop mmac's own kinds)."""
    if not _plugins["loaded"]:
        _plugins["loaded"] = True
        from importlib.metadata import entry_points

        for ep in entry_points(group=ENTRY_POINTS):
            try:
                obj = ep.load()
                if callable(obj):
                    obj()
            except Exception as exc:  # noqa: BLE001 - a third-party plugin's failure, reported, not raised
                warnings.warn(f"controller plugin {ep.name!r} ({ep.value}) was not loaded: {type(exc).__name__}: {exc}",
                              UserWarning, stacklevel=2)
    return KINDS


def _mmac(spec: BuildSpec) -> Controller:
    """The thesis's scheme (Ch. 3, 4): the N models with projection and switching (4.17)."""
    b = spec.boxes
    return AdaptiveController(spec.par, spec.models, Lambda=spec.Lambda, theta_D_bounds=b.get("theta_D"),
                              theta_bounds=b.get("theta"), theta_C_bounds=b.get("theta_C"), lam=spec.lam,
                              theta_D_physical=b.get("theta_D_physical") or False,
                              T_min=spec.T_min, eps0=spec.eps0, dt=spec.dt, trajectory=spec.trajectory,
                              certify=spec.options.get("certify", True))


def _nominal(spec: BuildSpec) -> Controller:
    """The nominal controller (3.5) with the URDF's parameters; Λ1 from the first model's gains
    (or 1)."""
    Lambda1 = spec.models[0].Lambda1 if spec.models else 1.0
    return NominalController(spec.par, Lambda=spec.Lambda, Lambda1=Lambda1, dt=spec.dt, trajectory=spec.trajectory)


register(DEFAULT, _mmac, options=("certify",), multiple=True, physical=True, summary="the thesis's scheme: N adaptive models, projection (3.34)–(3.36), switching (4.17)")
register("nominal", _nominal, needs_models=False, summary="the known-parameter controller (3.5) with the URDF's θ*")

__all__ = ["DEFAULT", "KINDS", "BuildSpec", "Kind", "kind", "register"]
