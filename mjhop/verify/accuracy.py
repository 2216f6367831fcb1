"""Whether an optimum is accurate, and what is done where it is not: the re-integration record of an optimum
(`mjhop.verify.integrate`, as the studies cache it) and the refinement on a finer mesh of a converged optimum
that misses the requirement (`verdicts.REINTEGRATION`). The studies keep the records in their folder
(`mjhop.studies.pipeline`); nothing here reads or writes files but the solution it is given the path of."""

from __future__ import annotations

import concurrent.futures as cf
import math
from collections.abc import Mapping
from dataclasses import asdict, replace

from mjhop.ocp.fallbacks import refine_locally_many, refine_many
from mjhop.ocp.options import SolverOptions
from mjhop.ocp.tasks import Progress
from mjhop.solution import Solution, load
from mjhop.verify import verdicts
from mjhop.verify.integrate import reintegrate

CHECK_COMPUTATION = "integrate.reintegrate(rtol=1e-10, atol=1e-12)"
"""What a cached re-integration was computed by (part of its fingerprint)."""


def check(solution: Solution) -> dict:
    """The re-integration of one solution as a dict, or {"error": ...} where it fails."""
    try:
        return asdict(reintegrate(solution))
    except RuntimeError as exc:
        return {"error": str(exc)}


def check_file(path: str) -> dict:
    """`check` of the solution saved at `path` (what a process pool is sent: a path, not the solution)."""
    return check(load(path))


def miss(record: dict, bounds: Mapping[str, float] = verdicts.REINTEGRATION) -> float:
    """`verdicts.reintegration_miss` of a re-integration record against `bounds` (the requirement unless
    given); inf where it failed or is not there."""
    if "apex_error" not in record:
        return math.inf
    return verdicts.reintegration_miss(record["apex_error"], record["cost_rel_error"], bounds)


def verdict(record: dict, *, converged: bool) -> verdicts.Verdict:
    """`verdicts.reintegration` of a re-integration record; a record without errors (the re-integration failed,
    or none was made) misses with its error."""
    if "apex_error" not in record:
        failure = (f"re-integration failed: {record.get('error', 'no record')}",)
        return verdicts.Verdict("re-integration", converged, failure, verdicts.REINTEGRATION)
    return verdicts.reintegration(record["apex_error"], record["cost_rel_error"], converged=converged)


def aim_miss(record: dict) -> float:
    """`miss` against the accuracy aim (`verdicts.REINTEGRATION_AIM`)."""
    return miss(record, verdicts.REINTEGRATION_AIM)


def needs_refinement(solution: Solution, record: dict) -> bool:
    """Whether a solution is a converged optimum whose re-integration `record` misses the requirement."""
    return solution.converged and miss(record) >= 1


def short_of_aim(solution: Solution, record: dict) -> bool:
    """Whether a solution is a converged optimum whose re-integration `record` misses the accuracy aim or the
    requirement (every one that `needs_refinement`, and those that meet the requirement only)."""
    return needs_refinement(solution, record) or (solution.converged and aim_miss(record) >= 1)


def refine(
    solutions: dict[str, Solution],
    checks: dict[str, dict],
    options: SolverOptions,
    *,
    jobs: int = 1,
    pool: cf.Executor | None = None,
    progress: Progress | None = None,
) -> dict[str, tuple[Solution, dict]]:
    """{key: (refined optimum, its re-integration)} for each converged optimum of `solutions` whose check misses
    the accuracy requirement (`miss` of at least 1), solved again on the finer mesh (`fallbacks.refine_many`)
    and, where the best so far still misses, on its mesh refined locally (`fallbacks.refine_locally_many`, up
    to `options.local_refine_rounds` times): each where the refined optimum converged and its own re-integration
    misses by less than the best so far. Then each converged optimum that meets the requirement but not the aim
    (`short_of_aim`) gets up to two local refinements on `options.aim_release` (`toward_aim`)."""
    todo = [s for key, s in solutions.items() if needs_refinement(s, checks.get(key, {}))]
    key_of = {s.name: key for key, s in solutions.items()}
    best = {key_of[s.name]: (s, checks.get(key_of[s.name], {})) for s in todo}
    out = {}

    def keep_better(refined: dict[str, Solution]) -> None:
        for problem_name, new in refined.items():
            key = key_of[problem_name]
            record = check(new)
            if miss(record) < miss(best[key][1]):
                best[key] = out[key] = (new, record)

    keep_better(refine_many(todo, options, jobs=jobs, pool=pool, progress=progress))
    for _ in range(options.local_refine_rounds if options.refine_grid is not None else 0):
        still = [sol for sol, record in best.values() if miss(record) >= 1]
        if not still:
            break
        keep_better(refine_locally_many(still, options, jobs=jobs, pool=pool, progress=progress))
    if options.refine_grid is not None:  # None: no refinement at all (`mjhop reproduce --no-refine`)
        current = {key: (s, checks.get(key, {})) for key, s in solutions.items()} | best
        out.update(toward_aim(current, options, jobs=jobs, pool=pool, progress=progress))
    return out


AIM_SPARE = 0.3
"""Where a refinement toward the aim fails under either scaling, it is tried once more with the intervals whose
error estimate is at least this share of the worst left whole. Why: the worst interval can hold a switch of
the sharp friction sign that the refined NLP does not converge through, while the aim's misses sit elsewhere.
The knee PEA C_therm optimum's worst interval (estimate 0.077, in flight up: the leg's stick-slip, which does
not move the body's ballistic apex) split in four stopped at 5000 iterations; with it left whole and the
intervals from 1 % to 30 % of the worst split, the release converged in 34 iterations and met the aim (apex
-1.07e-4 -> -3.0e-5). The re-integration, not the estimate, judges the result."""


def toward_aim(
    current: dict[str, tuple[Solution, dict]],
    options: SolverOptions,
    *,
    jobs: int = 1,
    pool: cf.Executor | None = None,
    progress: Progress | None = None,
) -> dict[str, tuple[Solution, dict]]:
    """{key: (refined optimum, its re-integration)} for the optima of `current` ({key: (solution, its
    re-integration)}) that meet the requirement but miss the aim, each solved again on its mesh refined
    locally, one IPOPT call on `options.aim_release` per round and, where it fails, the same call with MUMPS's
    scaling the other way round (`refine_locally_many`'s "rescaled"), then one with the worst intervals left
    whole (`AIM_SPARE`; no polish: where the knee's friction needs one, it took 112-352 s, and the aim is not a
    requirement), up to `options.local_refine_rounds` rounds, each from the last round's result while that
    misses the aim.

    A result is compared with the best so far (at first the optimum itself) by its cost, the optimum's own
    re-integrated cost error, or the aim's cost bound where that is larger (`tol`: a smaller move is within
    the accuracy aimed at), telling the same optimum resolved (cost within `tol`) from another one that a finer
    mesh opens. It is kept where it converged, meets the requirement and either is the same optimum
    missing the aim by less or is another optimum cheaper by more than `tol`: the study reports the cheapest
    accurate optimum it finds, and a finer mesh is where the ballscrew SEA C_el and C_therm optima fall 8.6 and
    8.3 % to the spring's bound k = 1000 (re-integrated to 1e-4 and confirmed by MuJoCo). A dearer other
    optimum is neither kept nor followed. On the knee and ballscrew SEA C_mech optima, whose error sits in the
    friction's stick-slip, one or two calls of 6-11 s met the aim; the knee SEA C_el optimum met it in two
    rounds of about 2 s without MUMPS's scaling (cost error -3.6e-3 -> -7.4e-5)."""
    if not options.aim_release.max_cpu_s:
        return {}
    todo = {key: (s, r) for key, (s, r) in current.items() if miss(r) < 1 and short_of_aim(s, r)}
    if not todo:
        return {}
    aim_options = replace(options, release=options.aim_release)
    key_of = {s.name: key for key, (s, _) in todo.items()}
    best = dict(todo)
    starts = {key: s for key, (s, _) in todo.items()}
    for _ in range(max(1, options.local_refine_rounds)):
        refined = refine_locally_many(
            list(starts.values()), aim_options, jobs=jobs, pool=pool, progress=progress, fallback="rescaled"
        )
        unrefined = [s for s in starts.values() if s.name not in refined]
        if unrefined:  # the worst intervals left whole: AIM_SPARE
            refined |= refine_locally_many(
                unrefined, aim_options, jobs=jobs, pool=pool, progress=progress, below=AIM_SPARE, fallback=None
            )
        starts = {}
        for name, new in refined.items():
            key = key_of[name]
            tol = max(abs(todo[key][1]["cost_rel_error"]), verdicts.REINTEGRATION_AIM["cost"])
            kept, kept_record = best[key]
            change = new.cost / kept.cost - 1.0
            if change > tol:
                continue  # another, dearer optimum: not followed further
            record = check(new)
            if miss(record) < 1 and (change < -tol or aim_miss(record) < aim_miss(kept_record)):
                best[key] = (new, record)
            if aim_miss(record) >= 1:
                starts[key] = new
        if not starts:
            break
    return {key: got for key, got in best.items() if got[0] is not todo[key][0]}
