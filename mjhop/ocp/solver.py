"""One solve of one hop problem with CasADi + IPOPT: a start, a polish, a release, and the Solution it makes.

One start: a guess is packed onto the coarse grid and solved through a geometric continuation of the
smoothing (sigma from `sigma_start` to the paper's 0.001, alpha from `alpha_start` to 100), each stage
warm-started from the previous one's primal and dual solution. Only the last stage's IPOPT status
counts. A polish re-solves a coarse optimum on the fine grid, which is what gets reported; a release sets
a held design free from a converged optimum. IPOPT solvers are built once per process for each
(actuator, grid, kind, budget).
"""

from __future__ import annotations

import math
import platform
import time
from collections.abc import Iterable
from dataclasses import dataclass, replace

import casadi as ca
import numpy as np

from mjhop.model.problem import Problem
from mjhop.model.trajectory import Grid, Step, Trajectory
from mjhop.ocp.collocation import Transcription
from mjhop.ocp.options import Budget, SolverOptions, geometric_schedule
from mjhop.solution import Solution, StartRecord, Status


@dataclass(frozen=True)
class StartOutcome:
    """A start's record and, if IPOPT returned one, its final trajectory on `grid`, the grid it ran on (the
    record keeps only its interval counts, which do not say a non-uniform mesh's widths)."""

    problem: str
    record: StartRecord
    trajectory: Trajectory | None
    grid: Grid | None = None


def by_problem(outcomes: list[StartOutcome]) -> dict[str, list[StartOutcome]]:
    out: dict[str, list[StartOutcome]] = {}
    for o in outcomes:
        out.setdefault(o.problem, []).append(o)
    return out


def cheapest_first(outcomes: list[StartOutcome]) -> list[StartOutcome]:
    """Converged outcomes, cheapest first."""
    ok = [o for o in outcomes if o.record.converged and o.trajectory is not None]
    return sorted(ok, key=lambda o: o.record.cost)


_TRANSCRIPTIONS: dict[tuple, Transcription] = {}

_SOLVERS: dict[tuple, ca.Function] = {}

DERIVATIVES = {"grad_f": "nlp_grad_f", "jac_g": "nlp_jac_g", "hess_lag": "nlp_hess_l"}
"""nlpsol's options for the NLP's derivative functions, and the names of the functions an IPOPT solver built
with the exact Hessian generated for them. Generated once per (actuator, grid) and given to every later solver
of it (`_DERIVATIVES`): nlpsol otherwise generates them again for each, 0.9 of the 1.1 s a fine-grid SEA solver
takes to build (0.23 s with them given), and a worker builds one solver per kind, budget and tolerance of each
grid."""
_DERIVATIVES: dict[tuple[str, Grid], dict[str, ca.Function]] = {}


def transcription(actuator: str, grid: Grid) -> Transcription:
    key = (actuator, grid)
    if key not in _TRANSCRIPTIONS:
        _TRANSCRIPTIONS[key] = Transcription(actuator, grid)
    return _TRANSCRIPTIONS[key]


def _attempts(
    *, first: str, warm: bool, splittable: bool, budget: Budget, options: SolverOptions
) -> list[tuple[str, Budget]]:
    """The (solver kind, budget) one continuation stage of a solve on `budget` tries, in order, until one
    converges.

    A primal-dual warm start from the previous stage, then a restart from its primal point (which may jump to
    another branch: ballscrew SEA C_el's polish reached its optimum that way). While the step may still be halved
    (`splittable`), that is all, on the short budget (`step_max_cpu_s`, `Budget.max_step_iter`): halving a step and
    warm-starting again costs a fraction of a second, waiting out a failing attempt up to max_cpu_s (knee PEA C_el's
    polish: 6 failed attempts of 15-22 s each, every success under 2 s). The iteration cap
    makes where such an attempt stops independent of the machine's speed. Otherwise, at the full budget, a third
    restart uses a quasi-Newton (L-BFGS) Hessian where the budget has that fallback (`Budget.lbfgs_fallback`). It
    exists for the sharp friction sign: at alpha >= 30 on the knee the exact Hessian (alpha^2 n^2 curvature where
    the motor creeps) is so indefinite that IPOPT's inertia correction stalls (knee PEA C_el at alpha 56:
    unconverged after 16 s CPU) while L-BFGS converges from the same point in 1.8 s. L-BFGS alone is no substitute:
    from the first fine stage on it needs hundreds of iterations per stage.

    The first call of a cold start gets at most `cold_max_cpu_s`. Where a cold start fails, it fails there, stalled
    (every one of the 23 failed cold starts of the six knee problems: 22-305 iterations in the 10 s of the start's
    max_cpu_s, against 12-20 ms per iteration in a healthy call), but a shorter budget is not safe: at 6 s the
    longest first call of a converging knee start (5.6 s) fitted, while ballscrew SEA C_therm's cold start 7 (417
    healthy iterations, 5.8-8.7 s of CPU depending on the machine's speed that day) was cut in a full run; so the
    default is the start's max_cpu_s."""
    if first == "cold" and not warm:
        budget = budget.capped(options.cold_max_cpu_s)
    kinds = ["warm", "near"] if warm else [first]
    if warm and splittable:
        short = budget.step(options.step_max_cpu_s)
        return [(kind, short) for kind in kinds]
    if budget.lbfgs_fallback:
        kinds.append("near-lbfgs")
    return [(kind, budget) for kind in kinds]


def ipopt_solver(actuator: str, grid: Grid, kind: str, budget: Budget, options: SolverOptions) -> ca.Function:
    """The IPOPT solver `solve_start` calls for one kind of call, built once per process and budget. kind:
    "cold" (adaptive barrier from scratch), "warm" (primal-dual warm start), "near" (primal point close to
    an optimum, e.g. interpolated from a coarser grid: small initial barrier) or "near-lbfgs" (the same with
    a limited-memory Hessian approximation)."""
    key = (
        actuator,
        grid,
        kind,
        budget.max_iter,
        options.tol,
        budget.max_cpu_s,
        options.linear_solver,
        options.mumps_permuting_scaling,
        options.near_mu_init,
    )
    if key not in _SOLVERS:
        opts = ipopt_options(kind, budget, options)
        derivatives = _DERIVATIVES.get((actuator, grid), {})
        nlp = transcription(actuator, grid).nlp["nlp"]
        built = ca.nlpsol(f"hop_{actuator}", "ipopt", nlp, {**opts, **derivatives})
        if not derivatives and "ipopt.hessian_approximation" not in opts:
            _DERIVATIVES[(actuator, grid)] = {option: built.get_function(f) for option, f in DERIVATIVES.items()}
        _SOLVERS[key] = built
    return _SOLVERS[key]


def ipopt_options(kind: str, budget: Budget, options: SolverOptions) -> dict:
    """nlpsol options of one kind of IPOPT call (`ipopt_solver`)."""
    warm = kind == "warm"
    opts = {
        "ipopt.print_level": 0,
        "print_time": False,
        "ipopt.sb": "yes",
        "ipopt.max_iter": budget.max_iter,
        "ipopt.tol": options.tol,
        "ipopt.max_cpu_time": budget.max_cpu_s,
        "ipopt.linear_solver": options.linear_solver,
        # near an optimum with the exact Hessian, the adaptive barrier raises mu and leaves the basin (knee
        # PEA C_el: 1 s per iteration, unconverged after 30 s; monotone: 0.27 s); with L-BFGS it is the
        # other way round (12 s unconverged vs 1.7 s)
        "ipopt.mu_strategy": "adaptive" if kind in ("cold", "near-lbfgs") else "monotone",
    }
    if options.linear_solver == "mumps" and not options.mumps_permuting_scaling:
        opts["ipopt.mumps_permuting_scaling"] = 0
    if warm:
        opts.update(
            {
                "ipopt.warm_start_init_point": "yes",
                "ipopt.mu_init": 1e-5,
                "ipopt.warm_start_bound_push": 1e-6,
                "ipopt.warm_start_mult_bound_push": 1e-6,
            }
        )
    elif kind.startswith("near"):
        opts.update({"ipopt.mu_init": options.near_mu_init, "ipopt.bound_push": 1e-6, "ipopt.bound_frac": 1e-6})
    if kind == "near-lbfgs":
        opts["ipopt.hessian_approximation"] = "limited-memory"
    return opts


def solve_start(
    problem: Problem,
    guess: Trajectory,
    options: SolverOptions,
    budget: Budget | None = None,
    *,
    grid: Grid | None = None,
    schedule: list[tuple[float, float]] | None = None,
    near: bool = False,
) -> StartOutcome:
    """Run the continuation from `guess` on `grid` (default: the coarse grid), each IPOPT call on `budget`
    (default: a multistart start's, `options.start`).

    near: the guess is already close to an optimum (first stage with a small barrier)."""
    grid = grid or options.grid
    budget = budget or options.start
    tc = transcription(problem.actuator, grid)
    nlp = tc.nlp
    params = problem.params
    lbx, ubx = tc.bounds(params, fix_k=problem.fix_k, fix_nr=problem.fix_nr)
    w = np.clip(tc.pack(guess, params.T_mmax), lbx, ubx)
    lam = None
    t0, cpu0 = time.perf_counter(), time.process_time()
    iterations, status = 0, Status.NOT_RUN
    f = float("nan")
    pending = list(schedule or options.schedule())
    done: tuple[float, float] | None = None  # the last (sigma, alpha) solved
    splits = 0
    while pending:
        sigma, alpha = pending.pop(0)
        par = tc.parameters(params, problem.cost_fn, sigma=sigma, alpha=alpha)
        splittable = (
            done is not None and splits < budget.max_splits and time.process_time() - cpu0 < options.split_cpu_s
        )
        attempts = _attempts(
            first="near" if near else "cold",
            warm=lam is not None,
            splittable=splittable,
            budget=budget,
            options=options,
        )
        stage_options = options if not pending or options.stage_tol is None else replace(options, tol=options.stage_tol)
        for kind, call_budget in attempts:
            solver = ipopt_solver(problem.actuator, grid, kind, call_budget, stage_options)
            warm = {"lam_x0": lam[0], "lam_g0": lam[1]} if kind == "warm" else {}
            res = solver(x0=w, p=par, lbx=lbx, ubx=ubx, lbg=nlp["lbg"], ubg=nlp["ubg"], **warm)
            stats = solver.stats()
            iterations += int(stats.get("iter_count", 0))
            status = Status.of(stats.get("return_status", Status.UNKNOWN))
            if status.converged:
                break
        x_new = np.asarray(res["x"]).ravel()
        if status.converged and np.all(np.isfinite(x_new)):
            w, f, lam, done = x_new, float(res["f"]), (res["lam_x"], res["lam_g"]), (sigma, alpha)
            continue
        if splittable:
            # a step too long for the continuation: halve it (geometrically) from the last solved stage
            splits += 1
            pending[:0] = [geometric_schedule(done, (sigma, alpha), 3)[1], (sigma, alpha)]
            continue
        if np.all(np.isfinite(x_new)):
            w = x_new  # the failed stage's last iterate (reported as unconverged); later stages are not run
        else:
            status = Status.NON_FINITE
        break
    converged = status.converged
    record = StartRecord(
        guess.origin,
        status,
        converged,
        f if converged else float("nan"),
        iterations,
        round(time.perf_counter() - t0, 3),
        grid.intervals,
    )
    traj = tc.unpack_numeric(w, params.T_mmax, guess.origin, params.bounds) if np.all(np.isfinite(w)) else None
    return StartOutcome(problem.name, record, traj, grid)


def polish(problem: Problem, coarse: Trajectory, options: SolverOptions, *, long: bool = False) -> StartOutcome:
    """Re-solve a coarse optimum on the fine grid, ending at the paper's smoothing.

    long: on the long polish's budget (`SolverOptions.long_polish`), for a problem whose
    ordinary polishes all stopped at their limits. Off by default: it rescued ballscrew SEA C_mech on a loaded
    machine (about 2400 iterations, 120 s CPU per call) but not SEA C_mech at n_l = 139, and on the knee
    problems it can add up to 9 x 120 s CPU per problem; with CPU-time limits on an idle machine the ordinary
    polish converged ballscrew SEA C_mech by itself.
    """
    schedule = options.polish_schedule(friction=problem.params.transmission.friction)
    step = Step.LONG_POLISH if long else Step.POLISH
    budget = options.long_polish if long else options.polish
    if problem.actuator in options.unscaled_polish:  # see SolverOptions
        options = replace(options, mumps_permuting_scaling=False)
        budget = replace(budget, max_step_iter=options.unscaled_step_max_iter)
    return solve_start(
        problem,
        replace(coarse, origin=coarse.origin.then(step)),
        options,
        budget,
        grid=options.fine_grid,
        schedule=schedule,
        near=True,
    )


def release(
    problem: Problem, design: Trajectory, grid: Grid, options: SolverOptions, *, hold: bool = False
) -> StartOutcome:
    """Solve `problem` (k, n_r free) from a converged optimum `design` on its `grid`: one IPOPT call at the
    paper's smoothing, on the release's budget (`SolverOptions.release`: its L-BFGS restart if the exact-Hessian
    call fails).

    `design` is the optimum of the same problem with k and n_r held, or (hold True) a sibling's optimum
    (another cost function) or the problem's own optimum on another grid, which is first re-solved for this
    problem on `grid` with its k and n_r held (one more such call) and released from there; the record sums
    both calls.

    Why: it is the fallback for a problem whose own multistart does not converge. The case that needs it is
    ballscrew SEA C_mech without the motor-side velocity scaling of the NLP (`collocation.MOTOR_VELOCITY_SCALE`;
    with it, both SEA C_mech problems converge in their multistart): every polish of ballscrew SEA C_mech
    stopped at its CPU limit (the alpha continuation on the fine grid lost the branch where the motor sticks
    and slips), while the same problem with the design held at the paper's (k, n) converged; set free from
    that optimum it converged in about 1400 iterations (0.0903, against 0.0971 held). Released from the SEA
    C_el optimum directly it did not converge; held at the SEA C_el design first (0.0893, by the L-BFGS
    restart: the exact-Hessian call alone stopped at its CPU limit after 356 iterations), then released, it
    did (0.0880)."""

    def one_call(p: Problem, start: Trajectory, step: Step) -> StartOutcome:
        schedule = [(options.sigma, options.alpha)]
        start = replace(start, origin=start.origin.then(step))
        return solve_start(p, start, options, options.release, grid=grid, schedule=schedule, near=True)

    first = None
    if hold:
        first = one_call(replace(problem, fix_k=design.k, fix_nr=design.n_r), design, Step.HOLD)
        if not first.record.converged or first.trajectory is None:
            return StartOutcome(problem.name, first.record, None)
        design = first.trajectory
    out = one_call(problem, design, Step.RELEASE)
    if first is None:
        return out
    r, f = out.record, first.record
    return replace(out, record=replace(r, iterations=r.iterations + f.iterations, wall_s=round(r.wall_s + f.wall_s, 3)))


def finish(
    problem: Problem, outcome: StartOutcome, options: SolverOptions, starts: Iterable[StartRecord], solve_s: float
) -> Solution:
    """The Solution of a polished outcome: costs and books evaluated on its own grid."""
    ran_on = tuple(outcome.record.grid)
    grid = outcome.grid or next((g for g in (options.fine_grid, options.grid) if g.intervals == ran_on), Grid(ran_on))
    tc = transcription(problem.actuator, grid)
    traj = outcome.trajectory
    params = problem.params.with_design(traj.k, traj.n_r)
    smoothed, exact, books = tc.evaluate(traj, params, alpha=options.alpha, sigma=options.sigma)
    return with_violation(
        Solution(
            problem,
            traj,
            grid,
            smoothed,
            exact,
            books,
            outcome.record.converged,
            outcome.record.status,
            options.sigma,
            options.alpha,
            tuple(starts),
            round(solve_s, 3),
            versions(),
        )
    )


def with_violation(solution: Solution) -> Solution:
    """The solution with its constraint violation computed where it is not known (a new solution, or a file
    from before the field)."""
    if not math.isnan(solution.max_violation):
        return solution
    p = solution.problem
    tc = transcription(p.actuator, solution.grid)
    violation = tc.violation(solution.trajectory, p.params, alpha=solution.alpha, fix_k=p.fix_k, fix_nr=p.fix_nr)
    return replace(solution, max_violation=violation)


def versions() -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": platform.python_version(), "casadi": ca.__version__, "numpy": np.__version__}
    try:
        out["mjhop"] = version("mjhop")
    except PackageNotFoundError:
        out["mjhop"] = "unknown"
    return out
