"""Multi-start, smoothing-continuation optimisation of hop problems with CasADi + IPOPT.

One start: a guess is packed onto the coarse grid and solved through a geometric continuation of the
smoothing (sigma from `sigma_start` to the paper's 0.001, alpha from `alpha_start` to 100), each stage
warm-started from the previous one's primal and dual solution. Only the last stage's IPOPT status
counts. A problem's best converged start is then re-solved ("polished") on the fine grid, which is
what gets reported; a problem whose polish does not converge is marked unconverged, never an optimum.

`solve_many` runs rounds over many problems in parallel (local processes): cold starts, warm starts from
the best coarse optima of neighbouring problems (same actuator; other cost function or transmission),
then the polish. The library stays quiet: progress goes to a callback.
"""

from __future__ import annotations

import concurrent.futures as cf
import math
import multiprocessing as mp
import platform
import time
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, replace

import casadi as ca
import numpy as np

from mjhop.model.dynamics import PAPER_ALPHA, PAPER_SIGMA
from mjhop.model.params import ParameterError
from mjhop.model.problem import Problem
from mjhop.model.trajectory import Grid, Trajectory
from mjhop.ocp import guesses
from mjhop.ocp.collocation import Transcription
from mjhop.solution import Solution, StartRecord

CONVERGED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
NOT_POLISHED = "not polished (coarse grid only)"
LINEAR_SOLVERS = ("mumps", "spral", "ma27", "ma57", "ma77", "ma86", "ma97", "pardiso", "pardisomkl")
"""IPOPT's sparse linear solvers. The casadi wheel ships mumps and spral; on the knee polish spral took about
3x mumps's time per iteration, so mumps is the default. The HSL ones (ma27-ma97) are loaded at run time from
libhsl.so on the library path (not redistributable, so not installed here; about half of a coarse IPOPT
iteration is MUMPS's factorisation, see BENCHMARKS.md)."""


def check_linear_solver(name: str) -> None:
    """Raise ValueError unless IPOPT can use the linear solver `name` (one of LINEAR_SOLVERS, as
    `SolverOptions` checks) here: it solves a two-variable NLP with it, since a solver IPOPT cannot load fails
    every solve with Invalid_Option and the study would fail whole."""
    x = ca.SX.sym("x", 2)
    opts = {"ipopt.linear_solver": name, "ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False}
    try:
        probe = ca.nlpsol("probe", "ipopt", {"x": x, "f": ca.sumsqr(x - 1), "g": x[0] + x[1]}, opts)
        probe(x0=[0, 0], lbg=0, ubg=1)
        status = probe.stats()["return_status"]
    except RuntimeError as exc:
        status = str(exc).splitlines()[-1]
    if status not in CONVERGED:
        raise ParameterError(
            f"linear solver {name!r} is not available to IPOPT here ({status}): the HSL solvers need HSL's "
            "libhsl.so on LD_LIBRARY_PATH, pardiso the Pardiso library; mumps (the default) always works"
        )


@dataclass(frozen=True)
class SolverOptions:
    """How hard and how finely to search.

    grid / fine_grid: multistart and reporting meshes. The multistart runs `stages` geometric
    continuation steps from (sigma_start, alpha_start) to (sigma, coarse_alpha); the polish on the
    fine grid then raises alpha geometrically to the paper's `alpha` in `polish_stages` steps. The
    coarse grid cannot resolve the alpha = 100 friction sign (it acts as a damper of order 1e4-1e5 at
    zero motor speed), the fine grid can. max_iter: IPOPT iterations per stage; max_cpu_s: CPU-time
    limit of one IPOPT call [s] (CPU, not wall-clock, time: on a loaded machine a wall-clock limit cut the
    same start short that converges on an idle one); starts: cold starts per problem; polish_candidates:
    distinct coarse optima re-solved on the fine grid; extra_polishes: at most this many more, one at a
    time, while the best polished cost exceeds the next unpolished coarse optimum's by extra_polish_margin
    (a coarse optimum can be an artefact of the coarse grid: frictionless SEA C_mech at apex 1.6 reached
    0.204 at k = 1000 on the coarse grid and 1.098 on the fine one, from either of its two candidates).
    lbfgs_fallback, max_splits: what a failed stage tries next (halving the continuation step from the
    last solved stage, at most max_splits times per start and only while the start has used less than
    split_cpu_s of CPU time; then an L-BFGS restart); the polish uses polish_lbfgs_fallback and
    polish_max_splits, the multistart neither.
    """

    grid: Grid = Grid((24, 20, 24))
    fine_grid: Grid = Grid((48, 40, 48))
    stages: int = 12
    sigma_start: float = 0.05
    alpha_start: float = 0.1
    coarse_alpha: float = 10.0
    polish_stages: int = 5
    polish_sigma_stages: int = 4
    sigma: float = PAPER_SIGMA
    alpha: float = PAPER_ALPHA
    max_iter: int = 500
    max_cpu_s: float = 10.0  # a full run's converged starts took at most 16 s over all 12 stages
    cold_max_cpu_s: float = 10.0  # the first, cold call of a start (see _attempts)
    polish_max_iter: int = 800
    polish_max_cpu_s: float = 15.0
    long_polish_max_iter: int = 3000  # a second, longer polish for a problem whose polishes all failed
    long_polish_max_cpu_s: float = 0.0  # CPU s per IPOPT call of the long polish; 0: none (see polish())
    release_max_iter: int = 5000  # the release of a held design (see release())
    release_max_cpu_s: float = 300.0  # its CPU s per IPOPT call; 0: no release
    release_siblings: bool = False  # release from siblings' optima too, each held first (see release())
    refine_grid: Grid | None = Grid((72, 60, 72))  # the accuracy refinement's mesh (see refine_many); None: none
    tol: float = 1e-8
    starts: int = 8
    polish_candidates: int = 2
    extra_polishes: int = 3  # further candidates polished where the polish lost its coarse basin (_rounds)
    extra_polish_margin: float = 0.1
    sharp_alpha_start: float = 10.0
    sharp_min_efficiency: float = 0.8  # odd cold starts take the sharp path only above this eps_max (see _sharp)
    lbfgs_fallback: bool = False  # a failed stage is retried with a limited-memory Hessian (see _attempts)
    max_splits: int = 0  # a failed continuation step is halved at most this often per start
    polish_lbfgs_fallback: bool = True
    polish_max_splits: int = 10
    linear_solver: str = "mumps"  # IPOPT's linear solver, one of LINEAR_SOLVERS
    step_max_cpu_s: float = 12.0  # CPU s of a warm-started step that may still be halved (see _attempts)
    split_cpu_s: float = 180.0  # no more halving once a start has used this much CPU time [s]

    def __post_init__(self) -> None:
        if self.starts < 1 or self.stages < 1 or self.polish_stages < 1:
            raise ParameterError("SolverOptions: starts, stages and polish_stages must be at least 1")
        if self.linear_solver not in LINEAR_SOLVERS:
            raise ParameterError(
                f"SolverOptions.linear_solver = {self.linear_solver!r}: use one of {', '.join(LINEAR_SOLVERS)}"
                " (all but mumps and spral need the HSL or Pardiso libraries installed)"
            )
        limits = {
            "max_cpu_s": self.max_cpu_s,
            "polish_max_cpu_s": self.polish_max_cpu_s,
            "step_max_cpu_s": self.step_max_cpu_s,
            "cold_max_cpu_s": self.cold_max_cpu_s,
        }
        if not self.release_max_cpu_s >= 0 or self.release_max_iter < 1:
            raise ParameterError(
                f"SolverOptions: release_max_cpu_s = {self.release_max_cpu_s!r} needs 0 (no release) "
                f"or more, release_max_iter = {self.release_max_iter!r} at least 1"
            )
        for name, value in limits.items():
            if not value > 0:
                raise ParameterError(f"SolverOptions.{name} = {value!r}: IPOPT needs a CPU-time limit above 0 s")
        if not self.split_cpu_s >= 0:
            raise ParameterError(f"SolverOptions.split_cpu_s = {self.split_cpu_s!r}: use 0 (no halving) or more")
        if self.max_splits < 0 or self.polish_max_splits < 0:
            raise ParameterError("SolverOptions: max_splits and polish_max_splits must be at least 0")
        if not 0.0 <= self.sharp_min_efficiency <= 1.0:
            raise ParameterError(
                f"SolverOptions.sharp_min_efficiency = {self.sharp_min_efficiency!r}: a gearbox "
                "efficiency, between 0 (every odd cold start sharp) and 1 (only frictionless ones)"
            )
        if self.extra_polishes < 0 or not self.extra_polish_margin >= 0:
            raise ParameterError("SolverOptions: extra_polishes and extra_polish_margin must be at least 0")

    def schedule(self, *, sharp: bool = False) -> list[tuple[float, float]]:
        """(sigma, alpha) of each multistart continuation stage.

        sharp: start alpha at `sharp_alpha_start` instead of `alpha_start`. The path matters: a gently
        smoothed friction sign steers some problems (ballscrew PEA C_mech) away from the clamping basin,
        a sharp one is harder to converge with much friction (knee). Cold starts alternate the two where the
        friction is small (`_sharp`)."""
        a0 = self.sharp_alpha_start if sharp else self.alpha_start
        return _geometric((self.sigma_start, min(a0, self.coarse_alpha)), (self.sigma, self.coarse_alpha), self.stages)

    def for_polish(self, *, long: bool = False) -> SolverOptions:
        """The same options with the polish's (or the long polish's) iteration and time budget per IPOPT call,
        and the polish's fallbacks for a failed stage (L-BFGS, step halving). The multistart goes without
        them: a start that fails is one of many, and each fallback can cost up to max_cpu_s again."""
        budget = (
            (self.long_polish_max_iter, self.long_polish_max_cpu_s)
            if long
            else (self.polish_max_iter, self.polish_max_cpu_s)
        )
        return replace(
            self,
            max_iter=budget[0],
            max_cpu_s=budget[1],
            lbfgs_fallback=self.polish_lbfgs_fallback,
            max_splits=self.polish_max_splits,
        )

    def polish_schedule(self, *, friction: bool = True) -> list[tuple[float, float]]:
        """(sigma, alpha) of the fine-grid stages: the last `polish_sigma_stages` of the multistart
        schedule again (starting a fine grid at the sharpest sigma lets IPOPT leave the basin: ballscrew
        PEA C_mech went 0.18 -> 0.26), then alpha raised to the paper's value. Without gear friction
        alpha plays no part and the alpha stages are skipped."""
        tail = self.schedule()[-self.polish_sigma_stages :]
        if not friction:
            return tail
        return tail + _geometric((self.sigma, self.coarse_alpha), (self.sigma, self.alpha), self.polish_stages)[1:]


def _geometric(start: tuple[float, float], end: tuple[float, float], n: int) -> list[tuple[float, float]]:
    if n == 1:
        return [end]
    sig = np.geomspace(start[0], end[0], n)
    alp = np.geomspace(start[1], end[1], n)
    return [(float(a), float(b)) for a, b in zip(sig, alp, strict=True)]


@dataclass(frozen=True)
class StartOutcome:
    """A start's record and, if IPOPT returned one, its final trajectory (on the grid it ran on)."""

    problem: str
    record: StartRecord
    trajectory: Trajectory | None


# --------------------------------------------------------------------------------------------------
# IPOPT solvers, built once per process for each (actuator, grid, warm).

_TRANSCRIPTIONS: dict[tuple, Transcription] = {}
_SOLVERS: dict[tuple, ca.Function] = {}


def transcription(actuator: str, grid: Grid) -> Transcription:
    key = (actuator, grid)
    if key not in _TRANSCRIPTIONS:
        _TRANSCRIPTIONS[key] = Transcription(actuator, grid)
    return _TRANSCRIPTIONS[key]


def _attempts(*, first: str, warm: bool, splittable: bool, options: SolverOptions) -> list[tuple[str, SolverOptions]]:
    """The (solver kind, options) one continuation stage tries, in order, until one converges.

    A primal-dual warm start from the previous stage, then a restart from its primal point (which may
    jump to another branch: ballscrew SEA C_el's polish reached its optimum that way). While the step may
    still be halved (`splittable`), that is all, on the short `step_max_cpu_s` budget: halving a step and
    warm-starting again costs a fraction of a second, waiting out a failing attempt up to max_cpu_s (knee
    PEA C_el's polish: 6 failed attempts of 15-22 s each, every success under 2 s). Otherwise, at the full
    budget, a third restart uses a quasi-Newton (L-BFGS) Hessian. It exists for the sharp friction sign:
    at alpha >= 30 on the knee the exact Hessian (alpha^2 n^2 curvature where the motor creeps) is so
    indefinite that IPOPT's inertia correction stalls (knee PEA C_el at alpha 56: unconverged after 16 s
    CPU) while L-BFGS converges from the same point in 1.8 s. L-BFGS alone is no substitute: from the
    first fine stage on it needs hundreds of iterations per stage.

    The first call of a cold start gets at most `cold_max_cpu_s`. Where a cold start fails, it fails there,
    stalled (every one of the 23 failed cold starts of the six knee problems: 22-305 iterations in the 10 s
    of max_cpu_s, against 12-20 ms per iteration in a healthy call), but a shorter budget is not safe: at 6 s
    the longest first call of a converging knee start (5.6 s) fitted, while ballscrew SEA C_therm's cold start
    7 (417 healthy iterations, 5.8-8.7 s of CPU depending on the machine's speed that day) was cut in a full
    run; so the default is max_cpu_s."""
    if first == "cold" and not warm:
        options = replace(options, max_cpu_s=min(options.max_cpu_s, options.cold_max_cpu_s))
    kinds = ["warm", "near"] if warm else [first]
    if warm and splittable:
        short = replace(options, max_cpu_s=min(options.step_max_cpu_s, options.max_cpu_s))
        return [(kind, short) for kind in kinds]
    if options.lbfgs_fallback:
        kinds.append("near-lbfgs")
    return [(kind, options) for kind in kinds]


def _solver(actuator: str, grid: Grid, kind: str, options: SolverOptions) -> ca.Function:
    """kind: "cold" (adaptive barrier from scratch), "warm" (primal-dual warm start), "near" (primal
    point close to an optimum, e.g. interpolated from a coarser grid: small initial barrier) or
    "near-lbfgs" (the same with a limited-memory Hessian approximation)."""
    warm = kind == "warm"
    key = (actuator, grid, kind, options.max_iter, options.tol, options.max_cpu_s, options.linear_solver)
    if key not in _SOLVERS:
        opts = {
            "ipopt.print_level": 0,
            "print_time": False,
            "ipopt.sb": "yes",
            "ipopt.max_iter": options.max_iter,
            "ipopt.tol": options.tol,
            "ipopt.max_cpu_time": options.max_cpu_s,
            "ipopt.linear_solver": options.linear_solver,
            # near an optimum with the exact Hessian, the adaptive barrier raises mu and leaves the basin (knee
            # PEA C_el: 1 s per iteration, unconverged after 30 s; monotone: 0.27 s); with L-BFGS it is the
            # other way round (12 s unconverged vs 1.7 s)
            "ipopt.mu_strategy": "adaptive" if kind in ("cold", "near-lbfgs") else "monotone",
        }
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
            opts.update({"ipopt.mu_init": 1e-4, "ipopt.bound_push": 1e-6, "ipopt.bound_frac": 1e-6})
        if kind == "near-lbfgs":
            opts["ipopt.hessian_approximation"] = "limited-memory"
        _SOLVERS[key] = ca.nlpsol(f"hop_{actuator}", "ipopt", transcription(actuator, grid).nlp["nlp"], opts)
    return _SOLVERS[key]


# --------------------------------------------------------------------------------------------------
# One start.


def solve_start(
    problem: Problem,
    guess: Trajectory,
    options: SolverOptions,
    *,
    grid: Grid | None = None,
    schedule: list[tuple[float, float]] | None = None,
    near: bool = False,
) -> StartOutcome:
    """Run the continuation from `guess` on `grid` (default: the coarse grid).

    near: the guess is already close to an optimum (first stage with a small barrier)."""
    grid = grid or options.grid
    tc = transcription(problem.actuator, grid)
    nlp = tc.nlp
    params = problem.params
    lbx, ubx = tc.bounds(params, fix_k=problem.fix_k, fix_nr=problem.fix_nr)
    w = np.clip(tc.pack(guess, params.T_mmax), lbx, ubx)
    lam = None
    t0, cpu0 = time.perf_counter(), time.process_time()
    iterations, status = 0, "not run"
    f = float("nan")
    pending = list(schedule or options.schedule())
    done: tuple[float, float] | None = None  # the last (sigma, alpha) solved
    splits = 0
    while pending:
        sigma, alpha = pending.pop(0)
        par = tc.parameters(params, problem.cost_fn, sigma=sigma, alpha=alpha)
        splittable = (
            done is not None and splits < options.max_splits and time.process_time() - cpu0 < options.split_cpu_s
        )
        attempts = _attempts(
            first="near" if near else "cold", warm=lam is not None, splittable=splittable, options=options
        )
        for kind, call_options in attempts:
            solver = _solver(problem.actuator, grid, kind, call_options)
            warm = {"lam_x0": lam[0], "lam_g0": lam[1]} if kind == "warm" else {}
            res = solver(x0=w, p=par, lbx=lbx, ubx=ubx, lbg=nlp["lbg"], ubg=nlp["ubg"], **warm)
            stats = solver.stats()
            iterations += int(stats.get("iter_count", 0))
            status = str(stats.get("return_status", "unknown"))
            if status in CONVERGED:
                break
        x_new = np.asarray(res["x"]).ravel()
        if status in CONVERGED and np.all(np.isfinite(x_new)):
            w, f, lam, done = x_new, float(res["f"]), (res["lam_x"], res["lam_g"]), (sigma, alpha)
            continue
        if splittable:
            # a step too long for the continuation: halve it (geometrically) from the last solved stage
            splits += 1
            pending[:0] = [_geometric(done, (sigma, alpha), 3)[1], (sigma, alpha)]
            continue
        if np.all(np.isfinite(x_new)):
            w = x_new  # the failed stage's last iterate (reported as unconverged); later stages are not run
        else:
            status = "non-finite iterate"
        break
    converged = status in CONVERGED
    record = StartRecord(
        guess.label,
        status,
        converged,
        f if converged else float("nan"),
        iterations,
        round(time.perf_counter() - t0, 3),
        grid.intervals,
    )
    traj = tc.unpack_numeric(w, params.T_mmax, guess.label, params.bounds) if np.all(np.isfinite(w)) else None
    return StartOutcome(problem.name, record, traj)


def adapt(traj: Trajectory, source_nl: float, problem: Problem, label: str) -> Trajectory:
    """A trajectory of another problem as a guess for `problem`: same overall ratio n where the
    n_r bounds allow, and the torque rescaled so the motor's output force is unchanged."""
    bd = problem.params.bounds
    n = traj.n_r * source_nl
    n_r = float(np.clip(n / problem.params.transmission.n_l, *bd.n_r))
    n_new = n_r * problem.params.transmission.n_l
    k = float(np.clip(traj.k, *bd.k))
    return replace(traj, k=k, n_r=n_r, control_T=traj.control_T * n / n_new, label=label)


def warm_guesses(problem: Problem, sources: dict[str, Solution], *, related_only: bool) -> list[Trajectory]:
    """Converged solutions of other problems of the same actuator, adapted as guesses for `problem`.

    related_only: keep only those sharing the cost function or the transmission (the neighbours)."""
    return [
        adapt(s.trajectory, s.problem.params.transmission.n_l, problem, f"warm[{name}]")
        for name, s in sources.items()
        if s.converged
        and s.problem.actuator == problem.actuator
        and s.problem.name != problem.name
        and (not related_only or s.problem.cost_fn == problem.cost_fn or s.problem.transmission == problem.transmission)
    ]


def cold_guesses(problem: Problem, count: int) -> list[Trajectory]:
    """The strategy-covering cold starts of a problem (fixed designs override the spec's)."""
    specs = guesses.default_specs(problem.actuator, problem.params.transmission.n_l, count)
    out = []
    for spec in specs:
        if problem.fix_k is not None or problem.fix_nr is not None:
            spec = guesses.GuessSpec(
                spec.strategy, problem.fix_k or spec.k, problem.fix_nr or spec.n_r, spec.l_touchdown
            )
        out.append(guesses.build(problem.actuator, problem.params, spec))
    return out


def polish(problem: Problem, coarse: Trajectory, options: SolverOptions, *, long: bool = False) -> StartOutcome:
    """Re-solve a coarse optimum on the fine grid, ending at the paper's smoothing.

    long: with the long polish's budget (`long_polish_max_iter`, `long_polish_max_cpu_s`), for a problem whose
    ordinary polishes all stopped at their limits. Off by default: it rescued ballscrew SEA C_mech on a loaded
    machine (about 2400 iterations, 120 s CPU per call) but not SEA C_mech at n_l = 139, and on the knee
    problems it can add up to 9 x 120 s CPU per problem; with CPU-time limits on an idle machine the ordinary
    polish converged ballscrew SEA C_mech by itself.
    """
    schedule = options.polish_schedule(friction=problem.params.transmission.friction)
    label = f"{'long-polish' if long else 'polish'}[{coarse.label}]"
    return solve_start(
        problem,
        replace(coarse, label=label),
        options.for_polish(long=long),
        grid=options.fine_grid,
        schedule=schedule,
        near=True,
    )


def release(
    problem: Problem, design: Trajectory, grid: Grid, options: SolverOptions, *, hold: bool = False
) -> StartOutcome:
    """Solve `problem` (k, n_r free) from a converged optimum `design` on its `grid`: one IPOPT call at the
    paper's smoothing, on the release budget (`release_max_iter`, `release_max_cpu_s`), and, if it fails,
    the polish's L-BFGS restart (`polish_lbfgs_fallback`) on the same budget.

    `design` is the optimum of the same problem with k and n_r held, or (hold True) a sibling's optimum
    (another cost function) or the problem's own optimum on another grid, which is first re-solved for this
    problem on `grid` with its k and n_r held (one more such call) and released from there; the record sums
    both calls.

    Why (measured before the SEA's motor-side velocity was scaled in the NLP, see
    `collocation.MOTOR_VELOCITY_SCALE`; since then both SEA C_mech problems converge in their own multistart
    and the release stays as the fallback for a problem that does not): every polish of ballscrew SEA C_mech
    stopped at its CPU limit (the alpha continuation on the fine grid lost the branch where the motor sticks
    and slips), while the same problem with the design held at the paper's (k, n) converged; set free from
    that optimum it converged in about 1400 iterations (0.0903, against 0.0971 held). Released from the SEA
    C_el optimum directly it did not converge; held at the SEA C_el design first (0.0893, by the L-BFGS
    restart: the exact-Hessian call alone stopped at its CPU limit after 356 iterations), then released, it
    did (0.0880)."""
    budget = replace(
        options,
        max_iter=options.release_max_iter,
        max_cpu_s=options.release_max_cpu_s,
        lbfgs_fallback=options.polish_lbfgs_fallback,
        max_splits=0,
    )
    schedule = [(options.sigma, options.alpha)]
    first = None
    if hold:
        held = replace(problem, fix_k=design.k, fix_nr=design.n_r)
        first = solve_start(
            held, replace(design, label=f"hold[{design.label}]"), budget, grid=grid, schedule=schedule, near=True
        )
        if not first.record.converged or first.trajectory is None:
            return StartOutcome(problem.name, first.record, None)
        design = first.trajectory
    out = solve_start(
        problem, replace(design, label=f"release[{design.label}]"), budget, grid=grid, schedule=schedule, near=True
    )
    if first is None:
        return out
    r, f = out.record, first.record
    return replace(out, record=replace(r, iterations=r.iterations + f.iterations, wall_s=round(r.wall_s + f.wall_s, 3)))


def release_sources(solution: Solution, designs: Iterable[Solution], *, siblings: bool) -> list[tuple[Solution, bool]]:
    """What an unconverged free problem can be released from, as (design, hold) pairs (see `release`): the
    cheapest converged optimum of the same problem (actuator, cost function, parameters, smoothing) with its
    design held; with `siblings`, also every converged free optimum of another cost function (hold True)."""
    if solution.converged or solution.problem.is_fixed:
        return []
    p = solution.problem
    ok = [d for d in designs if d.converged and d.name != solution.name and _admissible(d, solution)]
    held = [d for d in ok if d.problem.is_fixed and d.problem.cost_fn == p.cost_fn]
    out = [(min(held, key=lambda d: d.cost), False)] if held else []
    if siblings:
        out += [(d, True) for d in ok if not d.problem.is_fixed and d.problem.cost_fn != p.cost_fn]
    return out


def release_many(
    solutions: dict[str, Solution],
    designs: Iterable[Solution],
    options: SolverOptions,
    *,
    jobs: int = 1,
    pool: cf.Executor | None = None,
    progress: Progress | None = None,
) -> dict[str, Solution]:
    """Each unconverged free solution released from its `release_sources` (siblings as
    `options.release_siblings` says; in parallel, on `pool` or `jobs` local processes); the cheapest converged
    release replaces the solution, and every attempt joins its record. Returns {name: solution} for the
    solutions that were tried."""
    if options.release_max_cpu_s <= 0:
        return {}
    designs = list(designs)
    tasks = [
        _Task("release", s.problem, d.trajectory, options, grid=d.grid, hold=hold)
        for s in solutions.values()
        for d, hold in release_sources(s, designs, siblings=options.release_siblings)
    ]
    if not tasks:
        return {}
    t0 = time.perf_counter()
    with open_pool(min(jobs, len(tasks)), pool) as workers:
        outcomes = _group(_map(tasks, workers, "release", progress))
    out = {}
    for name, got in outcomes.items():
        old = solutions[name]
        starts = (*old.starts, *(o.record for o in got))
        solve_s = old.solve_s + time.perf_counter() - t0
        best = _ranked(got)
        out[name] = (
            finish(old.problem, best[0], options, starts, solve_s)
            if best
            else replace(old, starts=starts, solve_s=round(solve_s, 3))
        )
    return out


def refine_many(
    solutions: Iterable[Solution],
    options: SolverOptions,
    *,
    jobs: int = 1,
    pool: cf.Executor | None = None,
    progress: Progress | None = None,
) -> dict[str, Solution]:
    """Each converged solution solved again from itself on the finer mesh `options.refine_grid` (one IPOPT
    call at the paper's smoothing on the release budget, see `release`, with k and n_r free); where that
    fails, once more with its own k and n_r held first on the finer mesh and then set free (`release` with
    hold). Returns {name: refined solution, its record grown by the attempts} for those that converged
    there; one that did not is left out (the caller keeps the solution as it was).

    Why: where the motor sticks and slips (SEA with gear friction) an optimum on the 48/40/48 polish grid
    can miss the accuracy requirement of its re-integration (ballscrew SEA C_mech: cost -7.1e-3 against
    0.5 %); re-solved on 72/60/72 it converged in 74 iterations (6 s) with a cost error of -4.4e-3. The
    sweep's knee SEA C_therm at n_l = 2 (apex -1.004e-3) did not converge directly (CPU limit at 150 and
    300 s); held first, then set free, it converged (2540 iterations, 396 s): 0.5772, apex -5.6e-4."""
    solutions = [s for s in solutions if s.converged]
    if options.refine_grid is None or options.release_max_cpu_s <= 0 or not solutions:
        return {}
    tasks = [
        _Task(
            "release",
            s.problem,
            replace(s.trajectory, label=f"refine[{s.trajectory.label}]"),
            options,
            grid=options.refine_grid,
        )
        for s in solutions
    ]
    t0 = time.perf_counter()
    with open_pool(min(jobs, len(tasks)), pool) as workers:
        outcomes = [[o] for o in _map(tasks, workers, "accuracy refinement", progress)]
        failed = [i for i, (o,) in enumerate(outcomes) if not (o.record.converged and o.trajectory is not None)]
        held = [replace(tasks[i], hold=True) for i in failed]
        for i, o in zip(
            failed, _map(held, workers, "accuracy refinement, held first", progress) if held else [], strict=True
        ):
            outcomes[i].append(o)
    out = {}
    for old, got in zip(solutions, outcomes, strict=True):
        last = got[-1]
        if last.record.converged and last.trajectory is not None:
            solve_s = old.solve_s + time.perf_counter() - t0
            out[old.name] = finish(old.problem, last, options, (*old.starts, *(o.record for o in got)), solve_s)
    return out


def chain_many(
    solutions: dict[str, Solution],
    targets: Iterable[str],
    options: SolverOptions,
    *,
    jobs: int = 1,
    pool: cf.Executor | None = None,
    progress: Progress | None = None,
) -> dict[str, Solution]:
    """Each converged target (a key of `solutions`) solved once more from the other converged solutions of
    its actuator that share its cost function or transmission (`warm_guesses`; these warm starts alone);
    a coarse optimum its record shows polished already is not polished again (`polished_coarse_costs`).
    Returns {key: the cheaper of its old and new optimum, with both records} for the targets tried.

    Why: the multistart's neighbour round starts from the neighbours' coarse-grid optima, while a
    neighbour's polished optimum can lie in a cheaper basin (ballscrew SEA C_el: 0.2186 from the
    frictionless SEA C_el optimum, against 0.2268 from the multistart; the sweep's knee SEA C_el at n_l = 2:
    1.0788 from its SEA C_mech optimum, against 1.0914)."""
    todo = {key: solutions[key] for key in targets if solutions[key].converged}
    warm = {s.name: warm_guesses(s.problem, solutions, related_only=True) for s in todo.values()}
    todo = {key: s for key, s in todo.items() if warm[s.name]}
    if not todo:
        return {}
    polished = {s.name: polished_coarse_costs(s, options.grid) for s in todo.values()}
    again = solve_many(
        [s.problem for s in todo.values()],
        options,
        jobs=jobs,
        pool=pool,
        progress=progress,
        warm=warm,
        warm_only=True,
        polished_before=polished,
    )
    out = {}
    for key, old in todo.items():
        new = again.get(old.name)
        if new is None:
            continue
        better = new.converged and new.cost < old.cost * (1 - 1e-6)  # not the same optimum found again
        kept = new if better else old
        out[key] = replace(kept, starts=(*old.starts, *new.starts), solve_s=round(old.solve_s + new.solve_s, 3))
    return out


def finish(
    problem: Problem, outcome: StartOutcome, options: SolverOptions, starts: Iterable[StartRecord], solve_s: float
) -> Solution:
    """The Solution of a polished outcome: costs and books evaluated on its own grid."""
    ran_on = tuple(outcome.record.grid)
    grid = next((g for g in (options.fine_grid, options.grid) if g.intervals == ran_on), Grid(ran_on))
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


def best_feasible(solution: Solution, others: Iterable[Solution]) -> Solution:
    """For a problem whose optimum did not converge, the cheapest feasible design known: its own best attempt
    if that is feasible, or the converged optimum of a sibling problem (same actuator, parameters and
    smoothing; another cost function, or the same problem with k and n_r held), which satisfies this
    problem's constraints because only the objective differs or the design was restricted (`_admissible`).
    The result stays `converged` False with the problem's own status and starts; its trajectory's label
    names where it came from. A converged solution is returned as is.

    Why: knee SEA C_mech's attempt (1.33, constraint violation 4e-2) is not even a hop, while the converged
    knee SEA C_el optimum costs 0.445 in C_mech; the optimum costs at most that."""
    if solution.converged:
        return solution
    solution = with_violation(solution)
    candidates = [solution] if solution.feasible else []
    for other in others:
        if not (other.converged and other.name != solution.name and _admissible(other, solution)):
            continue
        other = with_violation(other)
        if other.feasible:
            label = f"feasible[{other.name}]"
            candidates.append(
                replace(
                    other,
                    problem=solution.problem,
                    trajectory=replace(other.trajectory, label=label),
                    converged=False,
                    status=solution.status,
                    starts=solution.starts,
                    solve_s=solution.solve_s,
                )
            )
    return min(candidates, key=lambda s: s.cost, default=solution)


def with_violation(solution: Solution) -> Solution:
    """The solution with its constraint violation computed where it is not known (a new solution, or a file
    from before the field)."""
    if not math.isnan(solution.max_violation):
        return solution
    p = solution.problem
    tc = transcription(p.actuator, solution.grid)
    violation = tc.violation(solution.trajectory, p.params, alpha=solution.alpha, fix_k=p.fix_k, fix_nr=p.fix_nr)
    return replace(solution, max_violation=violation)


def _admissible(design: Solution, target: Solution) -> bool:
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


def versions() -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": platform.python_version(), "casadi": ca.__version__, "numpy": np.__version__}
    try:
        out["mjhop"] = version("mjhop")
    except PackageNotFoundError:
        out["mjhop"] = "unknown"
    return out


# --------------------------------------------------------------------------------------------------
# Many problems, in rounds, in parallel.

Progress = Callable[[str, int, int], None]
"""progress(stage, done, total)."""


@dataclass(frozen=True)
class _Task:
    kind: str  # "start", "polish", "long-polish" or "release"
    problem: Problem
    guess: Trajectory
    options: SolverOptions
    sharp: bool = False
    grid: Grid | None = None  # the release's grid (its design's)
    hold: bool = False  # the release's design is a sibling's, held first (see release())


def _run(task: _Task) -> StartOutcome:
    if task.kind == "release":
        return release(task.problem, task.guess, task.grid, task.options, hold=task.hold)
    if task.kind in ("polish", "long-polish"):
        return polish(task.problem, task.guess, task.options, long=task.kind == "long-polish")
    return solve_start(task.problem, task.guess, task.options, schedule=task.options.schedule(sharp=task.sharp))


def _map(tasks: list[_Task], pool: cf.Executor | None, stage: str, progress: Progress | None) -> list[StartOutcome]:
    """Run tasks in this process (pool None) or on a process pool; results in task order."""
    total = len(tasks)
    if progress:
        progress(stage, 0, total)
    if pool is None:
        out = []
        for i, t in enumerate(tasks):
            out.append(_run(t))
            if progress:
                progress(stage, i + 1, total)
        return out
    results: list[StartOutcome | None] = [None] * total
    futures = {pool.submit(_run, t): i for i, t in enumerate(tasks)}
    for done, fut in enumerate(cf.as_completed(futures), 1):
        results[futures[fut]] = fut.result()
        if progress:
            progress(stage, done, total)
    return results  # type: ignore[return-value]


def local_pool(jobs: int) -> cf.Executor | None:
    """A pool of `jobs` local worker processes (None for jobs <= 1: run in this process).

    Workers are spawned (not forked) so no CasADi state is shared; each builds its solvers once.
    """
    if jobs <= 1:
        return None
    return cf.ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context("spawn"))


@contextmanager
def open_pool(jobs: int, pool: cf.Executor | None = None) -> Iterator[cf.Executor | None]:
    """`pool` if one is given (left open), else a `local_pool(jobs)` shut down on leaving (pending work
    cancelled)."""
    if pool is not None:
        yield pool
        return
    own = local_pool(jobs)
    try:
        yield own
    finally:
        if own is not None:
            own.shutdown(cancel_futures=True)


def _neighbours(problem: Problem, others: Iterable[Problem]) -> list[Problem]:
    """Same actuator and design freedom; differing in exactly one of cost function or transmission."""
    out = []
    for o in others:
        if o.actuator != problem.actuator or o.name == problem.name or o.is_fixed != problem.is_fixed:
            continue
        if (o.cost_fn == problem.cost_fn) != (o.transmission == problem.transmission):
            out.append(o)
    return out


def solve_many(
    problems: list[Problem],
    options: SolverOptions | None = None,
    *,
    jobs: int = 1,
    progress: Progress | None = None,
    warm: dict[str, list[Trajectory]] | None = None,
    pool: cf.Executor | None = None,
    siblings: Iterable[Solution] = (),
    warm_only: bool = False,
    polished_before: dict[str, tuple[float, ...]] | None = None,
) -> dict[str, Solution]:
    """Solve problems with cold starts, neighbour warm starts, and a fine-grid polish.

    warm: extra guesses per problem name (e.g. the free optimum for a fixed-design problem).
    warm_only: start from the `warm` guesses alone (no cold starts, no round from the neighbours' starts).
    pool: an executor to run the starts on (e.g. a Dask client's `get_executor()`); it is left open.
    Without one, `jobs` local processes are started and shut down here.
    siblings: converged solutions solved before (e.g. loaded on resume) that may stand as feasible designs.
    polished_before: per problem name, coarse costs polished before (`polished_coarse_costs`): a start that
    reaches one of them again is not polished (a problem left with nothing to polish comes back unconverged).
    Returns {problem name: Solution}; a Solution with converged False is not an optimum: the cheapest
    feasible design known (`best_feasible`) or, if there is none, the best failed attempt.
    """
    options = options or SolverOptions()
    t0 = time.perf_counter()
    with open_pool(jobs, pool) as workers:
        outcomes, polished = _rounds(
            problems, options, workers, progress, warm or {}, cold=not warm_only, polished_before=polished_before
        )
    solutions = {}
    for p in problems:
        starts = [o.record for o in outcomes[p.name]] + [o.record for o in polished.get(p.name, [])]
        ranked = _ranked(polished.get(p.name, []))
        if ranked:
            chosen = ranked[0]
        else:  # nothing converged: keep the best attempt, labelled unconverged
            attempts = [o for o in polished.get(p.name, []) + outcomes[p.name] if o.trajectory is not None]
            if not attempts:
                continue
            chosen = attempts[0]
            if chosen not in polished.get(p.name, []):  # a coarse start, nothing polished: never an optimum
                chosen = replace(chosen, record=replace(chosen.record, converged=False, status=NOT_POLISHED))
        solutions[p.name] = finish(p, chosen, options, starts, time.perf_counter() - t0)
    designs = [*siblings, *solutions.values()]
    return {name: best_feasible(s, designs) for name, s in solutions.items()}


def _rounds(problems, options, pool, progress, warm, *, cold: bool = True, polished_before=None):
    """Cold starts, neighbour warm starts, polish (cold False: the given warm guesses and the polish only).
    Returns (coarse outcomes, polished outcomes) by name."""
    by_name = {p.name: p for p in problems}
    tasks = [
        _cold_task(p, g, options, sharp=_sharp(p, g, i, options))
        for p in problems
        for i, g in enumerate(cold_guesses(p, options.starts) if cold else [])
    ]
    tasks += [_Task("start", by_name[n], g, options) for n, gs in warm.items() if n in by_name for g in gs]
    tasks = _unique_starts(tasks)
    outcomes = {p.name: [] for p in problems}
    for name, got in _group(_map(tasks, pool, "cold starts", progress)).items():
        outcomes[name].extend(got)

    best = {n: _ranked(o) for n, o in outcomes.items()}
    tasks = []
    for p in problems if cold else []:
        for nb in _neighbours(p, problems):
            if best.get(nb.name):
                src = best[nb.name][0].trajectory
                guess = adapt(src, nb.params.transmission.n_l, p, f"warm[{nb.name}]")
                tasks.append(_Task("start", p, guess, options))
    for name, got in _group(_map(tasks, pool, "warm starts", progress)).items():
        outcomes[name].extend(got)

    known = polished_before or {}
    candidates = {
        p.name: [o for o in _ranked(outcomes[p.name]) if not _among(o.record.cost, known.get(p.name, ()))]
        for p in problems
    }
    chosen = {p.name: _polish_candidates(candidates[p.name], options.polish_candidates) for p in problems}
    tasks = [_Task("polish", p, o.trajectory, options) for p in problems for o in chosen[p.name]]
    polished = _group(_map(tasks, pool, "polish", progress))
    _polish_repeats(problems, candidates, chosen, polished, options, pool, progress)
    _polish_further(problems, candidates, polished, options, pool, progress)
    if options.long_polish_max_cpu_s > 0:
        failed = [p for p in problems if candidates[p.name] and not _ranked(polished.get(p.name, []))]
        tasks = [_Task("long-polish", p, candidates[p.name][0].trajectory, options) for p in failed]
        for name, got in _group(_map(tasks, pool, "long polish", progress)).items():
            polished.setdefault(name, []).extend(got)
    return outcomes, polished


def _sharp(problem: Problem, guess: Trajectory, index: int, options: SolverOptions) -> bool:
    """Whether cold start `index` takes the sharp path (`SolverOptions.schedule`): every odd one whose guess's
    gearbox efficiency eps_max (1 when frictionless) is at least `options.sharp_min_efficiency`.

    Why the threshold: the ballscrew's guesses (n_r 1-4, eps_max 0.88-1) need both paths (the gentle one
    misses ballscrew PEA C_mech's clamping basin), while on the knee (n_r 20-400, eps_max 0.56-0.75) 22 of
    the 24 sharp cold starts of the six problems stalled at their CPU limit (10 s each) and the other two
    found nothing new; the same 24 guesses on the gentle path converged in 23 cases (3.3 s CPU median),
    knee SEA C_therm's cheapest basin from 3 of its 4.

    Where the gear friction is zero throughout (`_friction_free`) alpha multiplies nothing: both paths are the
    same sequence of NLPs, so the start is not marked sharp and a repeat of a guess is dropped as one
    (`_unique_starts`: 2 of the 6 cold starts of each frictionless SEA fixed-design problem)."""
    if index % 2 == 0 or _friction_free(problem, guess):
        return False
    return problem.params.with_design(guess.k, guess.n_r).eps_max >= options.sharp_min_efficiency


def _friction_free(problem: Problem, guess: Trajectory) -> bool:
    """Whether the gear friction torque is zero for every design the solve can reach: a frictionless
    transmission, or n_r held where eps_max = n_r^gamma = 1 (n_r = 1)."""
    if not problem.params.transmission.friction:
        return True
    return problem.fix_nr is not None and problem.params.with_design(guess.k, problem.fix_nr).T_f == 0.0


def _cold_task(problem: Problem, guess: Trajectory, options: SolverOptions, *, sharp: bool) -> _Task:
    label = guess.label + (" alpha0=sharp" if sharp else "")
    return _Task("start", problem, replace(guess, label=label), options, sharp=sharp)


def _unique_starts(tasks: list[_Task]) -> list[_Task]:
    """The tasks without repeats of a start already among them (same problem and guess label): a solve is
    deterministic, so a repeat finds nothing new. With k and n_r held, the cold starts' designs collapse onto
    the held one and some specs coincide (2 of the 8 cold starts of each SEA fixed-design problem)."""
    seen: set[tuple[str, str]] = set()
    out = []
    for t in tasks:
        key = (t.problem.name, t.guess.label)
        if key not in seen:
            seen.add(key)
            out.append(t)
    return out


def _polish_repeats(problems, candidates, chosen, polished, options: SolverOptions, pool, progress) -> None:
    """Where a problem has fewer distinct coarse optima than polish slots, the free slots go to other starts
    that reached a candidate whose polish failed (the same optimum reached from another start can polish
    where the first one did not), in place into `polished`. A candidate whose polish converged is not
    polished again: the same coarse optimum polishes to the same fine one (no such repeat was cheaper in
    the 34 such repeats of a full `mjhop reproduce`, which took 630 s of its polishes' 1124 s)."""
    tasks = []
    for p in problems:
        done = chosen[p.name]
        failed = [
            c.record.cost for c, got in zip(done, polished.get(p.name, []), strict=True) if not got.record.converged
        ]
        repeats = [o for o in candidates[p.name] if o not in done and _among(o.record.cost, failed)]
        tasks += [_Task("polish", p, o.trajectory, options) for o in repeats[: options.polish_candidates - len(done)]]
    for name, got in _group(_map(tasks, pool, "polish repeats", progress) if tasks else []).items():
        polished.setdefault(name, []).extend(got)


def _among(cost: float, costs: Iterable[float], rtol: float = 1e-5) -> bool:
    """Whether `cost` repeats one of `costs` (the same optimum found again; as `_distinct`)."""
    return any(abs(cost - c) <= rtol * abs(c) for c in costs)


def polished_coarse_costs(solution: Solution, coarse: Grid) -> tuple[float, ...]:
    """The costs of the starts on the `coarse` grid in `solution`'s record whose polish converged: a start
    that reaches one of them again polishes to the same optimum. A polish record names its coarse start by
    label; a label that several coarse starts of different costs share is left out (which of them was
    polished is unknown)."""
    costs_by_label: dict[str, list[float]] = {}
    for r in solution.starts:
        if r.converged and tuple(r.grid) == coarse.intervals:
            costs_by_label.setdefault(r.label, []).append(r.cost)
    out = []
    for r in solution.starts:
        source = r.label.split("[", 1)[1][:-1] if r.label.startswith(("polish[", "long-polish[")) else None
        costs = costs_by_label.get(source, []) if r.converged and source else []
        if costs and all(_among(c, costs[:1]) for c in costs):
            out.append(costs[0])
    return tuple(out)


def _polish_further(problems, outcomes, polished, options: SolverOptions, pool, progress) -> None:
    """Polish further distinct coarse optima, one per problem and round, where the best polish converged
    above the next candidate's coarse cost by more than `extra_polish_margin` (in place into `polished`).
    A problem whose polishes all failed is left to the long polish: there the coarse costs say nothing."""
    done = {p.name: options.polish_candidates for p in problems}
    for _ in range(options.extra_polishes):
        tasks = []
        for p in problems:
            best = _ranked(polished.get(p.name, []))
            rest = _distinct(_ranked(outcomes[p.name]))[done[p.name] :]
            if best and rest and best[0].record.cost > (1 + options.extra_polish_margin) * rest[0].record.cost:
                tasks.append(_Task("polish", p, rest[0].trajectory, options))
                done[p.name] += 1
        if not tasks:
            return
        for name, got in _group(_map(tasks, pool, "further polish", progress)).items():
            polished.setdefault(name, []).extend(got)


def _distinct(ranked: list[StartOutcome], rtol: float = 1e-5) -> list[StartOutcome]:
    """Drop outcomes whose cost repeats an earlier one's (the same optimum found twice)."""
    out: list[StartOutcome] = []
    for o in ranked:
        if all(abs(o.record.cost - q.record.cost) > rtol * abs(q.record.cost) for q in out):
            out.append(o)
    return out


def _polish_candidates(ranked: list[StartOutcome], count: int) -> list[StartOutcome]:
    """The `count` cheapest distinct optima (the slots left over go to repeats where a polish fails,
    `_polish_repeats`)."""
    return _distinct(ranked)[:count]


def _group(outcomes: list[StartOutcome]) -> dict[str, list[StartOutcome]]:
    out: dict[str, list[StartOutcome]] = {}
    for o in outcomes:
        out.setdefault(o.problem, []).append(o)
    return out


def _ranked(outcomes: list[StartOutcome]) -> list[StartOutcome]:
    """Converged outcomes, cheapest first."""
    ok = [o for o in outcomes if o.record.converged and o.trajectory is not None]
    return sorted(ok, key=lambda o: o.record.cost)


def solve(
    problem: Problem, options: SolverOptions | None = None, *, jobs: int = 1, progress: Progress | None = None
) -> Solution | None:
    """One problem with the full multistart; None only if no start returned a trajectory at all."""
    options = options or SolverOptions()
    return solve_many([problem], options, jobs=jobs, progress=progress).get(problem.name)
