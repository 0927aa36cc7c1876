"""Robot models: loading a URDF into Pinocchio, validating it, and the plant (2.3).

    D(q) q̈ + C(q, q̇) q̇ + φ(q) = u                                   (2.3)

``D`` is Pinocchio's CRBA (lower triangle filled), ``C`` its Christoffel-consistent
Coriolis matrix (eq. 2.4, so Ḋ − 2C is skew-symmetric), ``φ`` its generalized
gravity. Joint coordinates ``q`` are always in R^nv (one angle or length per joint);
continuous joints, which Pinocchio stores as (cos, sin), are converted by
:meth:`Robot.configuration`.

Naming: arguments are ordered ``(q, dq, ...)``; Pinocchio's ``nv``, ``tau`` are kept.
"""

from __future__ import annotations

import errno
import importlib.metadata
import importlib.resources
import os
import stat
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from .errors import (
    ConfigurationError,
    MmacError,
    ShapeError,
    UnknownRobotError,
    URDFError,
    check_matrix,
    check_scalar,
    check_vector,
    fast_vector,
    nearest,
    unknown_name,
)
from .validation import (
    INERTIA_ROUNDOFF,
    MAX_JOINTS,
    check_inertia_tensor,
    inertia_scale,
    links_without_inertial,
    named_urdf_xml,
    unlimited_joints,
    validate_urdf,
)

#: Pinocchio's order of the 10 dynamic parameters of one body (first moments and
#: inertia about the joint frame origin): π_j = [m, m c_x, m c_y, m c_z, I_xx, I_xy,
#: I_yy, I_xz, I_yz, I_zz].
PARAMETER_SUFFIXES = ("m", "mx", "my", "mz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")

#: Fixed-base arms of example-robot-data, by name (paths under its ``robots/``).
EXAMPLE_ROBOTS = {
    "panda": "panda_description/urdf/panda.urdf",
    "ur3": "ur_description/urdf/ur3_robot.urdf",
    "ur5": "ur_description/urdf/ur5_robot.urdf",
    "ur10": "ur_description/urdf/ur10_robot.urdf",
    "ur3_limited": "ur_description/urdf/ur3_joint_limited_robot.urdf",
    "ur5_limited": "ur_description/urdf/ur5_joint_limited_robot.urdf",
    "ur10_limited": "ur_description/urdf/ur10_joint_limited_robot.urdf",
    "xarm7": "xarm_description/urdf/xarm7.urdf",
    "z1": "z1_description/urdf/z1.urdf",
    "kinova": "kinova_description/robots/kinova.urdf",
    "so100": "so_arm_description/urdf/so100.urdf",
    "so101": "so_arm_description/urdf/so101.urdf",
    "double_pendulum": "double_pendulum_description/urdf/double_pendulum.urdf",
    "double_pendulum_continuous": "double_pendulum_description/urdf/double_pendulum_continuous.urdf",
    "asr_twodof": "asr_twodof_description/urdf/TwoDofs.urdf",
    "finger_edu": "finger_edu_description/robots/finger_edu.urdf",
}

#: Robots shipped with mmac (in ``robots/``).
BUNDLED_ROBOTS = {"thesis_2link": "thesis_2link.urdf"}

_REVOLUTE = {"JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned"}
_CONTINUOUS = {"JointModelRUBX", "JointModelRUBY", "JointModelRUBZ", "JointModelRevoluteUnboundedUnaligned"}
_PRISMATIC = {"JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned"}


def example_robot_data_dir() -> Path:
    """The ``share/example-robot-data`` folder of the installed example-robot-data."""
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError as exc:  # pragma: no cover - a dependency
        raise MmacError("example-robot-data is not installed (pip install example-robot-data)") from exc
    root = Path(dist.locate_file("cmeel.prefix/share/example-robot-data"))
    if not (root / "robots").is_dir():  # pragma: no cover
        raise MmacError(f"example-robot-data is installed but has no robots/ folder under {root}")
    return root


def bundled_robot_path(name: str) -> Path:
    """Path of a URDF shipped in mmac's ``robots/`` folder."""
    try:  # installed: robots/ is the package data mmac.robots (a namespace package)
        return Path(str(importlib.resources.files("mmac.robots").joinpath(BUNDLED_ROBOTS[name])))
    except ModuleNotFoundError:  # a source checkout without install
        return Path(__file__).resolve().parent.parent / "robots" / BUNDLED_ROBOTS[name]


def available_robots() -> list[str]:
    """Every name :func:`load_robot` accepts."""
    return sorted(BUNDLED_ROBOTS) + sorted(EXAMPLE_ROBOTS)


def _resolve(source) -> tuple[Path, list[str]]:
    """(URDF path, package dirs for meshes) of a path or a robot name."""
    if not isinstance(source, (str, os.PathLike)):
        raise ConfigurationError(
            f"source: expected a URDF path or a robot name (str), got {type(source).__name__} {source!r}"
        )
    text = str(source)
    if "\0" in text:
        raise ConfigurationError(
            f"source: the URDF path {text[:80]!r} contains a NUL byte (at index {text.index(chr(0))}): no file can have that name"
        )
    if isinstance(source, os.PathLike) or text.endswith((".urdf", ".xml")) or "/" in text or "\\" in text:
        path = Path(source).expanduser()
        _check_regular_file(path, text)
        # package://PKG/... meshes: PKG may sit beside the URDF or in any folder above it
        # (e.g. share/example-robot-data/robots/panda_description/urdf/panda.urdf)
        return path, list(dict.fromkeys(str(p) for p in [path.parent, *path.resolve().parents[:5]]))
    if text in BUNDLED_ROBOTS:
        path = bundled_robot_path(text)
        return path, [str(path.parent)]
    if text in EXAMPLE_ROBOTS:
        root = example_robot_data_dir()
        return root / "robots" / EXAMPLE_ROBOTS[text], [str(root.parent)]
    names = available_robots()
    raise UnknownRobotError(
        f"unknown robot '{text}'{nearest(text, names)}: give a URDF path or one of {', '.join(names)}"
    )


#: What a path that exists but is not a regular file is, by its stat mode.
_FILE_KINDS = (
    (stat.S_ISDIR, "a directory"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISFIFO, "a FIFO (named pipe)"),
    (stat.S_ISSOCK, "a socket"),
)


def _check_regular_file(path: Path, text: str) -> None:
    """Raise unless ``path`` is a regular file (through symlinks), saying what it is
    instead: missing, a dangling symlink, a symlink loop, a device, a FIFO, a directory,
    a path too long for the system, or one that runs through a file."""
    try:
        mode = os.stat(path).st_mode
    except OSError as exc:
        if exc.errno == errno.ENAMETOOLONG:
            raise ConfigurationError(
                f"source: the URDF path is {len(text)} characters long, longer than the system allows "
                f"(a name at most {_limit('PC_NAME_MAX', 255)}, a path {_limit('PC_PATH_MAX', 4096)}): {text[:60]}…"
            ) from exc
        if exc.errno == errno.ELOOP:
            raise URDFError("is a symlink loop (the links point at each other), not a URDF file", path=path) from exc
        if exc.errno == errno.ENOTDIR:
            raise URDFError("no such URDF file: a folder of that path is a file", path=path) from exc
        if exc.errno == errno.EACCES:
            raise URDFError("cannot read the URDF file: permission denied on a folder of its path", path=path) from exc
        if exc.errno == errno.ENOENT and os.path.islink(path):
            raise URDFError(f"is a dangling symlink (to {os.readlink(path)}), not a URDF file", path=path) from exc
        if exc.errno == errno.ENOENT:
            raise URDFError("no such URDF file", path=path) from exc
        raise URDFError(f"cannot open the URDF file ({exc.strerror or exc})", path=path) from exc
    if not stat.S_ISREG(mode):
        kind = next((name for test, name in _FILE_KINDS if test(mode)), "not a regular file")
        raise URDFError(f"is {kind}, not a URDF file", path=path)


def _limit(name: str, default: int) -> int:
    try:
        return int(os.pathconf("/", name))
    except (OSError, ValueError):  # pragma: no cover - every POSIX system has both
        return default


#: Pinocchio's default position limit (a joint without limits) and above: no limit.
_BIG = float(np.finfo(float).max)
#: Half the range in which a prismatic joint without limits is sampled where any generic
#: configuration will do (:meth:`Robot.sampling_bounds`), m.
GENERIC_PRISMATIC_RANGE = 1.0


@dataclass(frozen=True)
class JointInfo:
    """One moving joint of the reduced model: its name, Pinocchio kind, the child link
    whose (merged) body it moves, and its coordinate range (in R^nv units): the URDF's
    limits, (−inf, inf) for a revolute or prismatic joint without limits, one turn
    [−π, π] for a continuous joint (its angle is periodic)."""

    name: str
    kind: str  # "revolute" | "continuous" | "prismatic"
    link: str
    lower: float
    upper: float


class Robot:
    """A fixed-base arm: an immutable Pinocchio model plus scratch data.

    Attributes:
        name: the robot's name (URDF ``<robot name>``; the file's stem if it has none).
        urdf_path: where it was loaded from (None for a model built in memory).
        locked_joints: the joints locked at neutral when it was loaded.
        model: the ``pin.Model`` (after locking joints).
        data: Pinocchio scratch data for ``model``.
        nv: number of joint coordinates (size of q, q̇, u).
        joints: one :class:`JointInfo` per coordinate.
    """

    def __init__(self, model: pin.Model, *, name: str | None = None, urdf_path=None, package_dirs=(), locked_joints=()):
        if not isinstance(model, pin.Model):
            raise ConfigurationError(f"model: expected a pinocchio.Model (or use mmac.load_robot), got {type(model).__name__}")
        if model.nv > MAX_JOINTS:
            raise ConfigurationError(
                f"model: {model.nv} joint coordinates, mmac handles at most {MAX_JOINTS} (its dynamics data and the "
                "controller's parametrization grow as nv³; see mmac.validation.MAX_JOINTS)"
            )
        self.model = model
        self.locked_joints = tuple(locked_joints)
        self.data = model.createData()
        self.name = name or model.name
        self.urdf_path = None if urdf_path is None else Path(urdf_path)
        self.package_dirs = list(package_dirs)
        self.nv = int(model.nv)
        self.joints = self._joint_table()
        # continuous joints are stored as (cos, sin): index maps R^nv -> R^nq
        lin_v, lin_q, unb_v, unb_q = [], [], [], []
        for j in range(1, model.njoints):
            iq, iv = model.idx_qs[j], model.idx_vs[j]
            if model.nqs[j] == 2:
                unb_v.append(iv)
                unb_q.append(iq)
            else:
                lin_v.append(iv)
                lin_q.append(iq)
        self._lin_v, self._lin_q = np.array(lin_v, int), np.array(lin_q, int)
        self._unb_v, self._unb_q = np.array(unb_v, int), np.array(unb_q, int)
        self._identity_config = model.nq == model.nv

    # ------------------------------------------------------------------ structure
    def _joint_table(self) -> tuple[JointInfo, ...]:
        model = self.model
        out = []
        for j in range(1, model.njoints):
            jm = model.joints[j]
            short = jm.shortname()
            if short in _REVOLUTE:
                kind = "revolute"
            elif short in _CONTINUOUS:
                kind = "continuous"
            elif short in _PRISMATIC:
                kind = "prismatic"
            else:
                raise URDFError(
                    f"joint type {short} is not supported (fixed-base arms with revolute, continuous "
                    "and prismatic joints only)",
                    path=getattr(self, "urdf_path", None),
                    joint=model.names[j],
                )
            link = next(
                (f.name for f in model.frames if f.parentJoint == j and f.type == pin.FrameType.BODY),
                model.names[j],
            )
            if kind == "continuous":
                lo, hi = -np.pi, np.pi
            else:
                iq = model.idx_qs[j]
                lo, hi = float(model.lowerPositionLimit[iq]), float(model.upperPositionLimit[iq])
                # no limit: ±inf, or Pinocchio's default ±DBL_MAX (a model built in memory)
                lo = lo if lo > -_BIG else -np.inf
                hi = hi if hi < _BIG else np.inf
                if lo >= hi:  # lower = upper in the URDF
                    lo, hi = (-np.pi, np.pi) if kind == "revolute" else (-1.0, 1.0)
            out.append(JointInfo(model.names[j], kind, link, lo, hi))
        return tuple(out)

    @property
    def joint_names(self) -> list[str]:
        return [j.name for j in self.joints]

    @property
    def link_names(self) -> list[str]:
        """The body moved by each joint (child link; fixed children are merged into it)."""
        return [j.link for j in self.joints]

    @property
    def lower(self) -> np.ndarray:
        return np.array([j.lower for j in self.joints])

    @property
    def upper(self) -> np.ndarray:
        return np.array([j.upper for j in self.joints])

    @property
    def parameter_names(self) -> list[str]:
        """Names of the link parameters π (10 per body, Pinocchio's order), e.g. ``link2.mx``."""
        return [f"{link}.{s}" for link in self.link_names for s in PARAMETER_SUFFIXES]

    def dynamic_parameters(self) -> np.ndarray:
        """π: the stacked ``toDynamicParameters()`` of every body, shape (10 nv,)."""
        return np.concatenate([self.model.inertias[j].toDynamicParameters() for j in range(1, self.model.njoints)])

    # ------------------------------------------------------------------ variants
    def with_parameters(self, pi) -> Robot:
        """A copy of this robot whose bodies carry the link parameters ``pi`` (10 nv,).

        Used for plants that differ from the controller's model (an added payload,
        a wrong URDF). The parameters must describe physical bodies.
        """
        pi = check_vector(pi, 10 * self.nv, "pi (link parameters)")
        model = self.model.copy()
        atol = self.inertia_roundoff()
        for k, j in enumerate(range(1, model.njoints)):
            p = pi[10 * k : 10 * k + 10]
            _check_body(p, self.link_names[k], self.urdf_path, atol)
            # a massless body (no <inertial>): FromDynamicParameters would divide 0 by 0
            model.inertias[j] = pin.Inertia.FromDynamicParameters(p) if p[0] else pin.Inertia.Zero()
        robot = Robot(model, name=self.name, urdf_path=self.urdf_path, package_dirs=self.package_dirs, locked_joints=self.locked_joints)
        _check_mass_matrix(robot, self.urdf_path)
        return robot

    def with_payload(self, mass: float, com=(0.0, 0.0, 0.0), inertia=None, *, link: str | None = None) -> Robot:
        """A copy with a rigid payload added to a body (default: the last one).

        ``com`` is the payload's centre of mass in that body's joint frame, ``inertia`` its
        3×3 tensor about its centre of mass (default: a point mass).
        """
        link = self.link_names[-1] if link is None else link
        if link not in self.link_names:
            raise URDFError(unknown_name("moving link", link, self.link_names), link=link)
        try:
            mass = check_scalar(mass, "payload mass", nonnegative=True)
        except ConfigurationError as exc:
            raise URDFError(str(exc), link=link) from exc
        if mass == 0:
            return self.with_parameters(self.dynamic_parameters())
        com = check_vector(com, 3, "payload com")
        inertia = np.zeros((3, 3)) if inertia is None else check_matrix(inertia, (3, 3), "payload inertia")
        check_inertia_tensor(inertia, link, self.urdf_path, definite=False, atol=self.inertia_roundoff())
        k = self.link_names.index(link)
        pi = self.dynamic_parameters()
        pi[10 * k : 10 * k + 10] += pin.Inertia(float(mass), com, inertia).toDynamicParameters()
        return self.with_parameters(pi)

    def inertia_roundoff(self) -> float:
        """The round-off the inertia checks allow on this robot: :data:`~mmac.validation.INERTIA_ROUNDOFF`
        times its inertia scale (:func:`~mmac.validation.inertia_scale` of its bodies)."""
        return INERTIA_ROUNDOFF * inertia_scale(np.asarray(I.inertia) for I in list(self.model.inertias)[1:])

    # ------------------------------------------------------------------ dynamics
    def configuration(self, q) -> np.ndarray:
        """Pinocchio configuration (size nq) of joint coordinates ``q`` (size nv)."""
        # an nq-sized Pinocchio q would otherwise pass silently
        q = fast_vector(q, self.nv, "q (one coordinate per joint)")
        if self._identity_config:
            return q
        out = np.empty(self.model.nq)
        out[self._lin_q] = q[self._lin_v]
        out[self._unb_q] = np.cos(q[self._unb_v])
        out[self._unb_q + 1] = np.sin(q[self._unb_v])
        return out

    def mass_matrix(self, q) -> np.ndarray:
        """D(q) of (2.3): CRBA with the lower triangle filled."""
        return _upper_filled(pin.crba(self.model, self.data, self.configuration(q)))

    def mass_matrices(self, Q) -> np.ndarray:
        """D(q) of (2.3) at every row of Q (T, nv): (T, nv, nv), one CRBA per row and the
        lower triangles filled at once (for a whole trajectory)."""
        Q = np.asarray(Q, dtype=float) if not isinstance(Q, np.ndarray) or Q.dtype != np.float64 else Q
        if Q.ndim != 2 or Q.shape[1] != self.nv:
            raise ShapeError(f"Q: expected shape (T, {self.nv}) (one configuration per row), got shape {Q.shape}")
        if not np.all(np.isfinite(Q)):
            raise ShapeError(f"Q: expected finite joint coordinates, got a non-finite entry in row {int(np.argwhere(~np.isfinite(Q))[0, 0])}")
        out = np.empty((len(Q), self.nv, self.nv))
        model, data, plain = self.model, self.data, self.model.nq == self.nv
        for k, q in enumerate(Q):
            out[k] = pin.crba(model, data, q if plain else self.configuration(q))
        return _upper_filled(out)

    def coriolis(self, q, dq) -> np.ndarray:
        """C(q, q̇) of (2.3), the Christoffel factorization (2.4)."""
        qp, dq = self.configuration(q), fast_vector(dq, self.nv, "dq")
        return pin.computeCoriolisMatrix(self.model, self.data, qp, dq).copy()

    def gravity(self, q) -> np.ndarray:
        """φ(q) of (2.3)."""
        return pin.computeGeneralizedGravity(self.model, self.data, self.configuration(q)).copy()

    def inverse_dynamics(self, q, dq, ddq) -> np.ndarray:
        """D q̈ + C q̇ + φ (RNEA)."""
        qp, dq, ddq = self.configuration(q), fast_vector(dq, self.nv, "dq"), fast_vector(ddq, self.nv, "ddq")
        return pin.rnea(self.model, self.data, qp, dq, ddq).copy()

    def forward_dynamics(self, q, dq, tau) -> np.ndarray:
        """q̈ = D⁻¹ (u − C q̇ − φ) (ABA). Finite inputs so large that q̈ overflows raise
        :class:`ConfigurationError` (never a NaN)."""
        qp, dq, tau = self.configuration(q), fast_vector(dq, self.nv, "dq"), fast_vector(tau, self.nv, "tau")
        with np.errstate(over="ignore", invalid="ignore"):
            ddq = pin.aba(self.model, self.data, qp, dq, tau).copy()
            finite = np.isfinite(ddq.dot(ddq))
        if not finite:
            raise ConfigurationError(
                f"forward_dynamics of {self.name!r}: the acceleration is not finite (q̈ = {ddq}) for |q̇| = "
                f"{np.abs(dq).max():.3g}, |tau| = {np.abs(tau).max():.3g}: the inputs are beyond what double precision holds"
            )
        return ddq

    def kinetic_energy(self, q, dq) -> float:
        dq = fast_vector(dq, self.nv, "dq")
        return 0.5 * float(dq @ self.mass_matrix(q) @ dq)

    def potential_energy(self, q) -> float:
        return float(pin.computePotentialEnergy(self.model, self.data, self.configuration(q)))

    def sampling_bounds(self, *, required_by: str | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) to sample joint coordinates in: the joint ranges where finite.

        Where a limit is infinite (a joint without limits): one turn for a revolute joint
        ([−π, π], or 2π from its finite limit), which holds every configuration since the
        dynamics are 2π-periodic in its angle. A prismatic joint has no such range: with
        ``required_by`` (what samples, for the message) a :class:`URDFError` naming the
        joint; without, ±:data:`GENERIC_PRISMATIC_RANGE` (from its finite limit if it has
        one), enough where any generic configuration will do (the load's mass-matrix
        check, the numerical identification)."""
        lo, hi = self.lower.copy(), self.upper.copy()
        for k, joint in enumerate(self.joints):
            if np.isfinite(lo[k]) and np.isfinite(hi[k]):
                continue
            if joint.kind == "prismatic" and required_by is not None:
                raise URDFError(
                    f"{required_by} samples q over the joint ranges, and this prismatic joint has no limits "
                    f"(range [{lo[k]:g}, {hi[k]:g}]): give it <limit lower=... upper=...> in the URDF",
                    path=self.urdf_path,
                    joint=joint.name,
                )
            width = 2 * np.pi if joint.kind != "prismatic" else 2 * GENERIC_PRISMATIC_RANGE
            if np.isfinite(lo[k]):
                hi[k] = lo[k] + width
            elif np.isfinite(hi[k]):
                lo[k] = hi[k] - width
            else:
                lo[k], hi[k] = -width / 2, width / 2
        return lo, hi

    def random_configuration(self, rng: np.random.Generator) -> np.ndarray:
        """Uniform joint coordinates within the joint ranges (:meth:`sampling_bounds` for
        joints without limits)."""
        if not isinstance(rng, np.random.Generator):
            raise ConfigurationError(f"rng: expected a numpy.random.Generator (np.random.default_rng(seed)), got {type(rng).__name__}")
        return rng.uniform(*self.sampling_bounds())

    def __repr__(self) -> str:
        return f"Robot({self.name!r}, nv={self.nv}, joints={self.joint_names})"


def _check_body(p: np.ndarray, link: str, path, atol: float = 0.0) -> None:
    """Physical checks of one body's dynamic parameters (about the joint origin), to
    within the robot's round-off ``atol`` plus that of the recovery I_c = I_o − m S(c)ᵀS(c)
    (:data:`~mmac.validation.INERTIA_ROUNDOFF` times m |c|²)."""
    m = p[0]
    if not np.all(np.isfinite(p)):
        raise URDFError("non-finite inertial parameters", path=path, link=link)
    if m == 0 and not np.any(p):  # a massless body: the mass matrix decides (_check_mass_matrix)
        return
    if m <= 0:
        raise URDFError(f"moving body has non-positive mass {m}", path=path, link=link)
    c = p[1:4] / m
    I_o = np.array([[p[4], p[5], p[7]], [p[5], p[6], p[8]], [p[7], p[8], p[9]]])
    S = np.array([[0, -c[2], c[1]], [c[2], 0, -c[0]], [-c[1], c[0], 0]])
    I_c = I_o - m * S.T @ S
    check_inertia_tensor(I_c, link, path, atol=atol + INERTIA_ROUNDOFF * m * float(c @ c))


def _upper_filled(A: np.ndarray) -> np.ndarray:
    """CRBA's upper triangle(s) with the lower filled by symmetry, for (nv, nv) or (T, nv, nv)."""
    return np.triu(A) + np.swapaxes(np.triu(A, 1), -1, -2)


def _check_inertia(inertia: pin.Inertia, link: str, path, atol: float = 0.0) -> None:
    """Physical checks of one loaded body (merged bodies included), from Pinocchio's own
    mass, centre of mass and inertia about the centre of mass: no cancellation, unlike
    recovering the latter from the parameters about the joint (:func:`_check_body`)."""
    m, c, I_c = float(inertia.mass), np.asarray(inertia.lever), np.asarray(inertia.inertia)
    if not (np.isfinite(m) and np.all(np.isfinite(c)) and np.all(np.isfinite(I_c))):
        raise URDFError("non-finite inertial parameters", path=path, link=link)
    if m == 0 and not np.any(I_c):  # a massless body (no <inertial>): the mass matrix decides
        return
    if m <= 0:
        raise URDFError(f"moving body has non-positive mass {m}", path=path, link=link)
    check_inertia_tensor(I_c, link, path, atol=atol)


def _iterable(x, name: str):
    try:
        return list(x)
    except TypeError as exc:
        raise ConfigurationError(f"{name}: expected a sequence, got {type(x).__name__} {x!r}") from exc


def load_robot(source, *, locked_joints=()) -> Robot:
    """Load a fixed-base arm from a URDF path or a robot name, validated.

    Args:
        source: a URDF file path, ``"thesis_2link"`` (shipped with mmac), or an
            example-robot-data name such as ``"panda"``, ``"ur5"`` (see
            :func:`available_robots`).
        locked_joints: names of joints held at their neutral position and removed
            from the model (their child bodies merge into the parent), e.g. Panda's
            ``("panda_finger_joint1", "panda_finger_joint2")``.

    Raises:
        URDFError: the file is missing or not a regular file (a directory, a device, a
            FIFO, a symlink loop: the message says which), malformed, physically invalid
            (a singular mass matrix names the joint whose direction carries no inertia
            and the links without ``<inertial>``), or too large (more than
            :data:`mmac.validation.MAX_JOINTS` moving joints); the message names the
            file and the link or joint at fault.
        ConfigurationError: the path cannot name a file (a NUL byte, longer than the
            system allows).
        UnknownRobotError: ``source`` is neither a file nor a known name.
    """
    path, package_dirs = _resolve(source)
    if isinstance(locked_joints, (str, bytes)) or not all(isinstance(j, str) for j in _iterable(locked_joints, "locked_joints")):
        raise ConfigurationError(
            f"locked_joints: expected a sequence of joint names, e.g. ('joint7',), got {locked_joints!r}"
        )
    locked = tuple(locked_joints)
    twice = sorted({j for j in locked if locked.count(j) > 1})
    if twice:
        raise ConfigurationError(f"locked_joints: joint '{twice[0]}' is listed more than once in {list(locked)}")
    validate_urdf(path, locked_joints=locked)
    try:
        named = named_urdf_xml(path)
        full = pin.buildModelFromUrdf(str(path)) if named is None else pin.buildModelFromXML(named)
    except Exception as exc:  # Pinocchio's parser error, after ours passed
        raise URDFError(f"Pinocchio could not build the model: {exc}", path=path) from exc
    unlimited = [full.getJointId(name) for name in unlimited_joints(path) if full.existJointName(name)]
    if unlimited:  # urdfdom read the missing lower/upper as [0, 0]
        lower, upper = full.lowerPositionLimit.copy(), full.upperPositionLimit.copy()
        for j in unlimited:
            lower[full.idx_qs[j]], upper[full.idx_qs[j]] = -np.inf, np.inf
        full.lowerPositionLimit, full.upperPositionLimit = lower, upper
    if locked:
        ids = []
        for name in locked:
            if not full.existJointName(name):
                movable = [full.names[j] for j in range(1, full.njoints)]
                raise URDFError(
                    f"cannot lock unknown joint '{name}'{nearest(name, movable)}; moving joints are {movable}",
                    path=path,
                    joint=name,
                )
            ids.append(full.getJointId(name))
        model = pin.buildReducedModel(full, ids, pin.neutral(full))
    else:
        model = full
    if model.nv == 0:
        raise URDFError("the arm has no moving joint left", path=path)
    robot = Robot(model, name=model.name, urdf_path=path, package_dirs=package_dirs, locked_joints=locked)
    atol = robot.inertia_roundoff()
    for link, inertia in zip(robot.link_names, list(model.inertias)[1:]):
        _check_inertia(inertia, link, path, atol)
    _check_mass_matrix(robot, path)
    return robot


def _check_mass_matrix(robot: Robot, path, *, max_condition: float = 1e12) -> None:
    """D(q) finite and well conditioned, and the forward dynamics finite, at a few
    configurations. This decides whether massless links are harmless, as the physics
    does: a link without ``<inertial>`` is fine when the bodies it carries give its joint
    inertia (a SCARA's massless middle link), and not when some joint direction moves
    nothing (:func:`_singular` names it). It is also the last guard that the model
    Pinocchio built is what the checks above validated (parsers disagree on odd files)
    and that its scales are usable (a 1e-300 kg body on a prismatic joint is "positive"
    and still gives NaN accelerations)."""
    rng = np.random.default_rng(0)
    ones = np.ones(robot.nv)
    for q in (np.zeros(robot.nv), robot.random_configuration(rng), robot.random_configuration(rng)):
        D = robot.mass_matrix(q)
        if not np.all(np.isfinite(D)):
            raise URDFError(f"the mass matrix D(q) is not finite at q = {q} (masses or lengths too large?)", path=path)
        lam, vec = np.linalg.eigh(D)
        if not lam[0] > lam[-1] / max_condition:
            _singular(robot, path, q, lam, vec[:, 0], max_condition)
        for dq, tau in ((0 * ones, 0 * ones), (ones, ones)):
            if not np.all(np.isfinite(robot.forward_dynamics(q, dq, tau))):
                raise URDFError(
                    f"the forward dynamics is not finite at q = {q}, dq = {dq}, tau = {tau} (masses or inertias "
                    "too large or too small?)",
                    path=path,
                )


def _singular(robot: Robot, path, q, lam, null, max_condition: float) -> None:
    """Raise the URDFError of a singular D(q): the joint whose direction carries no inertia
    (the largest entry of D's null direction ``null``), the links it moves, and which of
    them have no ``<inertial>`` tag (they carry no mass)."""
    model = robot.model
    without, weightless = links_without_inertial(path) if path is not None else (set(), set())

    def moved(k: int) -> tuple[list[int], list[str], str]:
        """(joints, links, note on the links without <inertial> or with zero mass) that
        coordinate k moves."""
        subtree = list(model.subtrees[k + 1])  # every joint is one coordinate: joint k + 1 is coordinate k
        bodies = [f.name for f in model.frames if f.type == pin.FrameType.BODY and f.parentJoint in subtree]
        notes = []
        for missing, what in (([b for b in bodies if b in without], "no <inertial> tag"),
                              ([b for b in bodies if b in weightless], "zero mass")):
            names = ", ".join(f"'{b}'" for b in missing)
            if missing:
                notes.append((f"link {names} has " if len(missing) == 1 else f"links {names} have ") + what)
        return subtree, bodies, ", ".join(notes)

    for k, joint in enumerate(robot.joints):  # a joint that moves no mass at all: the plainest reason
        subtree, bodies, note = moved(k)
        if sum(float(model.inertias[j].mass) for j in subtree) == 0:
            raise URDFError(
                f"moving link is massless: nothing that joint '{joint.name}' moves has mass ({note or 'every mass is zero'}), "
                "so its direction carries no inertia and the mass matrix D(q) is singular; give one of them an <inertial>",
                path=path,
                link=joint.link,
                joint=joint.name,
            )
    k = int(np.argmax(np.abs(null)))
    joint = robot.joints[k]
    _, bodies, note = moved(k)
    also = [robot.joint_names[i] for i in np.flatnonzero(np.abs(null) > 0.1) if i != k]
    combined = f" (with joint{'s' if len(also) > 1 else ''} {', '.join(repr(j) for j in also)})" if also else ""
    hint = f"; {note}" if note else ""
    direction = ", ".join(f"{name} {x:+.3f}" for name, x in zip(robot.joint_names, null * np.sign(null[k])) if abs(x) > 5e-4)
    raise URDFError(
        f"the mass matrix D(q) is singular at q = {q} (eigenvalues {lam[0]:.3g} … {lam[-1]:.3g}, expected a "
        f"condition number below {max_condition:.0e}): the direction of this joint{combined} carries (almost) no "
        f"inertia: D(q) v ≈ 0 for v = ({direction}){hint}; check its axis and the masses and inertias of the links "
        f"it moves ({', '.join(repr(b) for b in bodies)})",
        path=path,
        joint=joint.name,
    )
