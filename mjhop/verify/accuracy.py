"""Whether an optimum is accurate, and what is done where it is not: the re-integration record of an optimum
(`mjhop.verify.integrate`, as the studies cache it) and the refinement on a finer mesh of a converged optimum
that misses the requirement (`verdicts.REINTEGRATION`). The studies keep the records in their folder
(`mjhop.studies.pipeline`); nothing here reads or writes files but the solution it is given the path of."""

from __future__ import annotations

import concurrent.futures as cf
import math
from dataclasses import asdict

from mjhop.ocp.fallbacks import refine_many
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


def miss(record: dict) -> float:
    """`verdicts.reintegration_miss` of a re-integration record (inf where it failed or is not there)."""
    if "apex_error" not in record:
        return math.inf
    return verdicts.reintegration_miss(record["apex_error"], record["cost_rel_error"])


def needs_refinement(solution: Solution, record: dict) -> bool:
    """Whether a solution is a converged optimum whose re-integration `record` misses the requirement."""
    return solution.converged and miss(record) >= 1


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
    the accuracy requirement (`miss` of at least 1), solved again on the finer mesh (`fallbacks.refine_many`),
    where the refined optimum converged and its own re-integration misses by less."""
    todo = [s for key, s in solutions.items() if needs_refinement(s, checks.get(key, {}))]
    key_of = {s.name: key for key, s in solutions.items()}
    out = {}
    for problem_name, new in refine_many(todo, options, jobs=jobs, pool=pool, progress=progress).items():
        key = key_of[problem_name]
        record = check(new)
        if miss(record) < miss(checks.get(key, {})):
            out[key] = (new, record)
    return out
