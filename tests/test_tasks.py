"""Tasks on a pool: submitted slowest first, their results back in task order."""

import concurrent.futures as cf

from mjhop.model.problem import make_problem
from mjhop.ocp import search, tasks
from mjhop.ocp.options import SolverOptions
from mjhop.ocp.tasks import Kind, Task


class RecordingPool(cf.Executor):
    """An executor that runs each task at once and records the order of submission."""

    def __init__(self) -> None:
        self.submitted: list[str] = []

    def submit(self, fn, task):
        self.submitted.append(label(task))
        fut: cf.Future = cf.Future()
        fut.set_result(fn(task))
        return fut


def label(task: Task) -> str:
    return f"{task.kind}:{task.problem.name}"


def test_a_pool_gets_the_slow_tasks_first_and_the_results_come_back_in_task_order(monkeypatch):
    """Polishes before starts, SEA before PEA, the knee (gear friction, n_l 2) before the ballscrew (n_l 200)
    before the frictionless case: the order `slowest_first` gives; the outcomes keep the caller's order."""
    monkeypatch.setattr(tasks, "run_task", label)
    names = [("pea", "frictionless"), ("sea", "ballscrew"), ("sea", "knee"), ("pea", "knee")]
    problems = [make_problem(a, "el", t) for a, t in names]
    guess = search.cold_guesses(problems[0], 1)[0]
    options = SolverOptions()
    todo = [Task(kind, p, guess, options) for kind in (Kind.START, Kind.POLISH) for p in problems]
    pool = RecordingPool()
    out = tasks.map_tasks(todo, pool, "stage", None)
    assert out == [label(t) for t in todo]
    expected = [
        f"{kind}:{t}-{a}-el"
        for kind in ("polish", "start")
        for a, t in [("sea", "knee"), ("sea", "ballscrew"), ("pea", "knee"), ("pea", "frictionless")]
    ]
    assert pool.submitted == expected
