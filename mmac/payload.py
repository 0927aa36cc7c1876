"""The payload as what is adapted: its 10 inertial parameters at a grasp frame, the arm known.

The thesis motivates its multiple models by an arm that grasps objects of unknown mass,
centre of mass and grip point (Ch. 1, §2.4). A payload rigidly held by link k adds to
that link's 10 parameters π_k (Pinocchio's order: m, m c, the rotational inertia about
the frame's origin), and the sum is linear: the payload's parameters ψ in its own
grasp frame G become, in the link frame, ``T ψ`` with T a fixed 10 × 10 map of the pose
of G in the link (a rigid body's parameters in another frame are linear in them:
m' = m, h' = R h + m p, I'_O = R I_G Rᵀ + S(R h)ᵀ S(p) + S(p)ᵀ S(R h) + m S(p)ᵀ S(p)).
So with every link of the arm known from the URDF,

    π = π_URDF + N_k T ψ,        Y θ + y0 = D v̇ + C v + φ  of the arm carrying ψ,

and θ, θ_D, θ_C are the identifiable combinations of ψ (:func:`payload_parametrization`,
built on :func:`mmac.parametrize` with ``payload=(link, T)``).

Boxes from hypotheses (:func:`payload_box`): a mass range, a COM region and a range of
principal moments give every ψ they allow; their interval hull, shrunk towards the
nominal payload by a factor α, is the ψ box. Its corners must be physical (every
corner's pseudo-inertia J(ψ) = [[½ tr(I) 1 − I, h], [hᵀ, m]] positive semidefinite,
Wensing, Kim & Slotine, RA-L 2018, which forbids negative inertia and broken triangle
inequalities; the set of such ψ is convex, so the whole box is then physical), and its
image θ_D box must pass Assumption 3.1 (:func:`mmac.certify_inertia_box`). Both only
get harder as α grows (the boxes are nested), so the largest α that passes is found by
bisection.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import scipy.stats

from .certificate import InertiaCertificate, certify_inertia_box
from .errors import (
    ConfigurationError,
    check_scalar,
    check_vector,
)
from .parametrization import Parametrization, parametrize
from .robot import PARAMETER_SUFFIXES, Robot

__all__ = ["CertificationStudy", "HullCertificate", "PayloadBox", "certification_study", "hull_box", "hull_certificate",
           "hypotheses_hull", "payload_box", "payload_mass", "payload_parametrization", "pseudo_inertia", "transport_map"]


def _pose(grasp) -> pin.SE3:
    if isinstance(grasp, pin.SE3):
        return grasp
    return pin.SE3(np.eye(3), check_vector(grasp, 3, "grasp (offset of the grasp frame in the link frame)"))


def transport_map(grasp) -> np.ndarray:
    """T (10, 10): a body's parameters ψ in frame G give ``T ψ`` in the link frame.

    ``grasp``: the pose of G in the link frame, a ``pin.SE3`` or an offset (x, y, z).
    The map is linear (module doc); its columns are Pinocchio's ``SE3.act`` on inertias,
    taken as differences about a reference body (exact up to round-off)."""
    M = _pose(grasp)
    ref = np.array([1.0, 0, 0, 0, 1.0, 0, 1.0, 0, 0, 1.0])

    def act(psi):
        return M.act(pin.Inertia.FromDynamicParameters(psi)).toDynamicParameters()

    base = act(ref)
    return np.column_stack([act(ref + e) - base for e in np.eye(10)])


def payload_parametrization(robot: Robot, *, link: str | None = None, grasp=(0.0, 0.0, 0.0), **options) -> Parametrization:
    """θ, θ_D, θ_C of a payload held at ``grasp`` on ``link`` (default: the last link), the
    arm itself known from the URDF: ``mmac.parametrize(robot, known=<every link>,
    payload=(link, transport_map(grasp)))``.

    ψ is named ``payload.m``, ``payload.mx`` … ``payload.Izz`` (in the grasp frame); the
    parametrization's true θ are zero (the URDF carries no payload), and
    ``par.thetas_of(robot.with_payload(...).dynamic_parameters())`` gives a payload's."""
    if not isinstance(robot, Robot):
        raise ConfigurationError(f"robot: expected a mmac Robot, got {type(robot).__name__}")
    link = robot.link_names[-1] if link is None else link
    if link not in robot.link_names:
        raise ConfigurationError(f"link: unknown link {link!r}; links: {', '.join(robot.link_names)}")
    known = options.pop("known", robot.link_names)
    return parametrize(robot, known=known, payload=(link, transport_map(grasp)), **options)


def pseudo_inertia(psi) -> np.ndarray:
    """J (4, 4) of parameters ψ = (m, h, I_O) (Pinocchio's order, I_O about the frame origin):
    [[½ tr(I_O) 1 − I_O, h], [hᵀ, m]]; ψ is physical iff J ⪰ 0 (Wensing, Kim & Slotine, RA-L 2018)."""
    m, hx, hy, hz, ixx, ixy, iyy, ixz, iyz, izz = check_vector(psi, 10, "psi (payload parameters)")
    I = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    J = np.zeros((4, 4))
    J[:3, :3] = 0.5 * np.trace(I) * np.eye(3) - I
    J[:3, 3] = J[3, :3] = hx, hy, hz
    J[3, 3] = m
    return J


def _corners(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    bits = (np.arange(2 ** lo.size)[:, None] >> np.arange(lo.size)[None, :]) & 1
    return np.where(bits == 1, hi, lo)


def _physical(lo, hi, tol=1e-12):
    """(all corners physical, the smallest λ_min of a corner's pseudo-inertia, that corner)."""
    C = _corners(lo, hi)
    lam = np.array([np.linalg.eigvalsh(pseudo_inertia(c))[0] for c in C])
    j = int(np.argmin(lam))
    scale = max(1.0, float(np.abs(C).max()))
    return bool(lam[j] >= -tol * scale), float(lam[j]), C[j]


def _interval_image(A: np.ndarray, lo: np.ndarray, hi: np.ndarray):
    """The smallest box holding {A ψ : lo ≤ ψ ≤ hi} (interval arithmetic, exact per row), each side
    moved out by 1e-12 of its scale: a payload's θ computed from its link parameters (thetas_of)
    carries round-off of that size, and is still inside."""
    a, b = np.minimum(A * lo, A * hi).sum(axis=1), np.maximum(A * lo, A * hi).sum(axis=1)
    pad = 1e-12 * np.maximum(1.0, np.maximum(np.abs(a), np.abs(b)))
    return a - pad, b + pad


def _range(x, name: str) -> tuple[float, float]:
    a = np.atleast_1d(np.asarray(x, float))
    if a.size == 1:
        a = np.array([a[0], a[0]])
    if a.shape != (2,) or not np.all(np.isfinite(a)) or a[0] > a[1]:
        raise ConfigurationError(f"{name}: expected [low, high] with low ≤ high, got {x!r}")
    return float(a[0]), float(a[1])


@dataclass(frozen=True)
class PayloadBox:
    """Result of :func:`payload_box`.

    psi_lower, psi_upper: (10,) the ψ box (grasp frame, Pinocchio's order); psi_nominal: its
    centre payload (mid mass, mid COM, mid moments).  alpha: the widening factor kept (1: the
    interval hull of every hypothesis; below 1 the box leaves some hypotheses out).
    theta_D, theta, theta_C: (lower, upper) images of the ψ box in the parametrization's
    coordinates (interval arithmetic).  certificate: Assumption 3.1 for ``theta_D``.
    corner_margin: the smallest λ_min of a ψ-corner's pseudo-inertia (≥ 0: physical).
    exact_corners: every θ_D-box corner is the image of a ψ-box corner (each ψ entry feeds
    one θ_D entry at most), so the θ_D corners are physical payloads too; otherwise the θ_D
    box also holds points that are images of no ψ in the box (it is certified all the same).
    """

    psi_lower: np.ndarray
    psi_upper: np.ndarray
    psi_nominal: np.ndarray
    alpha: float
    theta_D: tuple
    theta: tuple
    theta_C: tuple
    certificate: InertiaCertificate
    corner_margin: float
    exact_corners: bool

    @property
    def covers_hypotheses(self) -> bool:
        return self.alpha >= 1.0

    def summary(self) -> str:
        return (f"payload box: α = {self.alpha:.4g} of the hypotheses' hull ({'covers every hypothesis' if self.covers_hypotheses else 'does not cover every hypothesis'}); "
                f"ψ corners physical (smallest pseudo-inertia eigenvalue {self.corner_margin:.3g}); θ_D box "
                f"{self.certificate.verdict} (min λ_min(D̂) {self.certificate.min_eigenvalue:.4g})"
                + ("" if self.exact_corners else "; the θ_D box is the interval image (its corners need not be images of ψ corners)"))


def _check_payload_par(par) -> None:
    names = [f"payload.{s}" for s in PARAMETER_SUFFIXES]
    if not isinstance(par, Parametrization) or list(par.free[-10:]) != names:
        raise ConfigurationError("par: expected a payload parametrization (mmac.payload.payload_parametrization)")


def hypotheses_hull(*, mass, com, inertia=0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(lower, upper, nominal) ψ (10,) each: the interval hull of every payload the hypotheses
    allow (a mass range, a COM region, a range of principal moments about the COM along the
    grasp axes; arguments as :func:`payload_box`) and its centre payload."""
    m_lo, m_hi = _range(mass, "mass")
    if m_lo < 0:
        raise ConfigurationError(f"mass: expected ≥ 0, got {m_lo:g}")
    com_arr = np.asarray(com, float)
    c_lo, c_hi = (com_arr, com_arr) if com_arr.shape == (3,) else (check_vector(com_arr[0], 3, "com lower"),
                                                                   check_vector(com_arr[1], 3, "com upper"))
    if com_arr.shape not in ((3,), (2, 3)) or np.any(c_lo > c_hi):
        raise ConfigurationError(f"com: expected (lower, upper) of 3 each with lower ≤ upper, or one point, got {com!r}")
    i_lo, i_hi = _range(inertia, "inertia")
    if i_lo < 0:
        raise ConfigurationError(f"inertia: principal moments must be ≥ 0, got {i_lo:g}")

    def psi(m, c, moments):
        return pin.Inertia(m, np.asarray(c, float), np.diag(moments)).toDynamicParameters()

    # every ψ the hypotheses allow, at the points where its entries (products of m, c, I) are extreme
    axes = [sorted({c_lo[i], c_hi[i], *([0.0] if c_lo[i] < 0 < c_hi[i] else [])}) for i in range(3)]
    P = np.array([psi(m, (x, y, z), (a, b, d)) for m in (m_lo, m_hi) for x in axes[0] for y in axes[1] for z in axes[2]
                  for a in (i_lo, i_hi) for b in (i_lo, i_hi) for d in (i_lo, i_hi)
                  if a <= b + d and b <= a + d and d <= a + b])  # principal moments obey the triangle inequality
    if not P.size:
        raise ConfigurationError("inertia: no principal moments in the range satisfy the triangle inequality")
    nominal = psi(0.5 * (m_lo + m_hi), 0.5 * (c_lo + c_hi), [0.5 * (i_lo + i_hi)] * 3)
    return P.min(axis=0), P.max(axis=0), nominal


def payload_box(par: Parametrization, *, mass, com, inertia=0.0, alpha_max: float = 1.0, iterations: int = 12,
                **certify) -> PayloadBox:
    """The widest box (by a factor α ≤ ``alpha_max`` on the hypotheses' interval hull) whose
    ψ corners are physical and whose θ_D image passes Assumption 3.1.

    Args:
        par: a :func:`payload_parametrization`.
        mass: [low, high] of the payload mass (kg).
        com: (lower, upper) of its centre of mass in the grasp frame, two (3,) vectors (m), or
            one (3,) vector for a known COM.
        inertia: [low, high] of each principal moment about the COM (kg m², axes along the
            grasp frame), or one number.
        alpha_max: the widest factor tried (1: the hull of the hypotheses).
        iterations: bisection steps on α.
        certify: options of :func:`mmac.certify_inertia_box` (default: its defaults, which the
            controller's own check uses too, so that check is then a cache hit).

    Raises:
        ConfigurationError: a malformed range, a parametrization without a payload, or no
            α > 0 that passes (the nominal payload itself fails Assumption 3.1).
    """
    _check_payload_par(par)
    alpha_max = check_scalar(alpha_max, "alpha_max", positive=True)
    lo_h, hi_h, nominal = hypotheses_hull(mass=mass, com=com, inertia=inertia)
    N = par.free_map[:, -10:]
    A_of = {k: par.blocks[k].beta @ N for k in ("inertial", "gravity", "D", "C")}
    A_theta = np.vstack([A_of["inertial"], A_of["gravity"]])

    def box_at(a):
        lo, hi = nominal - a * (nominal - lo_h), nominal + a * (hi_h - nominal)
        return lo, hi

    def passes(a):
        lo, hi = box_at(a)
        ok, lam, _ = _physical(lo, hi)
        if not ok:
            return False, None, lam
        cert = certify_inertia_box(par, *_interval_image(A_of["D"], lo, hi), **certify)
        return cert.passed, cert, lam

    ok, cert, lam = passes(alpha_max)
    a_ok = alpha_max
    if not ok:
        a_lo, a_hi, best = 0.0, alpha_max, None
        for _ in range(int(iterations)):
            mid = 0.5 * (a_lo + a_hi)
            ok, c, lm = passes(mid)
            if ok:
                a_lo, best = mid, (c, lm)
            else:
                a_hi = mid
        if best is None:
            c0 = certify_inertia_box(par, *_interval_image(A_of["D"], nominal, nominal), **certify)
            raise ConfigurationError(
                f"no payload box passes: even α = {a_hi:.3g} of the hypotheses' hull fails (physical corners and "
                f"Assumption 3.1); the nominal payload alone gives min λ_min(D̂) = {c0.min_eigenvalue:.4g}")
        a_ok, (cert, lam) = a_lo, best
    lo, hi = box_at(a_ok)
    exact = bool(np.all((np.abs(A_of["D"]) > 1e-12).sum(axis=0) <= 1))
    return PayloadBox(lo, hi, nominal, float(a_ok), _interval_image(A_of["D"], lo, hi), _interval_image(A_theta, lo, hi),
                      _interval_image(A_of["C"], lo, hi), cert, float(lam), exact)


def payload_mass(par: Parametrization, theta: np.ndarray) -> float | None:
    """The payload mass an estimate θ describes, where one entry of θ is ``payload.m`` alone
    (its gravity or inertial combination is the mass itself); None if the mass is not one of
    θ's identifiable combinations."""
    N = par.free_map[:, -10:]
    A = np.vstack([par.blocks["inertial"].beta @ N, par.blocks["gravity"].beta @ N])
    for j, row in enumerate(A):
        if abs(row[0] - 1.0) < 1e-9 and np.abs(row[1:]).max() < 1e-9:
            return float(theta[..., j]) if np.ndim(theta) == 1 else np.asarray(theta)[..., j]
    return None


def hull_box(estimates: Sequence, *, key: str = "theta_D", relative=0.0, absolute=0.0) -> tuple[np.ndarray, np.ndarray]:
    """The box of TOML's ``hull = "models"``: the smallest box holding the models' initial
    estimates ``key`` (AdaptiveModel objects, or arrays), padded by ``relative`` × its width
    plus ``absolute``."""
    rows = [np.asarray(getattr(e, key) if hasattr(e, key) else e, float) for e in estimates]
    if not rows:
        raise ConfigurationError("estimates: expected at least one")
    E = np.array(rows)
    if E.ndim != 2 or not np.all(np.isfinite(E)):
        raise ConfigurationError(f"estimates: expected equal-length finite vectors, got shape {E.shape}")
    rel, ab = np.broadcast_to(np.asarray(relative, float), E.shape[1:]), np.broadcast_to(np.asarray(absolute, float), E.shape[1:])
    if np.any(rel < 0) or np.any(ab < 0):
        raise ConfigurationError("relative and absolute margins must be ≥ 0")
    lo, hi = E.min(axis=0), E.max(axis=0)
    pad = rel * (hi - lo) + ab
    return lo - pad, hi + pad


@dataclass(frozen=True)
class HullCertificate:
    """Whether the box of payload hypotheses as given (their interval hull, α = 1) can serve
    as the θ_D box: ``corners_physical`` (every ψ corner's pseudo-inertia ⪰ 0; its smallest
    eigenvalue ``corner_margin``) and, if so, Assumption 3.1 for its θ_D image
    (``certificate``, None when the corners already fail). ``certified``: both pass."""

    corners_physical: bool
    corner_margin: float
    certificate: InertiaCertificate | None

    @property
    def certified(self) -> bool:
        return self.corners_physical and self.certificate is not None and self.certificate.passed


def hull_certificate(par: Parametrization, *, mass, com, inertia=0.0, **certify) -> HullCertificate:
    """:class:`HullCertificate` of the hypotheses (arguments as :func:`payload_box`) at α = 1:
    what :func:`payload_box` checks first, without shrinking the box when it fails."""
    _check_payload_par(par)
    lo, hi, _ = hypotheses_hull(mass=mass, com=com, inertia=inertia)
    ok, lam, _ = _physical(lo, hi)
    if not ok:
        return HullCertificate(False, lam, None)
    A_D = par.blocks["D"].beta @ par.free_map[:, -10:]
    return HullCertificate(True, lam, certify_inertia_box(par, *_interval_image(A_D, lo, hi), **certify))


@dataclass(frozen=True)
class CertificationStudy:
    """Result of :func:`certification_study`: ``n`` draws of hypotheses, ``failures`` of them
    whose hull does not certify (``corner_failures`` with a non-physical ψ corner,
    ``certificate_failures`` with physical corners whose θ_D image fails Assumption 3.1),
    ``wilson95`` the Wilson score interval of the failure rate, and ``draws``: per draw its
    hypotheses (mass, com lower/upper, inertia) and :class:`HullCertificate`."""

    n: int
    failures: int
    corner_failures: int
    certificate_failures: int
    wilson95: tuple[float, float]
    draws: tuple

    @property
    def rate(self) -> float:
        return self.failures / self.n if self.n else float("nan")


def _sub_interval(rng, lo: float, hi: float) -> list[float]:
    a, b = sorted(rng.uniform(lo, hi, 2))
    return [float(a), float(b)]


def certification_study(par: Parametrization, *, draws: int, seed: int = 0, mass=(0.0, 5.0), com=0.05,
                        known_com: bool = False, inertia=(0.0, 0.01), **certify) -> CertificationStudy:
    """How often a θ_D box built from payload hypotheses fails to certify, over random hypotheses.

    Each draw takes a mass range, a COM region and a range of principal moments at random
    within the outer ranges: the two ends of each range uniform in ``mass`` (kg) and in
    ``inertia`` (kg m²), and per grasp axis a COM interval with both ends uniform in
    [−com, com] (m); ``known_com``: a COM point, uniform in that cube, instead of a region.
    Its hull (α = 1) is checked as :func:`payload_box` would first check it
    (:func:`hull_certificate`): no simulation. ``certify``: options of
    :func:`mmac.certify_inertia_box`. The failure rate gets the Wilson score interval
    (scipy's ``binomtest(...).proportion_ci(method="wilson")``, as :func:`mmac.sweep_report.wilson_interval`)."""

    _check_payload_par(par)
    draws = check_scalar(draws, "draws", positive=True, integer=True)
    seed = check_scalar(seed, "seed", nonnegative=True, integer=True)
    m_lo, m_hi = _range(mass, "mass")
    i_lo, i_hi = _range(inertia, "inertia")
    c = check_scalar(com, "com (half-width of the outer COM cube, m)", nonnegative=True)
    if m_lo < 0 or i_lo < 0:
        raise ConfigurationError(f"mass and inertia ranges must be ≥ 0, got mass {mass!r}, inertia {inertia!r}")
    rng = np.random.default_rng(seed)
    rows, corner, cert = [], 0, 0
    for _ in range(draws):
        m, moments = _sub_interval(rng, m_lo, m_hi), _sub_interval(rng, i_lo, i_hi)
        if known_com:
            region = rng.uniform(-c, c, 3)
        else:
            ends = np.sort(rng.uniform(-c, c, (3, 2)), axis=1)
            region = np.array([ends[:, 0], ends[:, 1]])
        h = hull_certificate(par, mass=m, com=region, inertia=moments, **certify)
        corner += not h.corners_physical
        cert += h.corners_physical and not h.certified
        rows.append({"mass": m, "com": region.tolist(), "inertia": moments, "result": h})
    n = len(rows)
    ci = scipy.stats.binomtest(corner + cert, n).proportion_ci(method="wilson")
    return CertificationStudy(n, corner + cert, corner, cert, (float(ci.low), float(ci.high)), tuple(rows))
