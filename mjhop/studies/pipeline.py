"""The stages a study runs over one `Store`, shared by `mjhop reproduce` (over the 18 problems and their
fixed-design twins) and `mjhop sweep` (over each point's problems): solve what is missing, chain, release, let a
feasible design stand in for an unconverged problem, solve again a library's optimum of the same problem on its
own grid, check the accuracy and refine what misses it, validate in MuJoCo.

Each stage takes the solutions so far (by the caller's keys: problem names, or a sweep point's
"<actuator>-<cost>") and returns them with its results, having saved every solution it changed and cached every
record it computed (fingerprinted, `store`), so a study that stops resumes from the store and a cache never
serves a result of another solution or other settings.
"""

from __future__ import annotations

import concurrent.futures as cf
from collections.abc import Iterable
from dataclasses import dataclass, replace

from mjhop.fileio import read_json_record
from mjhop.model.problem import Problem
from mjhop.model.trajectory import Grid, Origin, Step, Trajectory
from mjhop.ocp import fallbacks, solver
from mjhop.ocp.fallbacks import chain_many, release_many
from mjhop.ocp.feasible import best_feasible
from mjhop.ocp.options import SolverOptions
from mjhop.ocp.search import solve_many
from mjhop.ocp.tasks import Progress
from mjhop.sim.replay import ReplayOptions
from mjhop.solution import Solution, load
from mjhop.studies.store import Store, fingerprint
from mjhop.verify import accuracy, verdicts

CHECKS = "checks.json"
VALIDATION = "validation.json"
VALIDATION_COMPUTATION = "replay.replay(hops=1, forms=callback+native, " + repr(ReplayOptions().sim) + ")"
"""What a cached MuJoCo validation was computed by (part of its fingerprint)."""


@dataclass(frozen=True)
class Workers:
    """Where a stage's solves and checks run (a pool, left open; None: in this process) and whom it tells its
    progress."""

    pool: cf.Executor | None = None
    progress: Progress | None = None


def solve(
    store: Store,
    problems: dict[str, Problem],
    solutions: dict[str, Solution],
    options: SolverOptions,
    workers: Workers,
    *,
    warm: dict[str, list[Trajectory]] | None = None,
) -> dict[str, Solution]:
    """`solutions` with each of `problems` (by key) solved by the multistart (`search.solve_many`) and saved.
    warm: extra guesses by problem name; the solutions so far may stand as feasible designs of an unconverged
    problem (`feasible.best_feasible`)."""
    if not problems:
        return dict(solutions)
    solved = solve_many(
        list(problems.values()),
        options,
        pool=workers.pool,
        progress=workers.progress,
        warm=warm,
        siblings=solutions.values(),
    )
    got = {key: solved[p.name] for key, p in problems.items() if p.name in solved}
    store.save(got.values())
    return {**solutions, **got}


def chain(
    store: Store, solutions: dict[str, Solution], targets: Iterable[str], options: SolverOptions, workers: Workers
) -> dict[str, Solution]:
    """`solutions` with the targets (keys) chained (`fallbacks.chain_many`), each chained one saved."""
    chained = chain_many(solutions, list(targets), options, pool=workers.pool, progress=workers.progress)
    store.save(chained.values())
    return {**solutions, **chained}


def release(
    store: Store,
    solutions: dict[str, Solution],
    designs: Iterable[Solution],
    options: SolverOptions,
    workers: Workers,
) -> dict[str, Solution]:
    """`solutions` with each unconverged free one solved again from its converged held-design optimum among
    `designs` (and, with `options.release_siblings`, from its siblings' optima) with k and n_r set free
    (`fallbacks.release_many`), saved whether it converged or not (its record grows by the attempts)."""
    released = release_many(solutions, designs, options, pool=workers.pool, progress=workers.progress)
    store.save(released.values())
    return {**solutions, **released}


def feasible(store: Store, solutions: dict[str, Solution], designs: Iterable[Solution]) -> dict[str, Solution]:
    """`solutions` with each unconverged one replaced (and saved) by the cheapest feasible design among it and
    the converged `designs` (`feasible.best_feasible`): a sibling problem's optimum, or a design held at the
    paper's k and n_r, satisfies the free problem's constraints."""
    designs = list(designs)
    out = {}
    for key, sol in solutions.items():
        best = best_feasible(sol, designs)
        if best is not sol:
            store.save([best])
        out[key] = best
    return out


def checks(store: Store, solutions: dict[str, Solution], workers: Workers, *, force: bool = False) -> dict[str, dict]:
    """{key: re-integration record (`accuracy.check`)} of every solution, cached in the store's checks.json."""
    return store.cached(
        CHECKS,
        solutions,
        accuracy.check_file,
        "re-integration",
        computation=accuracy.CHECK_COMPUTATION,
        pool=workers.pool,
        progress=workers.progress,
        force=force,
    )


def accurate(
    store: Store,
    solutions: dict[str, Solution],
    options: SolverOptions,
    workers: Workers,
    *,
    force: bool = False,
    among: Iterable[str] | None = None,
) -> tuple[dict[str, Solution], dict[str, dict]]:
    """(solutions, checks): every solution re-integrated (`checks`), and each converged optimum that misses the
    accuracy requirement refined on the finer mesh (`accuracy.refine`; with `among`, only those keys): the
    refined optimum replaces it (saved) where its own re-integration misses by less, and that record replaces
    its check in the cache (so it is not computed again). Each refinement is recorded in refinements.json,
    fingerprinted by the solution it started from and the refinement's settings, with the solution it gave:
    a resumed study does not refine again what it refined already (nor refine a refinement's result on the
    same mesh), whether or not that helped."""
    records = checks(store, solutions, workers, force=force)
    computation = refinement_computation(options)
    tried = {} if force else read_json_record(store.folder / REFINEMENTS)
    done = {r.get("fingerprint") for r in tried.values() if isinstance(r, dict)}
    done |= {r.get("result") for r in tried.values() if isinstance(r, dict)}
    keys = solutions if among is None else among
    todo = {key: solutions[key] for key in keys if fingerprint(solutions[key], computation) not in done}
    refined = accuracy.refine(todo, records, options, pool=workers.pool, progress=workers.progress)
    for key, sol in todo.items():
        if accuracy.refinable(sol, records.get(key, {})):
            new = refined.get(key, (None,))[0]
            tried[key] = {
                "fingerprint": fingerprint(sol, computation),
                "improved": new is not None,
                "result": fingerprint(new, computation) if new is not None else None,
            }
    store.write_cache(REFINEMENTS, tried)
    if not refined:
        return dict(solutions), records
    store.save(new for new, _ in refined.values())
    records = {
        **records,
        **{key: store.record(r, new, accuracy.CHECK_COMPUTATION) for key, (new, r) in refined.items()},
    }
    store.write_cache(CHECKS, records)
    return {**solutions, **{key: new for key, (new, _) in refined.items()}}, records


REFINEMENTS = "refinements.json"


def refinement_computation(options: SolverOptions) -> str:
    """What a refinement is computed by (part of its record's fingerprint): the requirement, the mesh and its
    initial barrier, the release budget, the local refinements' settings, and the final local refinements, their
    budget and their tries."""
    return (
        f"accuracy.refine(requirement {dict(verdicts.REINTEGRATION)}, uniformly beyond "
        f"{dict(verdicts.REINTEGRATION_UNIFORM)}: grid={options.refine_grid!r} from barrier "
        f"{options.refine_mu_init!r}, budget={options.release!r}, local "
        f"rounds {options.local_refine_rounds} at share {fallbacks.LOCAL_SHARE}, split {fallbacks.LOCAL_SPLIT}; "
        f"final on {options.final_release!r} (a lone try on {options.single_release!r}), {options.final_rounds} "
        "rounds of "
        f"{'; '.join(str(t) for t in accuracy.FINAL_TRIES)}, the optima within the requirement refined where "
        f"{accuracy.CONVERGENCE_SPLIT} of the intervals split)"
    )


def validate(store: Store, solutions: dict[str, Solution], workers: Workers, *, force: bool = False) -> dict[str, dict]:
    """{key: one-hop MuJoCo replay in both actuation forms} of every solution, cached in validation.json."""
    return store.cached(
        VALIDATION,
        solutions,
        _validate_file,
        "MuJoCo replay",
        computation=VALIDATION_COMPUTATION,
        pool=workers.pool,
        progress=workers.progress,
        force=force,
    )


def _validate_file(path: str) -> dict:
    from mjhop.sim.replay import replay

    sol = load(path)
    out = {}
    for form in ("callback", "native"):
        summary = replay(sol, ReplayOptions(hops=1, form=form)).summary()
        summary.pop("hops")
        out[form] = summary
    return out


def from_library(
    store: Store,
    problems: dict[str, Problem],
    solutions: dict[str, Solution],
    library: dict[str, Solution],
    options: SolverOptions,
    workers: Workers,
) -> dict[str, Solution]:
    """`solutions` with each problem's cheaper optimum where a converged library optimum of the same NLP
    (`Problem.same_nlp`: an SI design of a hopper the library holds) beats the one found so far: that optimum
    solved again for this problem from its own trajectory on its own grid (one IPOPT call, `solver.release`),
    saved here. Why: the multistart runs on its own grids, and an optimum that a study reached only on a
    refined mesh (the paper's knee SEA C_therm, 72/60/72) falls into another basin when interpolated onto
    them."""
    todo = []
    for key, problem in problems.items():
        current = solutions.get(key)
        for name, lib in sorted(library.items()):
            beats = current is None or not current.converged or lib.cost < current.cost * (1 - SAME_COST_RTOL)
            if lib.converged and beats and problem.same_nlp(lib.problem):
                todo.append((key, problem, name, lib))
    if not todo:
        return dict(solutions)
    args = [(problem, lib.trajectory, lib.grid, name, options) for _, problem, name, lib in todo]
    runs = workers.pool.map(_resolve_one, args) if workers.pool else map(_resolve_one, args)
    out = dict(solutions)
    for (key, *_), sol in zip(todo, runs, strict=True):
        current = out.get(key)
        if sol is not None and sol.converged and (current is None or not current.converged or sol.cost < current.cost):
            store.save([sol])
            out[key] = sol
    return out


SAME_COST_RTOL = 1e-6  # a library optimum this close to the one found is the same optimum: not solved again


def _resolve_one(args: tuple[Problem, Trajectory, Grid, str, SolverOptions]) -> Solution | None:
    """The library optimum `name` solved again for `problem` on `grid` (None when IPOPT returned nothing)."""
    problem, trajectory, grid, name, options = args
    start = replace(trajectory, origin=Origin(Step.WARM, f"library:{name}"))
    outcome = solver.release(problem, start, grid, options)
    if outcome.trajectory is None:
        return None
    return solver.finish(problem, outcome, options, (outcome.record,), outcome.record.wall_s)
