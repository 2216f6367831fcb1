"""The envelope theorem on the optimiser's own optimum: dJ*/dp from the multipliers predicts the cost of the
re-solved optimum at perturbed parameters, and the cost weights' derivatives are the costs themselves."""

from dataclasses import replace

import pytest

from mjhop.ocp.sensitivity import cost_gradient
from mjhop.ocp.solver import solve_start
from tests.conftest import COARSE


def test_the_weights_derivative_is_the_cost_it_weighs(coarse_solution):
    """J = w . (C_mech, C_therm, C_el) with w = (0, 0, 1) for C_el: dJ/dw_c is the optimum's C_c, exactly."""
    grad = cost_gradient(coarse_solution, COARSE)
    for c in ("mech", "therm", "el"):
        assert grad[f"weight_{c}"] == pytest.approx(coarse_solution.costs_smoothed[c], rel=1e-6)


@pytest.mark.parametrize(("name", "rel"), [("K", 0.02), ("zeta", 0.05), ("j_rot", 0.05), ("apex_height", 0.01)])
def test_the_first_order_change_matches_the_re_solved_optimum(coarse_solution, name, rel):
    """Perturb one parameter, re-solve from the optimum: the cost change is the predicted dJ/dp dp to within 5 %
    of itself (what is left is second order in dp)."""
    grad = cost_gradient(coarse_solution, COARSE)
    params = coarse_solution.problem.params
    value = getattr(params, name)
    moved = replace(coarse_solution.problem, params=params.replace(**{name: value * (1 + rel)}))
    sol = coarse_solution
    out = solve_start(
        moved, sol.trajectory, COARSE, COARSE.polish, grid=sol.grid, schedule=[(sol.sigma, sol.alpha)], near=True
    )
    assert out.record.converged
    actual, predicted = out.record.cost - sol.cost, grad[name] * value * rel
    assert abs(predicted) > 1e-4 and actual == pytest.approx(predicted, rel=0.05)
