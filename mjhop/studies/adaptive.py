"""Identify the hopper built, then re-plan: what the LQR pays when it learns the draw's hopper as it hops.

A Monte Carlo draw (`mjhop.sim.batch`) is the optimum's hopper with errors the controller does not know.
`floor.known_hopper` measures the LQR designed along the draw's own optimum, as if the errors were known;
here the controller finds them out: the draw's hopper hops LEARN_HOPS hops under the Monte Carlo's LQR, its
errors are identified from those steps (`mjhop.sim.identify`), the optimiser polishes the identified hopper's
own optimum (`floor.perturbed_optimum`), and the LQR designed along it takes over from the apex the learning
hops ended at. Its cost against the known hopper's is what learning costs; against the Monte Carlo's LQR on
the same draws, what it saves.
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
from mjhop.ocp.options import SolverOptions
from mjhop.sim import control, identify
from mjhop.sim.batch import PARAMETERS, StudyOptions, simulate
from mjhop.solution import Solution
from mjhop.studies.floor import one_run_measures, perturbed_optimum

LEARN_HOPS = 2
"""Hops under the Monte Carlo's LQR whose steps identify the hopper: with the full state measured, two give
every excited error to 1e-9, and the hops after the switch are counted as the Monte Carlo counts its own."""


@dataclass(frozen=True)
class IdentifiedHopper:
    """One draw identified and re-planned (module doc): whether it made the LEARN_HOPS hops and the re-planned
    optimum converged; the largest miss of the identified errors against the draw's [-]; then, over the H hops
    after the switch, the LQR's cost per hop per unit of fall energy against the optimum's, minus 1 [-]
    (`robustness.summary`'s cost_per_energy_increase_median), whether every hop of 3 to H after it is on target
    and how many it made (nan, False and 0 where it did not get that far); wall_s [s]."""

    converged: bool
    identification_error: float
    increase: float
    on_target: bool
    hops: int
    wall_s: float


def identified_hopper(
    solution: Solution,
    errors: np.ndarray,
    study: StudyOptions,
    options: SolverOptions | None = None,
    sensor: identify.Sensor | None = None,
) -> IdentifiedHopper:
    """One draw (`errors`: a row on PARAMETERS) identified from LEARN_HOPS hops under the LQR of `study`, then
    run study.hops hops under the LQR along the identified hopper's optimum, from the state of the last learning
    apex. The hopper built is then the re-planned optimum's model with the errors left, (1 + e) / (1 + e_found)
    - 1 on each parameter, as `batch.perturb` composes relative errors. `sensor`: the noise on the states the
    identification reads (`identify.Sensor`; None: the exact state)."""
    if study.mode != "lqr":
        raise ParameterError(f"identified_hopper runs the LQR: give StudyOptions(mode='lqr'), not {study.mode!r}")
    t0 = time.perf_counter()
    errors = np.asarray(errors, dtype=float)
    learned, recording = identify.record(solution, errors, replace(study, hops=LEARN_HOPS))
    if learned.hops[0] < LEARN_HOPS:
        return IdentifiedHopper(False, math.nan, math.nan, False, 0, time.perf_counter() - t0)
    found = identify.identify(solution, sensor.measure(recording) if sensor else recording)
    fitted = [PARAMETERS.index(name) for name in found.identified]
    miss = float(np.max(np.abs(found.errors[fitted] - errors[fitted])))
    planned = perturbed_optimum(solution, found.errors, options)
    if planned is None:
        return IdentifiedHopper(False, miss, math.nan, False, 0, time.perf_counter() - t0)
    left = (1.0 + errors) / (1.0 + found.errors) - 1.0
    start = learned.apex_state[0, LEARN_HOPS - 1] - control.reference(planned).x0
    runs = simulate(planned, left[None], study, start[None])
    return IdentifiedHopper(True, miss, *one_run_measures(runs, solution, study.hops), time.perf_counter() - t0)


def identified_hoppers(
    solution: Solution,
    errors: np.ndarray,
    study: StudyOptions,
    options: SolverOptions | None = None,
    progress: Callable[[int, int], None] | None = None,
    jobs: int = 1,
    sensor: identify.Sensor | None = None,
) -> list[IdentifiedHopper]:
    """`identified_hopper` of each row of `errors`, in order, on `jobs` local processes; progress(done, total)
    after each. With a `sensor`, row i's noise is drawn from its stream i."""
    one = partial(_identified_draw, solution, study=study, options=options, sensor=sensor)
    return map_local(one, list(enumerate(errors)), jobs, progress)


def _identified_draw(
    solution: Solution,
    draw: tuple[int, np.ndarray],
    study: StudyOptions,
    options: SolverOptions | None,
    sensor: identify.Sensor | None,
) -> IdentifiedHopper:
    index, errors = draw
    own = replace(sensor, stream=index) if sensor else None
    return identified_hopper(solution, errors, study, options, own)
