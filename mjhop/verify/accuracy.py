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


def miss(record: dict, bounds: Mapping[str, float] | None = None) -> float:
    """`verdicts.reintegration_miss` of a re-integration record against `bounds` (None: the requirement,
    `verdicts.REINTEGRATION`); inf where it failed or is not there."""
    if "apex_error" not in record:
        return math.inf
    return verdicts.reintegration_miss(
        record["apex_error"], record["cost_rel_error"], verdicts.REINTEGRATION if bounds is None else bounds
    )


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
    locally, one IPOPT call on `options.aim_release` per round (no polish: where the knee's friction needs one,
    it took 112-352 s, and the aim is not a requirement), up to `options.local_refine_rounds` rounds, each from
    the last round's result while that misses the aim. The best result is kept where it converged, meets the
    requirement and misses the aim by less; a result whose cost moved by more than the re-integrated cost
    error of the optimum it started from is another optimum that a finer mesh opens, not the same one
    resolved, and is neither kept nor followed (the ballscrew SEA C_el and C_therm optima fall 6-8 % there, to
    the spring's bound: `tools/mesh_refinement.py` reports them). On the shipped knee and ballscrew SEA C_mech
    optima, whose error sits in the friction's stick-slip, one call of 6-9 s met the aim (cost error 3.8e-3 ->
    2.2e-4 and 4.4e-3 -> 7.4e-4); on a ballscrew SEA C_mech optimum of a whole study (0.0882213, cost error
    -4.3e-3) the first round's result re-integrated worse (-5.4e-3) and the second met the aim (-9.8e-4, at
    0.0880125), 11 s in all; the knee PEA C_therm, SEA C_el and SEA C_therm releases ran out their budget."""
    if not options.aim_release.max_cpu_s:
        return {}
    todo = {key: (s, r) for key, (s, r) in current.items() if miss(r) < 1 and short_of_aim(s, r)}
    if not todo:
        return {}
    aim_options = replace(options, release=options.aim_release)
    key_of = {s.name: key for key, (s, _) in todo.items()}
    out: dict[str, tuple[Solution, dict]] = {}
    starts = {key: s for key, (s, _) in todo.items()}
    for _ in range(max(1, options.local_refine_rounds)):
        refined = refine_locally_many(
            list(starts.values()), aim_options, jobs=jobs, pool=pool, progress=progress, polish_fallback=False
        )
        starts = {}
        for name, new in refined.items():
            key = key_of[name]
            old, old_record = todo[key]
            if abs(new.cost / old.cost - 1.0) > abs(old_record["cost_rel_error"]):
                continue  # another optimum: not followed further
            record = check(new)
            if miss(record) < 1 and aim_miss(record) < aim_miss(out.get(key, todo[key])[1]):
                out[key] = (new, record)
            if aim_miss(record) >= 1:
                starts[key] = new
        if not starts:
            break
    return out
