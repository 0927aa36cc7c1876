"""The entries of θ, θ_D, θ_C as a user reads them: index, symbol, block, unit, combination.

:meth:`mmac.parametrization.Parametrization.describe` prints them and the figures
(:mod:`mmac.plots`) label their legends and axes with them. Each entry of a block is a
linear combination ``beta[k] · π`` of the link parameters π (``m``, ``mx``… ``Izz`` per
link, :attr:`mmac.robot.Robot.parameter_names`); its unit follows from that
combination (kg, kg·m, kg·m², times g: N, N·m), "SI" where the numbers alone do not
carry it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["ParameterRow", "parameter_rows"]

_SUFFIX_UNIT = {"m": "kg", "mx": "kg·m", "my": "kg·m", "mz": "kg·m",
                **{s: "kg·m²" for s in ("Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")}}
_TIMES_G = {"kg": "N", "kg·m": "N·m", "kg·m²": "N·m²"}  # × g (m/s²)
_BLOCK_OF = {"theta_D": "θ_D", "theta_C": "θ_C"}


@dataclass(frozen=True)
class ParameterRow:
    """One entry of θ, θ_D or θ_C as :meth:`Parametrization.describe` lists it.

    vector: "theta", "theta_D" or "theta_C";  index: its 0-based index in that vector;
    symbol: the figures' symbol (θ1, θ_D2, θ_C);  block: "θ inertial", "θ gravity", "θ friction"
    (a joint's F_v or F_c, docs/friction.md), "θ_D" or "θ_C";  name: its name;  combination: the link-parameter combination it is
    (``beta`` row, e.g. "0.26 link2.mx");  unit: SI unit, "SI" when not derivable;
    value: its true value for the loaded URDF;  twin: for a θ entry, the index of the
    entry of the other θ block that is a multiple of the same combination (None if none);
    note: the remark describe() prints.
    """

    vector: str
    index: int
    symbol: str
    block: str
    name: str
    combination: str
    unit: str
    value: float
    twin: int | None
    note: str


def _terms(par, row: np.ndarray) -> list[tuple[float, str]]:
    names = par.robot.parameter_names
    scale = max(np.abs(row).max(), 1e-300)
    return [(float(row[k]), names[k]) for k in np.flatnonzero(np.abs(row) > 1e-12 * scale)]


def _combination_text(terms) -> str:
    out = ""
    for c, name in terms:
        mag = "" if abs(abs(c) - 1.0) < 1e-12 else f"{abs(c):.6g} "
        out += (("-" if c < 0 else "") if not out else (" - " if c < 0 else " + ")) + mag + name
    return out or "0"


def _unit(terms, g: float) -> str:
    """The unit of a combination Σ c_k π_k: every term has the same unit, which a term with
    coefficient ±1 (the unit of its π_k) or ±|g| (that unit times m/s²) gives; "SI" when
    every coefficient is some other constant (e.g. a length, whose unit the number does not carry)."""
    for c, name in terms:
        if abs(abs(c) - 1.0) < 1e-9:
            return _SUFFIX_UNIT[name.rsplit(".", 1)[1]]
    for c, name in terms:
        if g > 0 and abs(abs(c) - g) < 1e-9 * g:
            return _TIMES_G[_SUFFIX_UNIT[name.rsplit(".", 1)[1]]]
    return "SI"


def _parallel(a: np.ndarray, b: np.ndarray) -> float | None:
    """r with b = r a when the rows are (numerically) parallel and nonzero, else None."""
    na, nb = np.linalg.norm(a), np.linalg.norm(b)
    if na == 0 or nb == 0 or abs(a @ b) < (1 - 1e-9) * na * nb:
        return None
    return float(a @ b / (na * na))


def _is_prismatic(shortname: str) -> bool:
    """Pinocchio's prismatic joints: JointModelPX/PY/PZ and JointModelPrismaticUnaligned."""
    return shortname in ("JointModelPX", "JointModelPY", "JointModelPZ") or shortname.startswith("JointModelPrismatic")


def parameter_rows(par) -> list[ParameterRow]:
    """Every entry of θ, θ_D, θ_C with its index, symbol, block, combination and unit.

    A θ-inertial and a θ-gravity entry whose link-parameter combinations are multiples
    of one another (``beta`` rows parallel; θ3 = l1 m2 lc2 and θ5 = g m2 lc2 in the
    thesis, or ``link.m`` in both blocks of a parametrization with known links) are one
    physical quantity that the scheme estimates twice, as two independent entries;
    their ``twin`` points at each other. A θ_D or θ_C entry that is a θ entry's
    combination notes it ("≡ θ[k]").
    """
    g = float(np.linalg.norm(par.robot.model.gravity.linear))
    bi, bg = par.blocks["inertial"], par.blocks["gravity"]
    beta_theta = np.vstack([bi.beta, bg.beta])
    mi = bi.m
    rows = []
    friction = [] if par.friction is None else [("friction", k) for k in range(par.friction.m)]
    for vector, block_rows in (("theta", [("inertial", k) for k in range(bi.m)] + [("gravity", k) for k in range(bg.m)]
                                + friction),
                               ("theta_D", [("D", k) for k in range(par.m_D)]),
                               ("theta_C", [("C", k) for k in range(par.m_C)])):
        names = {"theta": par.theta_names, "theta_D": par.theta_D_names, "theta_C": par.theta_C_names}[vector]
        values = {"theta": par.theta, "theta_D": par.theta_D, "theta_C": par.theta_C}[vector]
        for idx, (block, k) in enumerate(block_rows):
            if block == "friction":  # a joint's friction coefficient, not a link-parameter combination (docs/friction.md)
                code = int(par.friction.codes[k])
                viscous, j = code < par.nv, code % par.nv
                prismatic = any(jt.idx_v == j and _is_prismatic(jt.shortname()) for jt in par.robot.model.joints[1:])
                unit = ("N·s/m" if prismatic else "N·m·s/rad") if viscous else ("N" if prismatic else "N·m")
                rows.append(ParameterRow(vector, idx, f"θ{idx + 1}", "θ friction", names[idx],
                                         "F_v q̇_j" if viscous else "F_c tanh(q̇_j/ε)", unit, float(values[idx]), None, ""))
                continue
            row = par.blocks[block].beta[k]
            terms = _terms(par, row)
            twin, note = None, ""
            if vector == "theta":
                others = range(mi, beta_theta.shape[0]) if block == "inertial" else range(mi)
                for j in others:
                    r = _parallel(row, beta_theta[j])
                    if r is not None:
                        twin = j
                        other = "gravity" if block == "inertial" else "inertial"
                        how = "the same combination" if abs(r - 1) < 1e-9 else f"{r:.6g} × this combination"
                        note = f"θ[{j}] ({other}) is {how}: one physical quantity, estimated twice"
                        break
            else:
                same = [j for j in range(beta_theta.shape[0]) if (r := _parallel(row, beta_theta[j])) is not None and abs(r - 1) < 1e-9]
                note = ", ".join(f"≡ θ[{j}]" for j in same)
            if vector == "theta":
                symbol, label = f"θ{idx + 1}", f"θ {block}"
            else:
                sub = _BLOCK_OF[vector]
                symbol, label = (sub if len(block_rows) == 1 else f"{sub}{idx + 1}"), sub
            rows.append(ParameterRow(vector, idx, symbol, label, names[idx], _combination_text(terms),
                                     _unit(terms, g), float(values[idx]), twin, note))
    return rows
