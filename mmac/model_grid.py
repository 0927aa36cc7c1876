"""Grids of models: initial estimates × adaptation gains (the two-layer scheme of Ch. 5.2).

The thesis's Ch. 4.1 names both the initial estimate θ(0) and the adaptation gain Γ as
what a single model cannot choose well, and Ch. 5.2 proposes a two-layer multiple-model
scheme over both. A grid lists values per quantity; its models are the product of the
lists (the first quantity varying slowest), each labelled with its cell, e.g.
``"theta=true*0.8, Gamma=10"``.

:func:`model_grid` builds one in Python; a run configuration writes it as a ``grid``
table of a ``[[models]]`` table (``[models.grid]``, :mod:`mmac.config`), expanded by
:func:`expand_table`.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import numpy as np

from .config_values import number
from .control.adaptive import AdaptiveModel
from .errors import ConfigurationError, check_vector, is_scalar

#: the quantities a grid may vary, in the order of the product (and of the labels)
ESTIMATE_KEYS = ("theta", "theta_D", "theta_C", "s_hat", "payload")
GAIN_KEYS = ("K0", "Lambda1", "Gamma", "Gamma_D", "Gamma_C")
GRID_KEYS = ESTIMATE_KEYS + GAIN_KEYS
#: at most this many models in one grid (a tick costs about 2 µs a model on the Panda,
#: and the state grows with N: a larger product is a mistake more likely than a design)
MAX_GRID_MODELS = 1024


def format_value(value) -> str:
    """A cell's value as its label shows it: strings as written, numbers with ``g``, lists
    and tables compactly."""
    if isinstance(value, str):
        return value
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, (int, float, np.floating, np.integer)):
        return f"{float(value):g}" if math.isfinite(float(value)) else str(value)
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k}={format_value(v)}" for k, v in value.items()) + "}"
    if isinstance(value, (list, tuple, np.ndarray)):
        return "[" + ", ".join(format_value(v) for v in value) + "]"
    return repr(value)


def cells(axes: dict[str, Sequence]) -> list[tuple[dict, str]]:
    """The product of ``axes`` ({key: list of values}, keys in :data:`GRID_KEYS` order):
    ({key: value}, label) per cell, the first key varying slowest."""
    keys = [k for k in GRID_KEYS if k in axes]
    count = math.prod(len(axes[k]) for k in keys)
    if count > MAX_GRID_MODELS:
        raise ConfigurationError(f"the grid {' × '.join(f'{len(axes[k])} {k}' for k in keys)} has {count} cells, more than "
                                 f"{MAX_GRID_MODELS} models")
    out = []
    for combo in itertools.product(*(axes[k] for k in keys)):
        cell = dict(zip(keys, combo))
        out.append((cell, ", ".join(f"{k}={format_value(v)}" for k, v in cell.items())))
    return out


def expand_table(table: dict, grid: dict, path: str) -> list[tuple[dict, str]]:
    """A ``[[models]]`` table with a ``grid`` (already checked to hold only :data:`GRID_KEYS`)
    as the tables of its cells: (model table, label) each. An estimate or ``s_hat`` or
    ``payload`` of the grid replaces the table's; a gain goes into the table's ``gains``.
    Each value of the grid is a non-empty list of cells."""
    for key, values in grid.items():
        if not isinstance(values, list) or not values:
            raise ConfigurationError(f"{path}.{key}: expected a non-empty list of values, one per grid cell "
                                     f"(e.g. [\"true*0.8\", \"true\", \"true*1.2\"] or [1, 10, 100]), got {values!r}")
        for key2 in ESTIMATE_KEYS:
            if key == key2 and key in table:
                raise ConfigurationError(f"{path}.{key}: {key} is given both in the model table and in its grid")
        if key in GAIN_KEYS and key in table.get("gains", {}):
            raise ConfigurationError(f"{path}.{key}: {key} is given both in the model's gains and in its grid")
    base = {k: v for k, v in table.items() if k != "grid"}
    prefix = base.pop("label", None)
    out = []
    try:
        product = cells(grid)
    except ConfigurationError as exc:
        raise ConfigurationError(f"{path}: {exc}") from None
    for cell, label in product:
        t = dict(base)
        gains = dict(t.get("gains", {})) if isinstance(t.get("gains", {}), dict) else t.get("gains")
        for key, value in cell.items():
            if key in GAIN_KEYS:
                gains[key] = value
            else:
                t[key] = value
        if gains:
            t["gains"] = gains
        t["label"] = label if prefix is None else f"{prefix}: {label}"
        out.append((t, t["label"]))
    return out


class ModelGrid(list):
    """A list of :class:`~mmac.AdaptiveModel` with ``labels`` (one per model, naming its
    cell) and ``cells`` (the {quantity: value} of each)."""

    def __init__(self, models, labels, cells_):
        super().__init__(models)
        self.labels = tuple(labels)
        self.cells = list(cells_)


def _estimate(value, true: np.ndarray, name: str) -> np.ndarray:
    """A number f (f × the URDF's value), "true", "true*f", or a vector."""
    if isinstance(value, str):
        v = value.replace(" ", "")
        if v == "true":
            return true.copy()
        if v.startswith("true*"):
            return true * number(v[5:], name)
        raise ConfigurationError(f"{name}: expected a number (a factor on the true value), \"true\", \"true*f\" or a "
                                 f"vector, got {value!r}")
    if is_scalar(value):
        return float(value) * true
    return check_vector(value, true.size, name)


def model_grid(par, *, base: AdaptiveModel | None = None, theta=None, theta_D=None, theta_C=None, s_hat=None, K0=None,
               Lambda1=None, Gamma=None, Gamma_D=None, Gamma_C=None) -> ModelGrid:
    """The models of a grid over initial estimates and gains (module doc).

    Args:
        par: the parametrization (the "true" estimates are its URDF values).
        base: the values of every quantity not varied (default: the true estimates,
            ŝ(0) = 0 and unit gains).
        theta, theta_D, theta_C: lists of initial estimates: a number f (f × the true
            value), "true", "true*f", or a vector.
        s_hat: a list of ŝ(0) vectors.
        K0, Lambda1, Gamma, Gamma_D, Gamma_C: lists of gains (a number, a diagonal or a matrix).

    Returns a :class:`ModelGrid`: the product of the given lists, ``theta`` varying
    slowest, with ``labels`` such as ``"theta=true*0.8, Gamma=10"``.
    """
    given = {"theta": theta, "theta_D": theta_D, "theta_C": theta_C, "s_hat": s_hat, "K0": K0, "Lambda1": Lambda1,
             "Gamma": Gamma, "Gamma_D": Gamma_D, "Gamma_C": Gamma_C}
    axes = {}
    for key, values in given.items():
        if values is None:
            continue
        if isinstance(values, (str, bytes)) or is_scalar(values) or len(values) == 0:
            raise ConfigurationError(f"{key}: expected a non-empty list of values (one per grid cell), got {values!r}")
        axes[key] = list(values)
    if not axes:
        raise ConfigurationError("model_grid: give at least one list (theta=[...], Gamma=[...], ...)")
    if base is None:
        base = AdaptiveModel(par.theta, par.theta_D, par.theta_C)
    elif not isinstance(base, AdaptiveModel):
        raise ConfigurationError(f"base: expected an AdaptiveModel, got {type(base).__name__}")
    trues = {"theta": par.theta, "theta_D": par.theta_D, "theta_C": par.theta_C}
    for key in trues:  # a factor f is labelled as the config writes it, "true*f"
        if key in axes:
            axes[key] = [f"true*{format_value(v)}" if not isinstance(v, str) and is_scalar(v) else v for v in axes[key]]
    models, labels, cell_list = [], [], []
    for cell, label in cells(axes):
        fields = {k: getattr(base, k) for k in ("theta", "theta_D", "theta_C", "s_hat", *GAIN_KEYS)}
        for key, value in cell.items():
            where = f"{key} = {format_value(value)}"
            if key in trues:
                fields[key] = _estimate(value, trues[key], where)
            elif key == "s_hat":
                fields[key] = check_vector(value, par.nv, where)
            else:
                fields[key] = value
        models.append(AdaptiveModel(**fields))
        labels.append(label)
        cell_list.append(cell)
    return ModelGrid(models, labels, cell_list)


__all__ = ["GRID_KEYS", "MAX_GRID_MODELS", "ModelGrid", "cells", "expand_table", "format_value", "model_grid"]
