"""The thesis runs are bit-identical to the stored digests (tests/thesis_digests.py).

Every thesis scenario (Cases I, II, III; single and multiple; rk4 and sampled) is
compared with the digest of its arrays stored when the controller interface was
introduced: a refactoring of the controllers or the simulation must not move a bit.
The compiled small products may reassociate sums for the host's vector width, so the
bits are compared on the CPU that wrote them; on another CPU the final state is
compared to 1e-9 relative instead, and the test says so.
"""

import json

import numpy as np
import pytest

import thesis_digests as td

STORED = json.loads(td.FILE.read_text())
SAME_CPU = td.cpu() == STORED["cpu"]


def _check(case, scheme, method, horizon):
    import mmac

    res = mmac.thesis.run(case, scheme, t_final=td.HORIZONS[horizon], method=method)
    stored = STORED["runs"][td.key(case, scheme, method, horizon)]
    if SAME_CPU:
        assert td.digest(res) == stored["sha256"], f"{case}/{scheme}/{method}: the run's bits moved"
    else:
        np.testing.assert_allclose(td.summary(res), stored["final"], rtol=1e-9, atol=1e-12,
                                   err_msg=f"digests were written on {STORED['cpu']}, this is {td.cpu()}")


@pytest.mark.parametrize("method", td.METHODS)
@pytest.mark.parametrize(("case", "scheme"), td.RUNS)
def test_short_runs_bit_identical(case, scheme, method):
    _check(case, scheme, method, "short")


@pytest.mark.slow
@pytest.mark.parametrize("method", td.METHODS)
@pytest.mark.parametrize(("case", "scheme"), td.RUNS)
def test_full_runs_bit_identical(case, scheme, method):
    _check(case, scheme, method, "full")
