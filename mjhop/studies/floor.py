"""The cost floor of a Monte Carlo: what the perturbed hoppers' own best hops cost, under any controller.

A draw of the robustness study is the optimum's hopper with relative errors on its dynamics (`mjhop.sim.batch`).
Its floor is the optimiser's periodic apex-to-apex problem for that hopper (`batch.perturbed_params`), the
design held at the optimum's k (times the draw's error: the spring built is not the one designed) and n_r,
polished on the optimum's own mesh from its own trajectory: the cost of the best motion of that hopper at the
apex height that the optimiser finds next to the optimum's motion. A controller that makes the hopper hop
at the apex height pays at least this much (up to MuJoCo's differences from the optimiser's model, and to a
cheaper optimum elsewhere the local polish does not find); so when the median floor of a sample of draws is
above a Monte Carlo's cost bound, that bound is out of reach of any controller, not only of the one tried.
A draw whose polish does not converge has no floor: it is counted apart, never as a number.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from mjhop.model.problem import Problem
from mjhop.ocp.options import SolverOptions
from mjhop.ocp.solver import finish, polish
from mjhop.sim.batch import PARAMETERS, perturbed_params
from mjhop.solution import Solution


@dataclass(frozen=True)
class Floor:
    """One draw's floor: whether the polish converged, and its exact cost against the optimum's, minus 1 [-]
    (nan when not converged); wall_s [s]."""

    converged: bool
    increase: float
    wall_s: float


def perturbed_problem(solution: Solution, errors: np.ndarray) -> Problem:
    """The optimum's problem for the hopper of one draw (`errors`: a row on `batch.PARAMETERS`), its design
    held at the built spring and gearbox. The box bound on k widens to hold the built spring: an optimum at the
    bound (the ballscrew SEA C_el and C_therm springs, k = 1000) is built stiffer in half the draws, and the
    bound is the design space's, not a limit of the hopper built."""
    base = solution.params
    base = base.built_with_k(base.k * (1.0 + float(errors[PARAMETERS.index("k")]))).replace(k=base.k)
    params = perturbed_params(base, errors)
    return Problem(solution.problem.actuator, solution.problem.cost_fn, params, fix_k=params.k, fix_nr=params.n_r)


COMPUTATION = "polish on the optimum's own mesh"
"""How a floor is computed (part of a cached floor's key): the perturbed problem is polished on the mesh that
resolves the optimum. On the uniform fine grid instead, none of 20 draws of a ballscrew SEA C_therm
optimum (k = 1000, its flight up resolved on a locally refined 72/46/150) converged."""


def floor(solution: Solution, errors: np.ndarray, options: SolverOptions | None = None) -> Floor:
    """The floor of one draw (module doc), polished on the optimum's own mesh (COMPUTATION)."""
    options = replace(options or SolverOptions(), fine_grid=solution.grid)
    problem = perturbed_problem(solution, errors)
    t0 = time.perf_counter()
    outcome = polish(problem, solution.trajectory, options)
    if not outcome.record.converged:
        return Floor(False, math.nan, time.perf_counter() - t0)
    found = finish(problem, outcome, options, [outcome.record], time.perf_counter() - t0)
    cost_fn = solution.problem.cost_fn
    increase = float(found.costs_exact[cost_fn] / solution.costs_exact[cost_fn] - 1.0)
    return Floor(True, increase, time.perf_counter() - t0)


def floors(
    solution: Solution,
    errors: np.ndarray,
    options: SolverOptions | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> list[Floor]:
    """The floor of each row of `errors`, in order; progress(done, total) after each."""
    out = []
    for i, row in enumerate(errors):
        out.append(floor(solution, row, options))
        if progress:
            progress(i + 1, len(errors))
    return out


def median_increase(found: list[Floor]) -> float:
    """The median floor over the converged draws (nan when none converged)."""
    values = [f.increase for f in found if f.converged]
    return float(np.median(values)) if values else math.nan
