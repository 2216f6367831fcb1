"""Feasible designs: an optimum satisfies its constraints, an unconverged problem reports the cheapest feasible
design known, and a held design stands for the free problem but not the reverse."""

from dataclasses import replace

from mjhop.model.problem import make_problem
from mjhop.model.trajectory import Origin
from mjhop.ocp.solver import transcription
from mjhop.solution import Status


def test_an_optimum_satisfies_its_constraints_and_a_lifted_apex_does_not(coarse_solution):
    """A converged optimum is feasible (IPOPT's tolerance); raising the initial apex by 0.01 l0 violates the
    apex condition y(0) = 1.3 by 0.01 (and the defects of the first interval), so the violation is at least 0.01."""

    from mjhop.solution import FEASIBILITY_TOL

    sol = coarse_solution
    tc = transcription(sol.problem.actuator, sol.grid)
    assert sol.max_violation == tc.violation(sol.trajectory, sol.problem.params, alpha=sol.alpha)
    assert sol.feasible and sol.max_violation <= FEASIBILITY_TOL
    x = sol.trajectory.phases[0].x.copy()
    x[0, 0] += 0.01
    lifted = replace(sol.trajectory, phases=(replace(sol.trajectory.phases[0], x=x), *sol.trajectory.phases[1:]))
    assert tc.violation(lifted, sol.problem.params, alpha=sol.alpha) >= 0.01 - 1e-12


def test_an_unconverged_problem_reports_the_cheapest_feasible_design(coarse_solution):
    """A sibling's optimum (same actuator and parameters, another cost function) satisfies the same constraints:
    for a problem whose own attempt is infeasible it is the design reported, priced in this problem's cost,
    still unconverged and labelled with its origin. Other transmissions (other constraints) are not used."""

    from mjhop.ocp.feasible import best_feasible

    el = coarse_solution  # frictionless PEA C_el
    failed = replace(
        el,
        problem=make_problem("pea", "mech", "frictionless"),
        converged=False,
        status=Status.MAX_CPU_TIME,
        max_violation=0.1,
        trajectory=replace(el.trajectory, origin=Origin.parse("polish[cold-0]")),
    )
    got = best_feasible(failed, [el])
    assert got.name == "frictionless-pea-mech" and not got.converged and got.status == Status.MAX_CPU_TIME
    assert got.cost == el.costs_smoothed["mech"] and got.trajectory.label == "feasible[frictionless-pea-el]"
    assert got.feasible and got.starts == failed.starts
    elsewhere = replace(el, problem=make_problem("pea", "el", "ballscrew"))
    assert best_feasible(failed, [elsewhere]) is failed
    own = replace(failed, max_violation=0.0, costs_smoothed={**el.costs_smoothed, "mech": 0.5 * got.cost})
    assert best_feasible(own, [el]) is own
    assert best_feasible(el, [failed]) is el


def test_a_fixed_design_optimum_stands_for_the_free_problem_not_the_reverse(coarse_solution):
    """Holding k and n_r restricts the feasible set: an optimum at a fixed design satisfies the free problem's
    constraints, a free optimum at another design does not satisfy the fixed problem's."""

    from mjhop.ocp.feasible import best_feasible

    free = coarse_solution
    held = make_problem("pea", "el", "frictionless", fix_k=free.k, fix_nr=free.n_r)
    at_design = replace(free, problem=held)
    failed_free = replace(free, converged=False, max_violation=0.1)
    assert best_feasible(failed_free, [at_design]).trajectory.label == f"feasible[{held.name}]"
    other_design = make_problem("pea", "el", "frictionless", fix_k=2 * free.k, fix_nr=free.n_r)
    failed_fixed = replace(free, problem=other_design, converged=False, max_violation=0.1)
    assert best_feasible(failed_fixed, [free]) is failed_fixed
