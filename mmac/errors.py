"""mmac's exception types.

Every error a user can cause is raised as one of these, with a message that
names what is wrong (file, link, joint, parameter, shape), never as a NaN or a
traceback from deep inside numpy or Pinocchio.
"""

from __future__ import annotations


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


class ShapeError(MmacError, ValueError):
    """An array argument with the wrong shape or non-finite entries."""


class ConfigurationError(MmacError, ValueError):
    """An invalid controller, trajectory or simulation setting."""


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


def check_vector(x, n: int, name: str):
    """Return ``x`` as a float vector of length ``n``, or raise :class:`ShapeError`."""
    import numpy as np

    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ShapeError(f"{name}: expected {n} numbers, got {x!r}") from exc
    if a.shape == () and n == 1:
        a = a.reshape(1)
    if a.shape != (n,):
        raise ShapeError(f"{name}: expected shape ({n},), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ShapeError(f"{name}: contains non-finite entries {a}")
    return a


def check_matrix(x, shape: tuple[int, int], name: str):
    """Return ``x`` as a float matrix of the given shape (a scalar or a vector of the
    diagonal are accepted for square shapes), or raise :class:`ShapeError`."""
    import numpy as np

    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ShapeError(f"{name}: expected a {shape} matrix, got {x!r}") from exc
    if shape[0] == shape[1]:
        if a.ndim == 0:
            a = a * np.eye(shape[0])
        elif a.shape == (shape[0],):
            a = np.diag(a)
    if a.shape != shape:
        raise ShapeError(f"{name}: expected shape {shape} (or a scalar / diagonal), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ShapeError(f"{name}: contains non-finite entries")
    return a
