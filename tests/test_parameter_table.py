"""Parametrization.describe and mmac.parameter_table: indices, blocks, units, and the
entries estimated twice (issue 19, item 5)."""

from __future__ import annotations

import re

import pytest

import mmac
import mmac.thesis as th
from mmac.parameter_table import parameter_rows


@pytest.fixture(scope="module")
def thesis_par():
    return th.parametrization(mmac.load_robot("thesis_2link"))


@pytest.fixture(scope="module")
def ur5_tool_par():
    robot = mmac.load_robot("ur5")
    return mmac.parametrize(robot, known=robot.link_names[:-1])


def rows_of(par, vector):
    return [r for r in parameter_rows(par) if r.vector == vector]


def test_thesis_rows_blocks_units_and_the_twin(thesis_par):
    rows = rows_of(thesis_par, "theta")
    assert [r.symbol for r in rows] == ["θ1", "θ2", "θ3", "θ4", "θ5"]
    assert [r.block for r in rows] == ["θ inertial"] * 3 + ["θ gravity"] * 2
    # θ1 = I1 + m2 l1² + I2 (kg·m²), θ4 = g m1 lc1 + g l1 m2 (N·m); θ3 = l1 m2 lc2: the 0.26 is a length → "SI"
    assert [r.unit for r in rows] == ["kg·m²", "kg·m²", "SI", "N·m", "N·m"]
    assert rows[2].combination == "0.26 link2.mx" and rows[4].combination == "9.81 link2.mx"
    # θ3 = l1 m2 lc2 and θ5 = g m2 lc2: one quantity (m2 lc2) in both blocks
    assert rows[2].twin == 4 and rows[4].twin == 2
    assert [r.twin for r in (rows[0], rows[1], rows[3])] == [None, None, None]
    assert "37.7308 × this combination" in rows[2].note  # g / l1 = 9.81 / 0.26
    assert [r.note for r in rows_of(thesis_par, "theta_D")] == ["≡ θ[0]", "≡ θ[1]", "≡ θ[2]"]
    (c,) = rows_of(thesis_par, "theta_C")
    assert c.symbol == "θ_C" and c.note == "≡ θ[2]"
    for r in parameter_rows(thesis_par):
        vec = {"theta": thesis_par.theta, "theta_D": thesis_par.theta_D, "theta_C": thesis_par.theta_C}[r.vector]
        assert r.value == vec[r.index]


def test_describe_prints_indices_blocks_units_and_marks(thesis_par):
    text = thesis_par.describe()
    lines = text.splitlines()
    assert lines[0].startswith("theta (5): θ = [θ inertial (3); θ gravity (2)]")
    row3 = next(ln for ln in lines if ln.split()[:2] == ["[2]", "θ3"])
    assert "θ inertial" in row3 and "SI" in row3 and "theta3 = 0.26 link2.mx" in row3
    assert "θ[4] (gravity)" in row3 and "estimated twice" in row3
    row4 = next(ln for ln in lines if ln.split()[:2] == ["[3]", "θ4"])
    assert "θ gravity" in row4 and "N·m" in row4 and "estimated twice" not in row4
    # why θ_D's order is its own
    head_D = next(ln for ln in lines if ln.startswith("theta_D (3):"))
    assert "found from D(q) alone" in head_D and "not θ's" in head_D
    assert re.search(r"\[0\]\s+θ_D1\s+θ_D\s+0\.335295\s+kg·m²\s+theta_D1 = link1\.Izz", text)
    assert text.count("estimated twice") == 2 + 1  # the two marked rows and the θ header


def test_known_links_mass_in_both_blocks_is_marked(ur5_tool_par):
    """With links 1–5 known, θ has wrist_3_link.m in the inertial and in the gravity block."""
    par = ur5_tool_par
    rows = rows_of(par, "theta")
    k_in = par.theta_names.index("wrist_3_link.m")
    k_g = par.theta_names.index("wrist_3_link.m", par.gravity.start)
    assert rows[k_in].twin == k_g and rows[k_g].twin == k_in
    assert rows[k_in].unit == rows[k_g].unit == "kg"
    assert "is the same combination" in rows[k_in].note
    kD = par.theta_D_names.index("wrist_3_link.m")
    assert rows_of(par, "theta_D")[kD].note == f"≡ θ[{k_in}], ≡ θ[{k_g}]"
    units = {r.name: r.unit for r in rows}
    assert units["wrist_3_link.mx"] == "kg·m" and units["wrist_3_link.Izz"] == "kg·m²"
    text = par.describe()
    assert f"[{k_g}]" in text and "θ gravity" in text


def test_default_combinations_take_the_unit_of_their_unit_coefficient_term():
    robot = mmac.load_robot("ur5")
    par = mmac.parametrize(robot)
    for r in parameter_rows(par):
        first = r.name.split(" ")[0].lstrip("-")  # the name's leading term has coefficient 1
        suffix = first.rsplit(".", 1)[1]
        expected = {"m": "kg"}.get(suffix, "kg·m" if suffix in ("mx", "my", "mz") else "kg·m²")
        assert r.unit == expected, (r.name, r.unit)
