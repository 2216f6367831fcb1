"""Whether an optimum is accurate, and what is done where it is not: the re-integration of every optimum in a
folder (`mjhop.verify.integrate`, cached in FOLDER/checks.json), and the refinement on a finer mesh of a converged
optimum that misses the requirement (`verdicts.REINTEGRATION`). `mjhop reproduce` and `mjhop sweep --refine`
both use it.

A cached record carries a `fingerprint`: the solution's content hash and the computation that made it (its
name and settings). A record whose fingerprint differs from the one the solution and computation give now is
computed again, so a cache cannot serve a result of another solution or of other settings.
"""

from __future__ import annotations

import concurrent.futures as cf
import json
import math
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path

from mjhop.fileio import atomic_write_text, read_json_record
from mjhop.ocp.fallbacks import refine_many
from mjhop.ocp.options import SolverOptions
from mjhop.ocp.tasks import Progress, open_pool
from mjhop.solution import Solution, load, solution_path
from mjhop.verify import verdicts
from mjhop.verify.integrate import reintegrate


def check_all(
    folder: Path,
    solutions: dict[str, Solution],
    *,
    jobs: int = 1,
    pool: cf.Executor | None = None,
    progress: Progress | None = None,
    force: bool = False,
) -> dict[str, dict]:
    """{name: re-integration (`integrate.Reintegration` as a dict, or {"error": ...})} of every solution,
    each saved in `folder`; cached in folder/checks.json (`force`: recomputed)."""
    return cached_map(
        folder / "checks.json",
        folder,
        solutions,
        _check_one,
        "re-integration",
        jobs=jobs,
        pool=pool,
        progress=progress,
        force=force,
        computation=CHECK_COMPUTATION,
    )


CHECK_COMPUTATION = "integrate.reintegrate(rtol=1e-10, atol=1e-12)"
"""What a cached re-integration was computed by (part of its fingerprint)."""


def fingerprint(solution: Solution, computation: str) -> str:
    """The key of a cached result: the solution's content hash and the computation (name and settings)."""
    return f"{solution.content_sha256()}:{computation}"


def miss(check: dict) -> float:
    """`verdicts.reintegration_miss` of a cached re-integration (inf where it failed or is not there)."""
    if "apex_error" not in check:
        return math.inf
    return verdicts.reintegration_miss(check["apex_error"], check["cost_rel_error"])


def refine_inaccurate(
    folder: Path,
    solutions: dict[str, Solution],
    checks: dict[str, dict],
    options: SolverOptions,
    *,
    jobs: int = 1,
    pool: cf.Executor | None = None,
    progress: Progress | None = None,
) -> tuple[dict[str, Solution], dict[str, dict]]:
    """(`solutions`, `checks`) with each converged optimum whose check misses the accuracy requirement (`miss`
    of at least 1) solved again on the finer mesh (`fallbacks.refine_many`): the refined optimum replaces it
    (saved in `folder`) where it converged and its own re-integration misses by less, and that
    re-integration replaces its check (in folder/checks.json too, so it is not computed again)."""
    todo = [s for name, s in solutions.items() if s.converged and miss(checks.get(name, {})) >= 1]
    by_problem = {s.name: name for name, s in solutions.items()}
    out, out_checks = dict(solutions), dict(checks)
    for problem_name, new in refine_many(todo, options, jobs=jobs, pool=pool, progress=progress).items():
        name = by_problem[problem_name]
        check = _check(new)
        if miss(check) < miss(checks.get(name, {})):
            new.save(folder)
            out[name] = new
            out_checks[name] = {**check, "solution_cost": new.cost, "fingerprint": fingerprint(new, CHECK_COMPUTATION)}
    if out_checks != checks:
        atomic_write_text(folder / "checks.json", json.dumps(out_checks, indent=1))
    return out, out_checks


def cached_map(
    path: Path,
    folder: Path,
    solutions: dict[str, Solution],
    fn: Callable[[str], dict],
    stage: str,
    *,
    computation: str,
    jobs: int = 1,
    pool: cf.Executor | None = None,
    progress: Progress | None = None,
    force: bool = False,
) -> dict[str, dict]:
    """{name: fn(path of the solution's file in `folder`)} for every solution, cached in the JSON file `path`
    under each record's `fingerprint` (the solution's content hash and `computation`, which names fn and
    its settings): a record whose fingerprint differs is computed again. On `pool` (left open) or `jobs`
    local processes."""
    cached = {} if force else read_json_record(path)
    keys = {n: fingerprint(s, computation) for n, s in solutions.items()}
    todo = [n for n in solutions if not isinstance(cached.get(n), dict) or cached[n].get("fingerprint") != keys[n]]
    results = {n: r for n, r in cached.items() if n in solutions and n not in todo}
    if todo:
        with open_pool(jobs, pool) as workers:
            if progress:
                progress(stage, 0, len(todo))
            paths = [str(solution_path(folder, solutions[n].problem)) for n in todo]
            it = workers.map(fn, paths) if workers else map(fn, paths)
            for i, (name, res) in enumerate(zip(todo, it, strict=True), 1):
                results[name] = {**res, "solution_cost": solutions[name].cost, "fingerprint": keys[name]}
                atomic_write_text(path, json.dumps(results, indent=1))
                if progress:
                    progress(stage, i, len(todo))
    atomic_write_text(path, json.dumps(results, indent=1))
    return results


def _check_one(path: str) -> dict:
    return _check(load(path))


def _check(solution: Solution) -> dict:
    """The re-integration of one solution as a dict, or {"error": ...} where it fails."""
    try:
        return asdict(reintegrate(solution))
    except RuntimeError as exc:
        return {"error": str(exc)}
