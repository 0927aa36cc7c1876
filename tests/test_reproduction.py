"""The thesis reproduction (docs/conventions.md#claims): every claim is asserted as reproduced or as not
reproduced, with our number in the message. The verdicts here are the README table's.

Runs: Cases I, II (single and multiple) and III (multiple), 20 s at dt = 1 ms, RK4.
If a change flips a verdict, this file and the README table change with it; a
verdict is never forced by tuning the method.
"""

import numpy as np
import pytest

import mmac.thesis as th

pytestmark = pytest.mark.slow

#: claim key -> reproduced? (thesis number vs ours: see the README table)
VERDICTS = {
    "ch3_I_convergence": True,
    "ch3_II_convergence": False,  # ‖e‖∞ < 0.02 not reached within 20 s (9.4 s at 0.05)
    "ch3_I_overshoot": True,
    "ch3_II_overshoot": True,
    "ch3_I_parameters": False,  # estimates settle at 3.1 s, to θ ≠ θ*
    "ch3_II_parameters": False,  # estimates still moving at 20 s
    "bounded": True,
    "ch4_I_multiple_4s": True,
    "ch4_I_single_10s": False,  # Ch. 4 says ~10 s, Ch. 3 says 6 s; ours 4.5 s at 0.05
    "ch4_I_faster": True,
    "ch4_II_faster": False,  # 34.5% sooner, not 40%
    "ch4_I_overshoot_avoided": False,
    "ch4_II_overshoot_smaller": False,
    "ch4_I_switch": True,
    "ch4_I_J3_smallest": True,
    "ch4_II_switch": True,
    "ch4_II_J3_smallest": True,
    "ch4_III_model2": False,  # settles on model 3
    "ch4_III_no_better": False,  # does better than single
}


@pytest.fixture(scope="module")
def reproduction():
    items, runs = th.reproduce(t_final=20.0, dt=1e-3, jobs=2)
    return {c.key: c for c in items}, runs


def test_every_claim_has_a_verdict(reproduction):
    claims, _ = reproduction
    assert set(claims) == set(VERDICTS)


@pytest.mark.parametrize("key", sorted(VERDICTS))
def test_claim(reproduction, key):
    c = reproduction[0][key]
    status = "reproduced" if c.reproduced else "NOT reproduced"
    assert c.reproduced == VERDICTS[key], f"{c.claim}: thesis {c.thesis}, ours {c.ours} [{c.criterion}] -> {status}"


def test_issue_criteria_directly(reproduction):
    """The issue's stated numbers, checked on the raw results (not through the table)."""
    _, runs = reproduction
    I1, IM, II1, IIM = runs[("I", "single")], runs[("I", "multiple")], runs[("II", "single")], runs[("II", "multiple")]
    t = I1.convergence_time(0.02)
    assert 4.5 <= t <= 8.0, t
    assert 0.15 <= I1.overshoot()[1] <= 0.35
    assert 0.2 <= II1.overshoot().max() <= 0.45
    for res in (IM, IIM):
        assert [(s["tick"], s["from_model"], s["to_model"]) for s in res.switches] == [(500, 0, 2)], res.switches
        assert int(np.argmin(res.J[-1])) == 2, res.J[-1]
    assert IM.convergence_time(0.05) <= 0.85 * I1.convergence_time(0.05)
    # Case II: measured 34.5% sooner; the issue's 40% is not reached (reported in README)
    assert IIM.convergence_time(0.05) > 0.60 * II1.convergence_time(0.05)
    assert IIM.convergence_time(0.05) < 0.70 * II1.convergence_time(0.05)
