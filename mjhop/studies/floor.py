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

A floor within a cost bound does not say that a controller reaches the bound. `known_hopper` measures what the
controller pays with the draw's hopper known: the LQR designed along the draw's own optimum, run on that
hopper in MuJoCo. Its gap to the floor is the LQR's own price; its gap to the LQR along the optimum's motion
(the Monte Carlo's controller, which does not know the draw) is the price of not knowing the hopper.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import partial

import numpy as np

from mjhop.executor import map_local
from mjhop.model.params import ParameterError
from mjhop.model.problem import Problem
from mjhop.ocp.options import SolverOptions
from mjhop.ocp.solver import finish, polish
from mjhop.sim.batch import PARAMETERS, Runs, StudyOptions, perturbed_params, simulate
from mjhop.solution import Solution
from mjhop.studies.robustness import summary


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


def perturbed_optimum(solution: Solution, errors: np.ndarray, options: SolverOptions | None = None) -> Solution | None:
    """The optimum of one draw's hopper (`perturbed_problem`), polished on the optimum's own mesh from its own
    trajectory (COMPUTATION); None where the polish does not converge."""
    options = replace(options or SolverOptions(), fine_grid=solution.grid)
    problem = perturbed_problem(solution, errors)
    t0 = time.perf_counter()
    outcome = polish(problem, solution.trajectory, options)
    if not outcome.record.converged:
        return None
    return finish(problem, outcome, options, [outcome.record], time.perf_counter() - t0)


def floor(solution: Solution, errors: np.ndarray, options: SolverOptions | None = None) -> Floor:
    """The floor of one draw (module doc), polished on the optimum's own mesh (COMPUTATION)."""
    t0 = time.perf_counter()
    found = perturbed_optimum(solution, errors, options)
    if found is None:
        return Floor(False, math.nan, time.perf_counter() - t0)
    return Floor(True, _increase(found, solution), time.perf_counter() - t0)


def _increase(found: Solution, solution: Solution) -> float:
    """The exact cost of a draw's optimum against the optimum's, minus 1 [-]."""
    cost_fn = solution.problem.cost_fn
    return float(found.costs_exact[cost_fn] / solution.costs_exact[cost_fn] - 1.0)


@dataclass(frozen=True)
class KnownHopper:
    """One draw under the LQR along its own optimum (module doc): whether the draw's polish converged, its
    floor [-], and in MuJoCo the LQR's cost per hop per unit of fall energy against the optimum's, minus 1 [-]
    (`robustness.summary`'s cost_per_energy_increase_median: the Monte Carlo's measure), whether every hop of
    3 to H is on target (within 5 % of the fall height) and how many hops it made (nan and 0 where the polish
    does not converge); wall_s [s]."""

    converged: bool
    floor: float
    increase: float
    on_target: bool
    hops: int
    wall_s: float


def known_hopper(
    solution: Solution, errors: np.ndarray, study: StudyOptions, options: SolverOptions | None = None
) -> KnownHopper:
    """One draw (`errors`: a row on PARAMETERS) under the LQR of `study` (its mode "lqr", hops, step and
    weights) designed along the draw's own optimum (`perturbed_optimum`) and run on the draw's hopper, which
    is that optimum's own MuJoCo model (`batch.perturbed_params` builds the model the batch perturbs)."""
    if study.mode != "lqr":
        raise ParameterError(f"known_hopper runs the LQR: give StudyOptions(mode='lqr'), not {study.mode!r}")
    t0 = time.perf_counter()
    found = perturbed_optimum(solution, errors, options)
    if found is None:
        return KnownHopper(False, math.nan, math.nan, False, 0, time.perf_counter() - t0)
    runs = simulate(found, np.zeros((1, len(PARAMETERS))), study)
    return KnownHopper(
        True, _increase(found, solution), *one_run_measures(runs, solution, study.hops), time.perf_counter() - t0
    )


def one_run_measures(runs: Runs, solution: Solution, hops: int) -> tuple[float, bool, int]:
    """A one-run batch under the LQR measured as the Monte Carlo measures its runs (`robustness.summary`): its
    cost per hop per unit of fall energy against `solution`'s, minus 1 [-], whether every hop of 3 to `hops`
    is on target, and how many hops it made."""
    measured = summary(runs, solution, hops)
    return measured["cost_per_energy_increase_median"], measured["on_target_fall_steady"] == 1.0, int(runs.hops[0])


def floors(
    solution: Solution,
    errors: np.ndarray,
    options: SolverOptions | None = None,
    progress: Callable[[int, int], None] | None = None,
    jobs: int = 1,
) -> list[Floor]:
    """The floor of each row of `errors`, in order, on `jobs` local processes; progress(done, total) after each."""
    return map_local(partial(floor, solution, options=options), list(errors), jobs, progress)


def known_hoppers(
    solution: Solution,
    errors: np.ndarray,
    study: StudyOptions,
    options: SolverOptions | None = None,
    progress: Callable[[int, int], None] | None = None,
    jobs: int = 1,
) -> list[KnownHopper]:
    """`known_hopper` of each row of `errors`, in order, on `jobs` local processes; progress(done, total) after
    each."""
    return map_local(partial(known_hopper, solution, study=study, options=options), list(errors), jobs, progress)


def median_increase(found: list[Floor] | list[KnownHopper]) -> float:
    """The median increase over the converged draws (nan when none converged)."""
    values = [f.increase for f in found if f.converged]
    return float(np.median(values)) if values else math.nan


CONFIDENCE = 0.95  # of the interval a median of draws is given with


def median_interval(found: list[Floor] | list[KnownHopper], confidence: float = CONFIDENCE) -> tuple[float, float]:
    """A distribution-free interval for the median increase of all draws, from the converged ones: the order
    statistics (j, k) around the sample's median with P(X_(j) <= median < X_(k)) >= confidence under the
    binomial count of draws below the median (nan, nan where too few draws give any such pair: 6 for 95 %)."""
    values = np.sort([f.increase for f in found if f.converged])
    n = len(values)
    cdf = np.cumsum([math.comb(n, i) for i in range(n + 1)]) / 2.0**n  # P(B <= i), B ~ Binomial(n, 1/2)
    for j in range(n // 2, 0, -1):  # widen symmetrically until the pair covers
        if cdf[n - j] - cdf[j - 1] >= confidence:
            return float(values[j - 1]), float(values[n - j])
    return math.nan, math.nan
