"""Box against physically consistent adaptation (docs/physical.md#box-or-physical): the
certificate of a box built from payload hypotheses (mmac.payload.hull_certificate and the
random study), and `mmac compare` giving Slotine–Li the physical option."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

import mmac.physical as ph
from mmac.compare import compare
from mmac.payload import certification_study, hull_certificate, payload_box, payload_parametrization

CHEAP = {"samples": 200}  # the certificate's q samples: enough for these properties, and cheap


@pytest.fixture(scope="module")
def ur5_payload(ur5):
    return payload_parametrization(ur5, link="wrist_3_link", grasp=[0.0, 0.0, 0.1])


def test_hull_certificate_is_what_payload_box_checks_first(ur5_payload):
    """certified ⇔ payload_box keeps the whole hull (α = 1); a COM region away from the grasp
    with a wide mass range breaks a corner (a light body with a heavy body's first moment)."""
    good = dict(mass=[0.0, 2.5], com=[0.0, 0.0, 0.0], inertia=0.0)
    h = hull_certificate(ur5_payload, **good, **CHEAP)
    assert h.certified and h.corners_physical and h.certificate.passed
    assert payload_box(ur5_payload, **good, **CHEAP).alpha == 1.0
    bad = dict(mass=[0.5, 3.0], com=[[-0.02, -0.02, -0.05], [0.02, 0.02, 0.05]], inertia=[0.001, 0.01])
    h = hull_certificate(ur5_payload, **bad, **CHEAP)
    assert not h.certified and not h.corners_physical and h.certificate is None and h.corner_margin < 0
    assert payload_box(ur5_payload, **bad, **CHEAP).alpha < 1.0


def test_certification_study_counts_and_interval(ur5_payload):
    st = certification_study(ur5_payload, draws=12, seed=3, **CHEAP)
    assert st.n == 12 and st.failures == st.corner_failures + st.certificate_failures
    assert st.failures == sum(not d["result"].certified for d in st.draws)
    lo, hi = st.wilson95
    assert 0.0 <= lo <= st.rate <= hi <= 1.0
    again = certification_study(ur5_payload, draws=12, seed=3, **CHEAP)
    assert [d["mass"] for d in again.draws] == [d["mass"] for d in st.draws] and again.failures == st.failures
    for d in st.draws:  # every draw lies inside the outer ranges, with ordered ends
        assert 0.0 <= d["mass"][0] <= d["mass"][1] <= 5.0 and 0.0 <= d["inertia"][0] <= d["inertia"][1] <= 0.01
        com = np.asarray(d["com"])
        assert com.shape == (2, 3) and np.all(com[0] <= com[1]) and np.abs(com).max() <= 0.05
    known = certification_study(ur5_payload, draws=4, seed=3, known_com=True, **CHEAP)
    assert all(np.asarray(d["com"]).shape == (3,) for d in known.draws)


def test_certification_study_checks_its_arguments(ur5_payload, ur5):
    from mmac.errors import ConfigurationError
    from mmac.parametrization import parametrize

    with pytest.raises(ConfigurationError, match="payload parametrization"):
        certification_study(parametrize(ur5), draws=2)
    with pytest.raises(ConfigurationError, match="draws"):
        certification_study(ur5_payload, draws=0)
    with pytest.raises(ConfigurationError, match="mass"):
        certification_study(ur5_payload, draws=2, mass=(-1.0, 2.0))


def test_compare_gives_slotine_li_the_physical_option():
    """The physical variant of the UR5 pick-up: the thesis scheme and Slotine–Li keep
    bounds.theta_D.physical (their estimates stay consistent); a baseline that does not read
    it (composite) runs on the same file without it."""
    with open("examples/compare/ur5_pick_place_physical.toml", "rb") as f:
        data = tomllib.load(f)
    del data["plant"]["events"]  # a short run: the pick-up at t = 1 s would lie after its end
    c = compare(data, controllers=["single", "slotine-li", "composite"], t_final=0.2)
    assert c.runs["slotine-li"].controller.physical == ph.EPS
    assert c.runs["single"].controller.theta_D_physical == ph.EPS
    assert getattr(c.runs["composite"].controller, "physical", None) is None and not c.skipped
    assert ph.lambda_min(c.results["slotine-li"].theta).min() >= 0.5 * ph.EPS


def test_sweep_schemes_box_against_physical():
    """examples/sweeps/ur5_box_or_physical.toml: the variant is four sweep schemes (no extension
    of the sweep format): each builds the controller and the option it names."""
    from mmac.config import parse_config
    from mmac.control import AdaptiveController, SlotineLi
    from mmac.sweep_spec import load_sweep

    spec = load_sweep("examples/sweeps/ur5_box_or_physical.toml")
    built = {s.name: parse_config(spec.config(0, s), base_dir=spec.base_dir).controller for s in spec.schemes}
    assert isinstance(built["box"], AdaptiveController) and built["box"].theta_D_physical is None
    assert isinstance(built["physical"], AdaptiveController) and built["physical"].theta_D_physical == ph.EPS
    assert isinstance(built["slotine-li-box"], SlotineLi) and built["slotine-li-box"].physical is None
    assert isinstance(built["slotine-li-physical"], SlotineLi) and built["slotine-li-physical"].physical == ph.EPS
    masses = {spec.inputs(k)["plant.events[0].payload.mass"] for k in range(spec.samples)}
    assert len(masses) == spec.samples and all(0.5 <= m <= 2.5 for m in masses)
