"""The independent re-integration agrees with the collocation (fine-step, events by root finding)."""

import pytest

from mjhop.verify.integrate import reintegrate


def test_reintegration_reaches_the_apex_and_cost(coarse_solution):
    r = reintegrate(coarse_solution)
    # a 10/8/10 grid: looser than the 0.1 % / 0.5 % that the reported (fine) optima must meet
    assert abs(r.apex_error) < 5e-3
    assert abs(r.cost_rel_error) < 2e-2
    bounds = coarse_solution.phase_bounds()
    assert r.events["touchdown"] == pytest.approx(bounds[1], abs=5e-3)
    assert r.events["liftoff"] == pytest.approx(bounds[2], abs=2e-2)
    assert r.apex_time == pytest.approx(coarse_solution.period, rel=2e-2)
