"""The paper's study end to end: 18 optima (resumable), the fixed-design model check (and the release of an
unconverged free problem from its fixed-design optimum), the accuracy check by re-integration (and the
refinement on a finer mesh of an optimum that misses it), the MuJoCo replay, and the summary against the
published numbers (summary.csv, summary.md).

Directory layout under OUT:
    <transmission>-<actuator>-<cost>.npz/.json   free optima
    fixed/<...>-k<k>-nr<n_r>.npz/.json          the 12 published problems at the paper's (k, n_r)
    checks.json                                  re-integration of every optimum
    refinements.json                             each accuracy refinement: what it started from, what it gave
    validation.json                              one-hop MuJoCo replay of every optimum, callback and native
    timings.json                                 the last run's wall time per stage and its CPU time (`StageClock`)
    summary.csv, summary.md
"""

from __future__ import annotations

import concurrent.futures as cf
import resource
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

from mjhop.fileio import atomic_write_text, dumps
from mjhop.model.problem import Problem, all_problems, make_problem
from mjhop.ocp.options import SolverOptions
from mjhop.ocp.search import warm_guesses
from mjhop.ocp.tasks import Progress, open_pool
from mjhop.solution import Solution
from mjhop.studies import pipeline
from mjhop.studies.pipeline import Workers
from mjhop.studies.store import Store
from mjhop.studies.summary import published, summary_markdown, summary_rows, to_csv, validation_markdown
from mjhop.verify import accuracy, verdicts


def fixed_problem(problem: Problem, paper: dict) -> Problem:
    """The problem with k and n_r held at the paper's optimum (n_r = n / n_l)."""
    n_r = max(1.0, paper["n"] / problem.params.transmission.n_l)
    return make_problem(
        problem.actuator, problem.cost_fn, problem.transmission, fix_k=paper["k"], fix_nr=n_r, params=problem.params
    )


class StageClock:
    """The wall time [s] of each stage of one run, in the order the stages ran (a stage that runs twice adds
    up; stages that run beside each other overlap), and the run's CPU time [s]: this process's and, once its
    pool is closed, the worker processes'. Why whole-run CPU only: a pool's workers outlive every stage, and
    the operating system reports a child's CPU time once it has exited."""

    def __init__(self) -> None:
        self.wall: dict[str, float] = {}
        self._lock = threading.Lock()
        self._cpu0 = time.process_time()
        self._children0 = resource.getrusage(resource.RUSAGE_CHILDREN)

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        t0 = time.perf_counter()
        try:
            yield
        finally:
            with self._lock:
                self.wall[name] = round(self.wall.get(name, 0.0) + time.perf_counter() - t0, 3)

    def timed(self, name: str, fn: Callable):
        """fn, timed as stage `name` when called."""

        def run(*args, **kwargs):
            with self.stage(name):
                return fn(*args, **kwargs)

        return run

    def record(self) -> dict:
        now = resource.getrusage(resource.RUSAGE_CHILDREN)
        children = (now.ru_utime + now.ru_stime) - (self._children0.ru_utime + self._children0.ru_stime)
        return {
            "wall_s": dict(self.wall),
            "cpu_s": {"this process": round(time.process_time() - self._cpu0, 3), "workers": round(children, 3)},
        }

    def write(self, out: Path) -> None:
        atomic_write_text(Path(out) / "timings.json", dumps(self.record(), indent=1))


@dataclass(frozen=True)
class ReproduceResult:
    solutions: dict[str, Solution]
    fixed: dict[str, Solution]
    checks: dict[str, dict]
    rows: list[dict]
    summary_markdown: str
    clock: StageClock = field(default_factory=StageClock, repr=False, compare=False)
    validation: dict[str, dict] = field(default_factory=dict, repr=False, compare=False)

    @property
    def all_converged(self) -> bool:
        return len(self.solutions) == 18 and all(s.converged for s in self.solutions.values())

    def failed_checks(self) -> list[str]:
        """'<name>: <verdict line>' for each free optimum that fails its re-integration (`accuracy.verdict`)
        or either MuJoCo replay (`verdicts.replay`, callback and native actuation); empty when all pass."""
        out = []
        for name, sol in self.solutions.items():
            checked = [accuracy.verdict(self.checks.get(name, {}), converged=sol.converged)] + [
                verdicts.replay(self.validation.get(name, {}).get(form), converged=sol.converged)
                for form in ("callback", "native")
            ]
            out += [f"{name}: {v.line()}" for v in checked if not v.passes]
        return out


def _solve_missing(store: Store, problems: dict[str, Problem], existing, options, workers, own_sources=None):
    """`existing` with the problems it lacks solved, each warm-started from the related optima among
    `existing` and its own sources (`own_sources`: {problem name: {label: solution}}; `search.warm_guesses`)."""
    missing = {name: p for name, p in problems.items() if name not in existing}
    own = own_sources or {}
    warm = {p.name: warm_guesses(p, {**existing, **own.get(p.name, {})}, related_only=True) for p in missing.values()}
    return pipeline.solve(store, missing, existing, options, workers, warm=warm)


def _fixed_designs(out, problems, solutions, pub, options, workers, *, force, retry_unconverged):
    """{free problem name: its problem solved with k and n_r held at the paper's values (`pub`)} for the
    published problems (saved in OUT/fixed, resumable as the free optima), each warm-started from its own free
    optimum (and, as any problem of the multistart, from its neighbours' coarse optima).

    Why its own free optimum only, not the related free optima as a free problem's: in a whole study every
    fixed-design warm start from a related free optimum reached a coarse optimum that the one from the problem's
    own free optimum or a cold start reached too (or, on the two infeasible held designs, failed with them),
    at about a quarter of the fixed designs' IPOPT time."""
    store = Store(out / "fixed")
    fixed_problems = {
        p.name: fixed_problem(p, pub[p.transmission][p.actuator][p.cost_fn]) for p in problems if p.transmission in pub
    }
    by_name = {fp.name: fp for fp in fixed_problems.values()}
    existing = {} if force else store.load_all(by_name, unconverged=not retry_unconverged)
    existing = pipeline.feasible(store, existing, existing.values())
    twins = {fp.name: {f"free:{free}": solutions[free]} for free, fp in fixed_problems.items() if free in solutions}
    solved = _solve_missing(store, by_name, existing, options, workers, own_sources=twins)
    return {free: solved[fp.name] for free, fp in fixed_problems.items() if fp.name in solved}


def run(
    out: Path,
    *,
    options: SolverOptions | None = None,
    jobs: int = 1,
    force: bool = False,
    progress: Progress | None = None,
    problems: list[Problem] | None = None,
    retry_unconverged: bool = True,
    chain: bool = False,
    clock: StageClock | None = None,
) -> ReproduceResult:
    """Solve (or resume) everything and write the summary; see the module docstring.

    retry_unconverged: on resume, solve saved unconverged problems again (the default); False keeps them,
    each as the cheapest feasible design known (`pipeline.feasible`). chain: the chain pass
    (`pipeline.chain`) over the optima solved in this run; problems loaded on a resume are left as they are,
    and so are unconverged ones (`fallbacks.chain_many` chains converged optima only: the failing polishes of
    unconverged ones made the pass cost 29 minutes on 2 cores, and a resume retries them anyway). Off by
    default: on the paper's 18 problems the multistart's own neighbour round finds what the chain would (the
    shipped optima's records: the chain improved two, by 7.9e-6 and 1.7e-5; a whole study without it gave
    every optimum of `models/optima` again, to 1e-6 but for those two, in 0.8x the time, BENCHMARKS.md).

    All of it runs on one pool of `jobs` worker processes, so each worker builds its solvers once (about
    17 s per worker for the coarse and polish kinds). The accuracy refinement of the free optima (one long
    solve where an optimum misses the requirement: 118-264 s on one core) runs beside the fixed-design
    problems instead of after them: neither depends on the other, since both start from the (chained) free
    optima.

    Writes OUT/timings.json (`StageClock`): `clock`, if given, goes on timing what the caller adds (the report)."""
    clock = clock or StageClock()
    options = options or SolverOptions()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    problems = problems or all_problems()
    pub = published()

    store = Store(out)
    named = {p.name: p for p in problems}
    with open_pool(jobs) as pool:
        workers = Workers(pool, progress)
        existing = {} if force else store.load_all(named, unconverged=not retry_unconverged)
        existing = pipeline.feasible(store, existing, existing.values())
        with clock.stage("solve"):
            solutions = _solve_missing(store, named, existing, options, workers)
        if chain:
            targets = [name for name in named if name in solutions and name not in existing]
            with clock.stage("chain"):
                solutions = pipeline.chain(store, solutions, targets, options, workers)

        fixed, (solutions, checks) = _beside(
            clock.timed(
                "fixed designs",
                partial(
                    _fixed_designs,
                    out,
                    problems,
                    solutions,
                    pub,
                    options,
                    workers,
                    force=force,
                    retry_unconverged=retry_unconverged,
                ),
            ),
            clock.timed("accuracy", partial(pipeline.accurate, store, solutions, options, workers, force=force)),
            parallel=pool is not None,
        )
        settled = solutions
        with clock.stage("release"):
            solutions = pipeline.release(store, solutions, [*fixed.values(), *solutions.values()], options, workers)
        solutions = pipeline.feasible(store, solutions, [*solutions.values(), *fixed.values()])
        changed = {n: s for n, s in solutions.items() if s is not settled[n]}
        if changed:  # released or replaced by a sibling's design: re-integrated (and refined) in turn
            with clock.stage("accuracy"):
                solutions, checks = pipeline.accurate(store, solutions, options, workers, among=changed)
        with clock.stage("MuJoCo validation"):
            validation = pipeline.validate(store, solutions, workers, force=force)
    with clock.stage("summary"):
        rows = summary_rows(solutions, fixed, checks, pub)
        md = summary_markdown(rows, solutions, pub) + validation_markdown(solutions, validation)
        atomic_write_text(out / "summary.md", md)
        atomic_write_text(out / "summary.csv", to_csv(rows))
    clock.write(out)
    return ReproduceResult(solutions, fixed, checks, rows, md, clock, validation)


def _beside(main, side, *, parallel: bool):
    """(main(), side()), with `side` run in a thread beside `main` where `parallel` (both only submit work to a
    process pool; without one they would share this process's solvers, so they run one after the other)."""
    if not parallel:
        second = side()
        return main(), second
    with cf.ThreadPoolExecutor(1) as thread:
        second = thread.submit(side)
        return main(), second.result()
