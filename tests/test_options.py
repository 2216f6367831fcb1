"""What a solve may spend: the continuation schedules end at the paper's smoothing."""

import itertools

import pytest

from mjhop.ocp.options import SolverOptions


def test_schedule_ends_at_the_paper_smoothing():
    opts = SolverOptions()
    coarse, fine = opts.schedule(), opts.polish_schedule()
    assert len(coarse) == opts.stages and coarse[0] == (0.05, 0.1) and coarse[-1][0] == pytest.approx(0.001)
    assert opts.schedule(sharp=True)[0][1] == 10.0
    assert all(a[0] > b[0] and a[1] <= b[1] for a, b in itertools.pairwise(coarse))
    assert fine[-1] == pytest.approx((0.001, 100.0)) and fine[0] == coarse[-opts.polish_sigma_stages]
    assert opts.polish_schedule(friction=False) == coarse[-opts.polish_sigma_stages :]
