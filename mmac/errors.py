"""mmac's exception types.

Every error a user can cause is raised as one of these, with a message that
names what is wrong (file, link, joint, parameter or key, and the expected and
actual shape or value), never as a NaN or a traceback from deep inside numpy or
Pinocchio. The hierarchy:

    MmacError                      anything mmac raises on purpose
    ├── URDFError                  a bad robot description (alias RobotDescriptionError)
    ├── UnknownRobotError          a robot name that does not exist (also a KeyError)
    ├── ParametrizationError       a parameter declaration that does not fit the robot
    ├── ConfigurationError         a bad controller, trajectory or simulation setting
    │   ├── ShapeError             an array of the wrong shape or with non-finite entries
    │   └── TimingError            update() called off its fixed rate (a missed tick, time backwards)
    └── SimulationError            a run that could not go on (``partial`` result)
        └── Diverged               a run whose state left the plausible region

``ConfigurationError`` and ``ShapeError`` are also ``ValueError``; catching
:class:`MmacError` catches every one of them.
"""

from __future__ import annotations

import difflib
import math

import numpy as np
from numba import njit


class MmacError(Exception):
    """Base class of every error mmac raises on purpose."""


class URDFError(MmacError):
    """A URDF that cannot be used: malformed, or physically invalid.

    Attributes name where the problem is: ``path`` (the file), and ``link`` or
    ``joint`` when one element is at fault.
    """

    def __init__(self, message: str, *, path=None, link: str | None = None, joint: str | None = None):
        where = []
        if path is not None:
            where.append(f"{path}")
        if link is not None:
            where.append(f"link '{link}'")
        if joint is not None:
            where.append(f"joint '{joint}'")
        prefix = (": ".join(where) + ": ") if where else ""
        super().__init__(prefix + message)
        self.path = path
        self.link = link
        self.joint = joint


class UnknownRobotError(MmacError, KeyError):
    """An example-robot-data name that does not exist."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


class ParametrizationError(MmacError):
    """A parameter declaration under which the regressor identity fails, or that names
    parameters that do not exist."""


class ConfigurationError(MmacError, ValueError):
    """An invalid controller, trajectory or simulation setting."""


class ShapeError(ConfigurationError):
    """An array argument with the wrong shape or non-finite entries."""


class TimingError(ConfigurationError):
    """A real-time loop's call of :meth:`mmac.Controller.update` off its fixed rate: a
    missed tick (unless ``missed_ticks = "advance"``), a time beyond the jitter tolerance,
    a repeated or backward time. A fault of the loop at run time, not of the settings; a
    ConfigurationError still, so code that caught that catches it."""


class SimulationError(MmacError):
    """A simulation that could not go on (e.g. a non-finite state).

    ``partial`` holds the result computed up to the failure; it has been saved
    if the run was given a path.
    """

    def __init__(self, message: str, partial=None):
        super().__init__(message)
        self.partial = partial


class Diverged(SimulationError):
    """A run whose state left the plausible region: non-finite or exploding signals,
    a near-singular D̂_(i), or an implausible plant acceleration.

    ``t`` is the time, ``signal`` the quantity at fault (e.g. ``"q"``, ``"ddq"``,
    ``"D_hat"``), ``model`` the 0-based model index when one model is at fault
    (else None); ``partial`` holds the result up to ``t``.
    """

    def __init__(self, message: str, partial=None, *, t: float | None = None, signal: str | None = None, model: int | None = None):
        super().__init__(message, partial)
        self.t = t
        self.signal = signal
        self.model = model


#: The issue's name for the bad-robot-description class.
RobotDescriptionError = URDFError


def without_path(exc: Exception, path) -> str:
    """``exc``'s message without ``path: `` in front: for an error raised about a file
    (a URDF) that a caller knows is not what is wrong (the config key that changed it is)."""
    text, prefix = str(exc), f"{path}: "
    return text[len(prefix):] if path is not None and text.startswith(prefix) else text


def nearest(name, choices) -> str:
    """`` (did you mean 'x'?)`` for the valid choice closest to ``name``, or ``""``."""
    text, options = str(name), [str(c) for c in choices]
    # a case slip ("PANDA") first, then difflib's nearest, then a choice that is a word of
    # the name ("Case I")
    close = [c for c in options if c.lower() == text.lower()]
    close = close or difflib.get_close_matches(text, options, n=1, cutoff=0.5)
    close = close or [c for c in options if c.lower() in text.lower().replace("_", " ").replace("-", " ").split()]
    return f" (did you mean '{close[0]}'?)" if close else ""


def unknown_name(what: str, name, choices) -> str:
    """Message for a ``name`` that is not one of ``choices``: the valid ones and the nearest."""
    return f"unknown {what} {name!r}{nearest(name, choices)}; valid: {', '.join(map(str, choices))}"


def _describe(x) -> str:
    text = repr(x)
    return text if len(text) <= 80 else text[:77] + "..."


def _as_float_array(x, name: str, expected: str):
    if x is None or isinstance(x, (str, bytes)):
        raise ShapeError(f"{name}: expected {expected}, got {type(x).__name__} {_describe(x)}")
    try:
        return np.asarray(x, dtype=float)
    except (TypeError, ValueError, OverflowError) as exc:
        raise ShapeError(f"{name}: expected {expected}, got {type(x).__name__} {_describe(x)}") from exc


def check_vector(x, n: int, name: str):
    """Return ``x`` as a float vector of length ``n``, or raise :class:`ShapeError`."""
    a = _as_float_array(x, name, f"{n} numbers (shape ({n},))")
    if a.shape == () and n == 1:
        a = a.reshape(1)
    if a.shape != (n,):
        raise ShapeError(f"{name}: expected shape ({n},), got shape {a.shape}")
    bad = np.flatnonzero(~np.isfinite(a))
    if bad.size:
        raise ShapeError(f"{name}: expected finite numbers, got {a[bad[0]]} at index {bad[0]} (of {a})")
    return np.ascontiguousarray(a)  # (the compiled hot path takes contiguous arrays)


@njit(cache=True)
def all_finite(x) -> bool:
    """Whether every entry of the 1-D array x is finite (compiled: a tick calls it)."""
    for v in x:
        if not math.isfinite(v):
            return False
    return True


_FLOAT64 = np.dtype(np.float64)


def fast_vector(x, n: int, name: str):
    """:func:`check_vector` with a cheap path for a finite float array of shape (n,)
    (about 0.35 µs: for public methods that may also be called once per tick)."""
    if type(x) is np.ndarray and x.shape == (n,) and x.dtype is _FLOAT64 and x.flags.c_contiguous and all_finite(x):
        return x
    return check_vector(x, n, name)  # a precise error, or a conversion


def check_matrix(x, shape: tuple[int, int], name: str):
    """Return ``x`` as a float matrix of the given shape (a scalar or a vector of the
    diagonal are accepted for square shapes), or raise :class:`ShapeError`."""
    square = shape[0] == shape[1]
    a = _as_float_array(x, name, f"a {shape} matrix" + (" (or a scalar / diagonal)" if square else ""))
    if square:
        if a.ndim == 0:
            a = a * np.eye(shape[0])
        elif a.shape == (shape[0],):
            a = np.diag(a)
    if a.shape != shape:
        extra = f" (or a scalar, or a diagonal of shape ({shape[0]},))" if square else ""
        raise ShapeError(f"{name}: expected shape {shape}{extra}, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        i, j = np.argwhere(~np.isfinite(a))[0]
        raise ShapeError(f"{name}: expected finite entries, got {a[i, j]} at [{i}, {j}]")
    return np.ascontiguousarray(a)


def is_scalar(x) -> bool:
    """Whether x is a 0-d value (not a sequence); False for a ragged sequence such as
    [[], [1]], on which np.ndim itself raises: the vector check that follows names it."""
    try:
        return np.ndim(x) == 0
    except (TypeError, ValueError):
        return False


def check_scalar(x, name: str, *, positive: bool = False, nonnegative: bool = False, integer: bool = False):
    """Return ``x`` as a finite float (an int if ``integer``), or raise :class:`ConfigurationError`
    naming ``name``, what was expected and what was given."""
    want = "an integer" if integer else "a number"
    if positive:
        want += " > 0"
    elif nonnegative:
        want += " ≥ 0"
    got = f"{type(x).__name__} {_describe(x)}"
    if x is None or isinstance(x, (bool, np.bool_, str, bytes, complex, np.complexfloating)):
        raise ConfigurationError(f"{name}: expected {want}, got {got}")
    try:
        v = float(x) if np.ndim(x) == 0 else None
    except (TypeError, ValueError, OverflowError) as exc:
        raise ConfigurationError(f"{name}: expected {want}, got {got}") from exc
    if v is None:
        raise ConfigurationError(f"{name}: expected {want}, got {got}")
    if not math.isfinite(v):
        raise ConfigurationError(f"{name}: expected {want}, got the non-finite value {v}")
    if (positive and not v > 0) or (nonnegative and not v >= 0) or (integer and v != int(v)):
        raise ConfigurationError(f"{name}: expected {want}, got {_describe(x)}")
    return int(v) if integer else v
