"""The passes after the multistart, for what it leaves short: release an unconverged free problem from a held or
sibling design, refine an optimum on a finer mesh where its re-integration is not accurate enough, and chain
each optimum from its neighbours' polished optima."""

from __future__ import annotations

import concurrent.futures as cf
import math
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, replace

from mjhop.model.trajectory import Step
from mjhop.ocp import mesh
from mjhop.ocp.feasible import admissible
from mjhop.ocp.options import SolverOptions
from mjhop.ocp.search import polished_coarse_costs, solve_many, warm_guesses
from mjhop.ocp.solver import by_problem, cheapest_first, finish
from mjhop.ocp.tasks import Kind, Progress, Task, map_tasks, open_pool
from mjhop.solution import Solution


def release_sources(solution: Solution, designs: Iterable[Solution], *, siblings: bool) -> list[tuple[Solution, bool]]:
    """What an unconverged free problem can be released from, as (design, hold) pairs (see `release`): the
    cheapest converged optimum of the same problem (actuator, cost function, parameters, smoothing) with its
    design held; with `siblings`, also every converged free optimum of another cost function (hold True)."""
    if solution.converged or solution.problem.is_fixed:
        return []
    p = solution.problem
    ok = [d for d in designs if d.converged and d.name != solution.name and admissible(d, solution)]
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
    if not options.release.runs:
        return {}
    designs = list(designs)
    tasks = [
        Task(Kind.RELEASE, s.problem, d.trajectory, options, grid=d.grid, hold=hold)
        for s in solutions.values()
        for d, hold in release_sources(s, designs, siblings=options.release_siblings)
    ]
    if not tasks:
        return {}
    t0 = time.perf_counter()
    with open_pool(min(jobs, len(tasks)), pool) as workers:
        outcomes = by_problem(map_tasks(tasks, workers, "release", progress))
    out = {}
    for name, got in outcomes.items():
        old = solutions[name]
        starts = (*old.starts, *(o.record for o in got))
        solve_s = old.solve_s + time.perf_counter() - t0
        best = cheapest_first(got)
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
    call at the paper's smoothing on the release budget, see `release`, with k and n_r free, from the initial
    barrier `options.refine_mu_init`: `SolverOptions`); where that
    fails, once more with its own k and n_r held first on the finer mesh and then set free (`release` with
    hold). Returns {name: refined solution, its record grown by the attempts} for those that converged
    there; one that did not is left out (the caller keeps the solution as it was).

    Why: where the motor sticks and slips (SEA with gear friction) an optimum on the 48/40/48 polish grid
    can miss the accuracy requirement of its re-integration (ballscrew SEA C_mech: cost -7.1e-3 against
    0.5 %); re-solved on 72/60/72 it converged in 74 iterations (6 s) with a cost error of -4.4e-3. The
    sweep's knee SEA C_therm at n_l = 2 (apex -1.004e-3) did not converge directly (CPU limit at 150 and
    300 s); held first, then set free, it converged (2540 iterations, 396 s): 0.5772, apex -5.6e-4."""
    solutions = [s for s in solutions if s.converged]
    if options.refine_grid is None or not options.release.runs or not solutions:
        return {}
    refining = replace(options, near_mu_init=options.refine_mu_init)
    tasks = [Task(Kind.RELEASE, s.problem, _refinement_start(s), refining, grid=options.refine_grid) for s in solutions]

    def held(i: int) -> Task:
        return replace(tasks[i], hold=True)

    return _solved_again(solutions, tasks, held, options, "accuracy refinement", "held first", jobs, pool, progress)


def _solved_again(solutions, tasks, fallback, options, stage, fallback_stage, jobs, pool, progress):
    """{name: solution solved again} from `tasks` (one per solution, in order), each task that did not converge
    tried once more as `fallback(i)` (None: not tried again); the last attempt counts where it converged (both
    join the record), a solution whose last attempt failed is left out."""
    t0 = time.perf_counter()
    with open_pool(min(jobs, len(tasks)), pool) as workers:
        outcomes = [[o] for o in map_tasks(tasks, workers, stage, progress)]
        failed = [i for i, (o,) in enumerate(outcomes) if not (o.record.converged and o.trajectory is not None)]
        if fallback is not None and failed:
            again = map_tasks([fallback(i) for i in failed], workers, f"{stage}, {fallback_stage}", progress)
            for i, o in zip(failed, again, strict=True):
                outcomes[i].append(o)
    out = {}
    for old, got in zip(solutions, outcomes, strict=True):
        last = got[-1]
        if last.record.converged and last.trajectory is not None:
            solve_s = old.solve_s + time.perf_counter() - t0
            out[old.name] = finish(old.problem, last, options, (*old.starts, *(o.record for o in got)), solve_s)
    return out


LOCAL_SHARE = 0.01
"""Local refinement: an interval is split where its error estimate is at least this share of the hop's worst."""
LOCAL_SPLIT = 4
"""Local refinement: into this many equal intervals. With LOCAL_SHARE, ballscrew SEA C_mech's re-integrated cost
error went from -5.6e-3 (72/60/72) to -1.1e-3 on 84/63/87 in one 5 s release, its cost +5e-5
(`tools/mesh_refinement.py`)."""


def refine_locally_many(
    solutions: Iterable[Solution],
    options: SolverOptions,
    *,
    jobs: int = 1,
    pool: cf.Executor | None = None,
    progress: Progress | None = None,
    share: float = LOCAL_SHARE,
    split: int = LOCAL_SPLIT,
    polish: bool = True,
) -> dict[str, Solution]:
    """Each converged solution solved again from itself on its own mesh refined where its collocation residual
    concentrates (`mesh.refined_grid` with `share` and `split`): one IPOPT call at the paper's smoothing on the
    release budget (`release`) and, where that fails and `polish`, the polish's continuation on that mesh
    (which the knee's sharp friction needs). Returns {name: refined solution, its record grown by the
    attempts} for those that converged there.

    Why: where an optimum still misses the accuracy requirement on the uniformly finer mesh (`refine_many`),
    its error sits in a few intervals (the friction's stick-slip, the touchdown transient); refining only
    those keeps the NLP small."""
    solutions = [s for s in solutions if s.converged]
    if not solutions or not options.release.runs:
        return {}
    grids = [mesh.refined_grid(s, share=share, split=split) for s in solutions]
    starts = [_refinement_start(s) for s in solutions]
    tasks = [
        Task(Kind.RELEASE, s.problem, start, options, grid=grid)
        for s, start, grid in zip(solutions, starts, grids, strict=True)
    ]

    def polished(i: int) -> Task:
        return Task(Kind.POLISH, solutions[i].problem, starts[i], replace(options, fine_grid=grids[i]))

    stage = "local mesh refinement"
    return _solved_again(solutions, tasks, polished if polish else None, options, stage, "polish", jobs, pool, progress)


def _refinement_start(solution: Solution):
    return replace(solution.trajectory, origin=solution.trajectory.origin.then(Step.REFINE))


@dataclass(frozen=True)
class LocalTry:
    """One way of refining an optimum's mesh locally (`refine_locally_tried`): every interval whose error
    estimate is at least `share` of the hop's worst and under `below` of it split into `split` equal ones
    (`mesh.refined_grid`), solved by one IPOPT call on the release budget, with MUMPS's permuting scaling the
    other way round from the options' where `rescaled` (`SolverOptions.mumps_permuting_scaling`)."""

    share: float = LOCAL_SHARE
    split: int = LOCAL_SPLIT
    below: float = math.inf
    rescaled: bool = False

    def __str__(self) -> str:
        spared = f" under {self.below} of it" if self.below < math.inf else ""
        scaling = ", rescaled" if self.rescaled else ""
        return f"split {self.split} at {self.share} of the worst{spared}{scaling}"


def refine_locally_tried(
    solutions: Iterable[Solution],
    tries: Mapping[str, Sequence[LocalTry]],
    options: SolverOptions,
    *,
    jobs: int = 1,
    pool: cf.Executor | None = None,
    progress: Progress | None = None,
    accept: Callable[[str, Solution], bool] | None = None,
    own_options: Mapping[str, SolverOptions] | None = None,
) -> dict[str, tuple[Solution, LocalTry]]:
    """Each converged solution solved again from itself by the first of its `tries` ({name: tries in order})
    that converges to a result `accept(name, result)` takes (None: any), all solutions' first tries in
    parallel, then the second tries of those whose first failed or was not taken, and so on; a solution named
    in `own_options` runs its tries on those options (another budget), the others on `options`. Returns {name:
    (refined solution, its record grown by every attempt, the try that made it)} for those that one of their
    tries refined."""
    pending = {s.name: s for s in solutions if s.converged and tries.get(s.name)}
    if not pending or not options.release.runs:
        return {}
    attempts: dict[str, list] = {name: [] for name in pending}
    out: dict[str, tuple[Solution, LocalTry]] = {}
    options_of = {name: (own_options or {}).get(name, options) for name in pending}
    t0 = time.perf_counter()
    with open_pool(min(jobs, len(pending)), pool) as workers:
        for depth in range(max(len(tries[name]) for name in pending)):
            todo = [(name, tries[name][depth]) for name in pending if name not in out and depth < len(tries[name])]
            if not todo:
                break
            tasks = [local_task(pending[name], how, options_of[name]) for name, how in todo]
            outcomes = map_tasks(tasks, workers, "local mesh refinement", progress)
            for (name, how), got in zip(todo, outcomes, strict=True):
                attempts[name].append(got.record)
                if got.record.converged and got.trajectory is not None:
                    old = pending[name]
                    solve_s = old.solve_s + time.perf_counter() - t0
                    refined = finish(old.problem, got, options_of[name], (*old.starts, *attempts[name]), solve_s)
                    if accept is None or accept(name, refined):
                        out[name] = (refined, how)
    return out


def local_task(solution: Solution, how: LocalTry, options: SolverOptions) -> Task:
    """The release task of one local refinement (`LocalTry`): `solution` solved again from itself on its mesh refined
    as `how` says, on `options`' release budget, with MUMPS's scaling flipped where `how.rescaled`."""
    grid = mesh.refined_grid(solution, share=how.share, split=how.split, below=how.below)
    scaling = options.mumps_permuting_scaling != how.rescaled
    return Task(
        Kind.RELEASE,
        solution.problem,
        _refinement_start(solution),
        replace(options, mumps_permuting_scaling=scaling),
        grid=grid,
    )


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
