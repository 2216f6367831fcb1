"""Which converged designs satisfy another problem's constraints, and the cheapest feasible design known for a
problem whose own optimum did not converge (never reported as an optimum)."""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import replace

from mjhop.model.trajectory import Origin, Step
from mjhop.ocp.solver import with_violation
from mjhop.solution import Solution


def best_feasible(solution: Solution, others: Iterable[Solution]) -> Solution:
    """For a problem whose optimum did not converge, the cheapest feasible design known: its own best attempt
    if that is feasible, or the converged optimum of a sibling problem (same actuator, parameters and
    smoothing; another cost function, or the same problem with k and n_r held), which satisfies this
    problem's constraints because only the objective differs or the design was restricted (`admissible`).
    The result stays `converged` False with the problem's own status and starts; its trajectory's origin
    names where it came from. A converged solution is returned as is.

    Why: knee SEA C_mech's attempt (1.33, constraint violation 4e-2) is not even a hop, while the converged
    knee SEA C_el optimum costs 0.445 in C_mech; the optimum costs at most that."""
    if solution.converged:
        return solution
    solution = with_violation(solution)
    candidates = [solution] if solution.feasible else []
    for other in others:
        if not (other.converged and other.name != solution.name and admissible(other, solution)):
            continue
        other = with_violation(other)
        if other.feasible:
            candidates.append(
                replace(
                    other,
                    problem=solution.problem,
                    trajectory=replace(other.trajectory, origin=Origin(Step.FEASIBLE, other.name)),
                    converged=False,
                    status=solution.status,
                    starts=solution.starts,
                    solve_s=solution.solve_s,
                )
            )
    return min(candidates, key=lambda s: s.cost, default=solution)


def admissible(design: Solution, target: Solution) -> bool:
    """Whether `design` satisfies `target`'s constraints by construction: same actuator, parameters and
    smoothing, and the target's fixed k or n_r (if any) is the design's. A fixed-design optimum is thus
    admissible for the free problem (its feasible set is a subset), not the other way round."""
    a, b = design.problem, target.problem
    if (a.actuator, a.params, design.sigma, design.alpha) != (b.actuator, b.params, target.sigma, target.alpha):
        return False
    return all(
        fixed is None or math.isclose(value, fixed, rel_tol=1e-9)
        for fixed, value in ((b.fix_k, design.k), (b.fix_nr, design.n_r))
    )
