"""One folder of solutions a study works in (`Store`): the solution files by problem name, and the caches of what
was computed from them.

A cache is a JSON file of records by key, each record with its `fingerprint`: the solution's content hash and
the computation that made it (its name and settings). A record whose fingerprint differs from the one the
solution and computation give now is computed again, so a cache cannot serve a result of another solution or of
other settings. Every file is written atomically (a solution's .json last), so a study that stops resumes from
what the folder holds.
"""

from __future__ import annotations

import concurrent.futures as cf
import json
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

from mjhop.fileio import atomic_write_text, read_json_record
from mjhop.model.problem import Problem
from mjhop.ocp.tasks import Progress, open_pool
from mjhop.solution import Solution, SolutionFileError, load, solution_path


def fingerprint(solution: Solution, computation: str) -> str:
    """The key of a cached result: the solution's content hash and the computation (name and settings)."""
    return f"{solution.content_sha256()}:{computation}"


@dataclass(frozen=True)
class Store:
    """A folder of solution files (<problem name>.json / .npz) and JSON caches beside them."""

    folder: Path

    def __post_init__(self) -> None:
        object.__setattr__(self, "folder", Path(self.folder))

    def path(self, problem: Problem) -> Path:
        return solution_path(self.folder, problem)

    def load(self, problem: Problem) -> Solution | None:
        """The saved solution of `problem`; None where there is none, its file is corrupt or foreign, or it solves
        another problem of the same name (other parameters: a design file edited since): the problem is then
        solved again."""
        path = self.path(problem)
        if not path.exists():
            return None
        try:
            sol = load(path)
        except SolutionFileError:
            return None
        return sol if sol.problem == problem else None

    def load_all(self, problems: dict[str, Problem], *, unconverged: bool = False) -> dict[str, Solution]:
        """{key: saved solution} of the problems (by the caller's keys) that have a converged one saved (and, with
        `unconverged`, an unconverged one too)."""
        out = {}
        for key, problem in problems.items():
            sol = self.load(problem)
            if sol is not None and (sol.converged or unconverged):
                out[key] = sol
        return out

    def save(self, solutions: Iterable[Solution]) -> None:
        for sol in solutions:
            sol.save(self.folder)

    def cached(
        self,
        cache: str,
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
        """{key: fn(path of the solution's file here)} for every solution, cached in the JSON file `cache` under
        each record's fingerprint (`computation` names fn and its settings); `force`: every record computed
        again. Each solution must be saved here. On `pool` (left open) or `jobs` local processes; the cache is
        written after each record, so an interrupted pass keeps what it computed."""
        path = self.folder / cache
        cached = {} if force else read_json_record(path)
        keys = {n: fingerprint(s, computation) for n, s in solutions.items()}
        todo = [n for n in solutions if not isinstance(cached.get(n), dict) or cached[n].get("fingerprint") != keys[n]]
        results = {n: r for n, r in cached.items() if n in solutions and n not in todo}
        if todo:
            with open_pool(jobs, pool) as workers:
                if progress:
                    progress(stage, 0, len(todo))
                paths = [str(self.path(solutions[n].problem)) for n in todo]
                it = workers.map(fn, paths) if workers else map(fn, paths)
                for i, (name, res) in enumerate(zip(todo, it, strict=True), 1):
                    results[name] = self.record(res, solutions[name], computation)
                    atomic_write_text(path, json.dumps(results, indent=1))
                    if progress:
                        progress(stage, i, len(todo))
        atomic_write_text(path, json.dumps(results, indent=1))
        return results

    @staticmethod
    def record(result: dict, solution: Solution, computation: str) -> dict:
        """A cache record: the result with the cost and fingerprint of the solution it was computed from."""
        return {**result, "solution_cost": solution.cost, "fingerprint": fingerprint(solution, computation)}

    def write_cache(self, cache: str, records: dict[str, dict]) -> None:
        atomic_write_text(self.folder / cache, json.dumps(records, indent=1))
