"""Solves as tasks, run in this process or on a pool of processes (local, or a Dask client's executor), with
progress reported to a callback; results come back in task order."""

from __future__ import annotations

import concurrent.futures as cf
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from enum import StrEnum

from mjhop.executor import local_pool
from mjhop.model.problem import Problem
from mjhop.model.trajectory import Grid, Trajectory
from mjhop.ocp.options import SolverOptions
from mjhop.ocp.solver import StartOutcome, polish, release, solve_start

Progress = Callable[[str, int, int], None]
"""progress(stage, done, total)."""


class Kind(StrEnum):
    """What a task solves: a multistart start (coarse grid), the polish of a coarse optimum on the fine grid (or
    the long polish, on its own budget), or the release of a held design (`solver.release`)."""

    START = "start"
    POLISH = "polish"
    LONG_POLISH = "long-polish"
    RELEASE = "release"


@dataclass(frozen=True)
class Task:
    """One solve to run: its kind, problem and guess (for a polish or a release: the optimum it starts from), the
    options, and for a start its path (`sharp`), for a release its grid and whether the design is held first."""

    kind: Kind
    problem: Problem
    guess: Trajectory
    options: SolverOptions
    sharp: bool = False
    grid: Grid | None = None  # the release's grid (its design's)
    hold: bool = False  # the release's design is a sibling's, held first (see release())


def run_task(task: Task) -> StartOutcome:
    if task.kind is Kind.RELEASE:
        return release(task.problem, task.guess, task.grid, task.options, hold=task.hold)
    if task.kind in (Kind.POLISH, Kind.LONG_POLISH):
        return polish(task.problem, task.guess, task.options, long=task.kind is Kind.LONG_POLISH)
    return solve_start(task.problem, task.guess, task.options, schedule=task.options.schedule(sharp=task.sharp))


def slowest_first(task: Task) -> tuple[bool, bool, bool, float]:
    """Sort key that puts the tasks expected to take longest first: polishes and releases (fine grid) before
    coarse starts, SEA before PEA (its motor-side states and stick-slip), then gear friction before none and the
    smaller linear ratio n_l first (more of the ratio in the rubbing gearbox). A pool then starts the long
    solves first instead of leaving them to the end of a stage while the other workers idle (in a whole study
    the knee SEA polishes took 17 s median and up to 83 s, a frictionless PEA one 2 s)."""
    transmission = task.problem.params.transmission
    return (task.kind is Kind.START, task.problem.actuator != "sea", not transmission.friction, transmission.n_l)


def map_tasks(tasks: list[Task], pool: cf.Executor | None, stage: str, progress: Progress | None) -> list[StartOutcome]:
    """Run tasks in this process (pool None) or on a process pool, there submitted slowest first
    (`slowest_first`); results in task order."""
    total = len(tasks)
    if progress:
        progress(stage, 0, total)
    if pool is None:
        out = []
        for i, t in enumerate(tasks):
            out.append(run_task(t))
            if progress:
                progress(stage, i + 1, total)
        return out
    results: list[StartOutcome | None] = [None] * total
    order = sorted(range(total), key=lambda i: slowest_first(tasks[i]))
    futures = {pool.submit(run_task, tasks[i]): i for i in order}
    for done, fut in enumerate(cf.as_completed(futures), 1):
        results[futures[fut]] = fut.result()
        if progress:
            progress(stage, done, total)
    return results  # type: ignore[return-value]


Runner = Callable[[list[Task], str], list[StartOutcome]]
"""run(tasks, stage): the outcomes of `tasks`, in their order; where and how they run is the runner's own."""


def runner(pool: cf.Executor | None, progress: Progress | None = None) -> Runner:
    """The Runner that runs tasks on `pool` (None: in this process) and reports each stage to `progress`."""

    def run(tasks: list[Task], stage: str) -> list[StartOutcome]:
        return map_tasks(tasks, pool, stage, progress)

    return run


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
