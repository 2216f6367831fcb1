"""Optimal-hop solutions: the value object, and its files (.npz arrays + .json metadata, no pickle).

Files, for a problem named <transmission>-<actuator>-<cost>:

    <name>.npz   arrays (allow_pickle is never used):
                 tau_0, tau_1, tau_2   normalised phase times of the state columns (flight down, stance, flight up)
                 x_0, x_1, x_2         states at those times (flight layout for phases 0 and 2, stance for 1)
                 control_t, control_T  T_m [m0 g l0 / rad] at the control nodes [time from apex]
                 t, x, T_m             the whole hop on one time axis, states in flight layout
                                       (l = y and ld = yd in stance; the touchdown time appears twice)
                 phase_bounds          [0, t_touchdown, t_liftoff, period]
    <name>.json  metadata, SCHEMA "mjhop.solution/1": actuator, cost_fn, transmission, cost (smoothed
                 objective), cost_exact (unsmoothed integrand on the same trajectory), costs_smoothed and
                 costs_exact (all three cost functions), k, n_r, n, period, phase_durations, breakdown,
                 converged, status (IPOPT's, last continuation stage), starts (per start: label, status,
                 cost, iterations, wall_s, converged), solve_s, grid, sigma, alpha, params, fix_k, fix_nr,
                 versions; label (where the trajectory came from: the start it was polished from, or
                 "feasible[<other problem>]", see `Solution.feasible`) and max_violation (the largest
                 constraint violation of the trajectory on its grid; absent from older files).

The .json is written last, so a solution is complete exactly when its .json loads.
"""

from mjhop.solution.reader import REQUIRED_KEYS, SolutionFileError, load, load_dir
from mjhop.solution.status import Status
from mjhop.solution.value import FEASIBILITY_TOL, SCHEMA, SCHEMAS, Solution, StartRecord, cheaper, solution_path

__all__ = [
    "FEASIBILITY_TOL",
    "REQUIRED_KEYS",
    "SCHEMA",
    "SCHEMAS",
    "Solution",
    "SolutionFileError",
    "StartRecord",
    "Status",
    "cheaper",
    "load",
    "load_dir",
    "solution_path",
]
