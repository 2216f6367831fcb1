"""The multistart search of many hop problems: cold starts, warm starts from neighbouring problems, the polish.

`solve_many` runs rounds over many problems in parallel (`mjhop.ocp.tasks`): cold starts, warm starts from
the best coarse optima of neighbouring problems (same actuator; other cost function or transmission),
then the polish of each problem's cheapest distinct coarse optima on the fine grid. A problem whose polish
does not converge is marked unconverged, never an optimum. The library stays quiet: progress goes to a
callback.
"""

from __future__ import annotations

import concurrent.futures as cf
import time
from collections.abc import Iterable
from dataclasses import replace

import numpy as np

from mjhop.model.problem import Problem
from mjhop.model.trajectory import Grid, Origin, Step, Trajectory
from mjhop.ocp import guesses
from mjhop.ocp.feasible import best_feasible
from mjhop.ocp.options import SolverOptions
from mjhop.ocp.solver import StartOutcome, by_problem, cheapest_first, finish
from mjhop.ocp.tasks import Kind, Progress, Runner, Task, open_pool, runner
from mjhop.solution import Solution, Status


def adapt(traj: Trajectory, source_nl: float, problem: Problem, origin: Origin) -> Trajectory:
    """A trajectory of another problem as a guess for `problem`: same overall ratio n where the
    n_r bounds allow, and the torque rescaled so the motor's output force is unchanged."""
    bd = problem.params.bounds
    n = traj.n_r * source_nl
    n_r = float(np.clip(n / problem.params.transmission.n_l, *bd.n_r))
    n_new = n_r * problem.params.transmission.n_l
    k = float(np.clip(traj.k, *bd.k))
    return replace(traj, k=k, n_r=n_r, control_T=traj.control_T * n / n_new, origin=origin)


def warm_guesses(problem: Problem, sources: dict[str, Solution], *, related_only: bool) -> list[Trajectory]:
    """Converged solutions of other problems of the same actuator, adapted as guesses for `problem`.

    related_only: keep only those sharing the cost function or the transmission (the neighbours)."""
    return [
        adapt(s.trajectory, s.problem.params.transmission.n_l, problem, Origin(Step.WARM, name))
        for name, s in sources.items()
        if s.converged
        and s.problem.actuator == problem.actuator
        and s.problem.name != problem.name
        and (not related_only or s.problem.cost_fn == problem.cost_fn or s.problem.transmission == problem.transmission)
    ]


def cold_guesses(problem: Problem, count: int) -> list[Trajectory]:
    """The strategy-covering cold starts of a problem (fixed designs override the spec's; a spec's design
    outside the problem's bounds of k and n_r is moved to the nearest bound)."""
    specs = guesses.default_specs(problem.actuator, problem.params.transmission.n_l, count)
    bd = problem.params.bounds
    out = []
    for spec in specs:
        k = problem.fix_k or float(np.clip(spec.k, *bd.k))
        n_r = problem.fix_nr or float(np.clip(spec.n_r, *bd.n_r))
        if (k, n_r) != (spec.k, spec.n_r):
            spec = guesses.GuessSpec(spec.strategy, k, n_r, spec.l_touchdown)
        out.append(guesses.build(problem.actuator, problem.params, spec))
    return out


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
    run: Runner | None = None,
) -> dict[str, Solution]:
    """Solve problems with cold starts, neighbour warm starts, and a fine-grid polish.

    warm: extra guesses per problem name (e.g. the free optimum for a fixed-design problem).
    warm_only: start from the `warm` guesses alone (no cold starts, no round from the neighbours' starts).
    pool: an executor to run the starts on (e.g. a Dask client's `get_executor()`); it is left open.
    Without one, `jobs` local processes are started and shut down here.
    siblings: converged solutions solved before (e.g. loaded on resume) that may stand as feasible designs.
    polished_before: per problem name, coarse costs polished before (`polished_coarse_costs`): a start that
    reaches one of them again is not polished (a problem left with nothing to polish comes back unconverged).
    run: what runs the solves (`tasks.Runner`), in place of the pool; the search decides only which solves
    to ask for, so a test or another executor can stand in here.
    Returns {problem name: Solution}; a Solution with converged False is not an optimum: the cheapest
    feasible design known (`best_feasible`) or, if there is none, the best failed attempt.
    """
    options = options or SolverOptions()
    t0 = time.perf_counter()
    with open_pool(jobs if run is None else 1, pool) as workers:
        outcomes, polished = _rounds(
            problems,
            options,
            run or runner(workers, progress),
            warm or {},
            cold=not warm_only,
            polished_before=polished_before,
        )
    solutions = {}
    for p in problems:
        starts = [o.record for o in outcomes[p.name]] + [o.record for o in polished.get(p.name, [])]
        ranked = cheapest_first(polished.get(p.name, []))
        if ranked:
            chosen = ranked[0]
        else:  # nothing converged: keep the best attempt, labelled unconverged
            attempts = [o for o in polished.get(p.name, []) + outcomes[p.name] if o.trajectory is not None]
            if not attempts:
                continue
            chosen = attempts[0]
            if chosen not in polished.get(p.name, []):  # a coarse start, nothing polished: never an optimum
                chosen = replace(chosen, record=replace(chosen.record, converged=False, status=Status.NOT_POLISHED))
        solutions[p.name] = finish(p, chosen, options, starts, time.perf_counter() - t0)
    designs = [*siblings, *solutions.values()]
    return {name: best_feasible(s, designs) for name, s in solutions.items()}


def _rounds(problems, options, run: Runner, warm, *, cold: bool = True, polished_before=None):
    """Cold starts, neighbour warm starts, polish (cold False: the given warm guesses and the polish only).
    Returns (coarse outcomes, polished outcomes) by name."""
    by_name = {p.name: p for p in problems}
    tasks = [
        _cold_task(p, g, options, sharp=_sharp(p, g, i, options))
        for p in problems
        for i, g in enumerate(cold_guesses(p, options.starts) if cold else [])
    ]
    tasks += [Task(Kind.START, by_name[n], g, options) for n, gs in warm.items() if n in by_name for g in gs]
    tasks = _unique_starts(tasks)
    outcomes = {p.name: [] for p in problems}
    for name, got in by_problem(run(tasks, "cold starts")).items():
        outcomes[name].extend(got)

    best = {n: cheapest_first(o) for n, o in outcomes.items()}
    tasks = []
    for p in problems if cold else []:
        for nb in _neighbours(p, problems):
            if best.get(nb.name):
                src = best[nb.name][0].trajectory
                guess = adapt(src, nb.params.transmission.n_l, p, Origin(Step.WARM, nb.name))
                tasks.append(Task(Kind.START, p, guess, options))
    for name, got in by_problem(run(tasks, "warm starts")).items():
        outcomes[name].extend(got)

    known = polished_before or {}
    candidates = {
        p.name: [o for o in cheapest_first(outcomes[p.name]) if not _among(o.record.cost, known.get(p.name, ()))]
        for p in problems
    }
    chosen = {p.name: _polish_candidates(candidates[p.name], options.polish_candidates) for p in problems}
    tasks = [Task(Kind.POLISH, p, o.trajectory, options) for p in problems for o in chosen[p.name]]
    polished = by_problem(run(tasks, "polish"))
    _polish_repeats(problems, candidates, chosen, polished, options, run)
    _polish_further(problems, candidates, polished, options, run)
    if options.long_polish.runs:
        failed = [p for p in problems if candidates[p.name] and not cheapest_first(polished.get(p.name, []))]
        tasks = [Task(Kind.LONG_POLISH, p, candidates[p.name][0].trajectory, options) for p in failed]
        for name, got in by_problem(run(tasks, "long polish")).items():
            polished.setdefault(name, []).extend(got)
    return outcomes, polished


def _sharp(problem: Problem, guess: Trajectory, index: int, options: SolverOptions) -> bool:
    """Whether cold start `index` takes the sharp path (`SolverOptions.schedule`): every odd one whose guess's
    gearbox efficiency eps_max (1 when frictionless) is at least `options.sharp_min_efficiency`, of a problem
    whose actuator is among `options.sharp_actuators`.

    Why the threshold: the ballscrew's guesses (n_r 1-4, eps_max 0.88-1) need both paths (the gentle one
    misses ballscrew PEA C_mech's clamping basin), while on the knee (n_r 20-400, eps_max 0.56-0.75) 22 of
    the 24 sharp cold starts of the six problems stalled at their CPU limit (10 s each) and the other two
    found nothing new; the same 24 guesses on the gentle path converged in 23 cases (3.3 s CPU median),
    knee SEA C_therm's cheapest basin from 3 of its 4.

    Why the PEA only (`options.sharp_actuators`): in a whole study with the SEA's too, none of the ballscrew
    SEA's 12 sharp cold starts reached its problem's cheapest coarse optimum and four ran out their CPU limit
    (74 s of worker time of the solve stage's 400 s); with them on the gentle path the solve stage took 147 s
    against 201 s, 17 optima came out the same to 1e-6 and ballscrew SEA C_therm, from the same coarse basin,
    refined to an optimum 0.94 % cheaper (0.061108, `accuracy.toward_requirement`).

    Where the gear friction is zero throughout (`_friction_free`) alpha multiplies nothing: both paths are the
    same sequence of NLPs, so the start is not marked sharp and a repeat of a guess is dropped as one
    (`_unique_starts`: 2 of the 6 cold starts of each frictionless SEA fixed-design problem)."""
    if index % 2 == 0 or problem.actuator not in options.sharp_actuators or _friction_free(problem, guess):
        return False
    return problem.params.with_design(guess.k, guess.n_r).eps_max >= options.sharp_min_efficiency


def _friction_free(problem: Problem, guess: Trajectory) -> bool:
    """Whether the gear friction torque is zero for every design the solve can reach: a frictionless
    transmission, or n_r held where eps_max = n_r^gamma = 1 (n_r = 1)."""
    if not problem.params.transmission.friction:
        return True
    return problem.fix_nr is not None and problem.params.with_design(guess.k, problem.fix_nr).T_f == 0.0


def _cold_task(problem: Problem, guess: Trajectory, options: SolverOptions, *, sharp: bool) -> Task:
    origin = guess.origin.with_sharp() if sharp else guess.origin
    return Task(Kind.START, problem, replace(guess, origin=origin), options, sharp=sharp)


def _unique_starts(tasks: list[Task]) -> list[Task]:
    """The tasks without repeats of a start already among them (same problem and guess origin): a solve is
    deterministic, so a repeat finds nothing new. With k and n_r held, the cold starts' designs collapse onto
    the held one and some specs coincide (2 of the 8 cold starts of each SEA fixed-design problem)."""
    seen: set[tuple[str, Origin]] = set()
    out = []
    for t in tasks:
        key = (t.problem.name, t.guess.origin)
        if key not in seen:
            seen.add(key)
            out.append(t)
    return out


def _polish_repeats(problems, candidates, chosen, polished, options: SolverOptions, run: Runner) -> None:
    """Where a problem has fewer distinct coarse optima than polish slots, the free slots go to other starts
    that reached a candidate whose polish failed (the same optimum reached from another start can polish
    where the first one did not), in place into `polished`. A candidate whose polish converged is not
    polished again: the same coarse optimum polishes to the same fine one (no such repeat was cheaper in
    the 34 such repeats of a full `mjhop reproduce`, which took 630 s of its polishes' 1124 s). Equal costs
    are not always one point, though: knee SEA C_mech's coarse optimum 0.532506 is reached from its cold start
    clamp(k=25, n_r=50) and from the knee SEA C_therm optimum with costs equal to 1e-12, and which of the two
    the study polishes, and the fine optimum that polish reaches (0.43192 or 0.43206; 0.43199 in a probe), has
    differed between whole runs of the same code: a difference in the last digits decides it, and ballscrew SEA
    C_mech, warm-started from it, follows (0.0880975 or 0.0882213 on 72/60/72)."""
    tasks = []
    for p in problems:
        done = chosen[p.name]
        failed = [
            c.record.cost for c, got in zip(done, polished.get(p.name, []), strict=True) if not got.record.converged
        ]
        repeats = [o for o in candidates[p.name] if o not in done and _among(o.record.cost, failed)]
        tasks += [Task(Kind.POLISH, p, o.trajectory, options) for o in repeats[: options.polish_candidates - len(done)]]
    for name, got in by_problem(run(tasks, "polish repeats") if tasks else []).items():
        polished.setdefault(name, []).extend(got)


def _among(cost: float, costs: Iterable[float], rtol: float = 1e-5) -> bool:
    """Whether `cost` repeats one of `costs` (the same optimum found again; as `_distinct`)."""
    return any(abs(cost - c) <= rtol * abs(c) for c in costs)


def polished_coarse_costs(solution: Solution, coarse: Grid) -> tuple[float, ...]:
    """The costs of the starts on the `coarse` grid in `solution`'s record whose polish converged: a start
    that reaches one of them again polishes to the same optimum. A polish record's origin names its coarse
    start's; an origin that several coarse starts of different costs share is left out (which of them was
    polished is unknown)."""
    costs_by_origin: dict[Origin, list[float]] = {}
    for r in solution.starts:
        if r.converged and tuple(r.grid) == coarse.intervals:
            costs_by_origin.setdefault(r.origin, []).append(r.cost)
    out = []
    for r in solution.starts:
        source = r.origin.parent if r.origin.step in (Step.POLISH, Step.LONG_POLISH) else None
        costs = costs_by_origin.get(source, []) if r.converged and source else []
        if costs and all(_among(c, costs[:1]) for c in costs):
            out.append(costs[0])
    return tuple(out)


def _polish_further(problems, outcomes, polished, options: SolverOptions, run: Runner) -> None:
    """Polish further distinct coarse optima, one per problem and round, where the best polish converged
    above the next candidate's coarse cost by more than `extra_polish_margin` (in place into `polished`).
    A problem whose polishes all failed is left to the long polish: there the coarse costs say nothing."""
    done = {p.name: options.polish_candidates for p in problems}
    for _ in range(options.extra_polishes):
        tasks = []
        for p in problems:
            best = cheapest_first(polished.get(p.name, []))
            rest = _distinct(cheapest_first(outcomes[p.name]))[done[p.name] :]
            if best and rest and best[0].record.cost > (1 + options.extra_polish_margin) * rest[0].record.cost:
                tasks.append(Task(Kind.POLISH, p, rest[0].trajectory, options))
                done[p.name] += 1
        if not tasks:
            return
        for name, got in by_problem(run(tasks, "further polish")).items():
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


def solve(
    problem: Problem, options: SolverOptions | None = None, *, jobs: int = 1, progress: Progress | None = None
) -> Solution | None:
    """One problem with the full multistart; None only if no start returned a trajectory at all."""
    options = options or SolverOptions()
    return solve_many([problem], options, jobs=jobs, progress=progress).get(problem.name)
