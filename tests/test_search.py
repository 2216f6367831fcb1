"""The multistart's policy, driven with stand-in runners: which starts are solved, which coarse optima are
polished, and when a polish is repeated or another candidate polished."""

from dataclasses import replace

import numpy as np
import pytest

from mjhop.model.params import HopperParams
from mjhop.model.problem import make_problem
from mjhop.model.trajectory import Grid, Origin, Step
from mjhop.ocp import search, solver
from mjhop.ocp import tasks as ocp_tasks
from mjhop.ocp.guesses import GuessSpec, build, default_specs
from mjhop.ocp.options import SolverOptions
from mjhop.ocp.search import adapt
from mjhop.ocp.tasks import Kind
from mjhop.solution import Status


def test_adapt_keeps_the_overall_ratio():
    g = build("pea", HopperParams(), GuessSpec("passive", 20.0, 400.0))
    target = make_problem("pea", "el", "knee")
    a = adapt(g, 1.0, target, Origin(Step.WARM, "x"))
    assert a.n_r * 2.0 == pytest.approx(400.0)
    np.testing.assert_allclose(a.control_T, g.control_T)


def test_odd_cold_starts_take_the_sharp_path_only_where_the_gear_friction_is_small():
    """eps_max = n_r^gamma: the ballscrew's PEA guesses (n_r <= 4) keep the sharp path on every odd start; the
    knee's (n_r >= 20, eps_max <= 0.75) take the gentle one throughout; without friction (frictionless, or n_r
    held at 1: T_f = 0) alpha multiplies nothing and no start is sharp. The SEA's starts are gentle unless
    `sharp_actuators` names it, and then follow the same rule."""
    from mjhop.ocp.search import _sharp, cold_guesses

    cases = (
        ("frictionless", None, False),
        ("ballscrew", None, True),
        ("ballscrew", 1.0, False),
        ("ballscrew", 2.5, True),
        ("knee", None, False),
    )
    for actuators in (("pea",), ("pea", "sea")):
        opts = SolverOptions(sharp_actuators=actuators)
        for actuator in ("pea", "sea"):
            for transmission, fix_nr, odd_sharp in cases:
                p = make_problem(actuator, "mech", transmission, fix_nr=fix_nr)
                flags = [_sharp(p, g, i, opts) for i, g in enumerate(cold_guesses(p, 8))]
                expected = [odd_sharp and actuator in actuators and i % 2 == 1 for i in range(8)]
                assert flags == expected, (actuators, actuator, transmission, fix_nr)
    with pytest.raises(ValueError, match="sharp_min_efficiency"):
        SolverOptions(sharp_min_efficiency=1.5)
    with pytest.raises(ValueError, match="sharp_actuators"):
        SolverOptions(sharp_actuators=("SEA",))


def test_polish_candidates_are_distinct_optima():
    from mjhop.ocp.search import _polish_candidates
    from mjhop.ocp.solver import StartOutcome
    from mjhop.solution import StartRecord

    def outcome(cost, label):
        return StartOutcome(
            "p", StartRecord(Origin.parse(label), Status.SOLVE_SUCCEEDED, True, cost, 1, 0.1, (2, 2, 2)), None
        )

    ranked = [outcome(0.25, "a"), outcome(0.25 * (1 + 1e-9), "b"), outcome(0.30, "c")]
    assert [o.record.label for o in _polish_candidates(ranked, 2)] == ["a", "c"]
    assert [o.record.label for o in _polish_candidates(ranked[:2], 2)] == ["a"]


def test_repeated_cold_starts_of_a_held_design_are_solved_once():
    """With k and n_r held, the cold starts' designs collapse onto the held one: the SEA's 8 specs give 6
    distinct guesses; the repeats (deterministic solves, nothing new to find) are dropped, the rest kept."""
    from mjhop.ocp.search import _unique_starts, cold_guesses
    from mjhop.ocp.tasks import Task

    held = make_problem("sea", "el", "ballscrew", fix_k=23.4, fix_nr=2.5)
    tasks = [Task(Kind.START, held, g, SolverOptions()) for g in cold_guesses(held, 8)]
    labels = [t.guess.label for t in tasks]
    assert len(set(labels)) < len(labels)
    kept = _unique_starts(tasks)
    assert sorted(t.guess.label for t in kept) == sorted(set(labels))
    free = make_problem("sea", "el", "ballscrew")
    assert len(_unique_starts([Task(Kind.START, free, g, SolverOptions()) for g in cold_guesses(free, 8)])) == 8


def test_without_friction_a_held_designs_sharp_and_gentle_starts_are_one_start():
    """Frictionless SEA at the paper's C_el design: its 8 cold specs collapse onto 4 distinct guesses, each
    solved once (the sharp path would repeat the gentle one exactly: alpha multiplies T_f = 0)."""

    held = make_problem("sea", "el", "frictionless", fix_k=186.0, fix_nr=797.0)
    seen = []

    def record(tasks, stage):
        seen.extend((t.guess.label, t.sharp) for t in tasks)
        return []

    search._rounds([held], SolverOptions(), record, {})
    labels = [label for label, _ in seen]
    assert len(labels) == len(set(labels)) == 4 and not any(sharp for _, sharp in seen)


def _fake_polish(fine: dict[str, float | None]):
    """A runner (`tasks.Runner`) standing in for the polish: each task's coarse label maps to its fine cost
    (None: the polish fails). Returns (the runner, the list of coarse labels it polished, in order)."""
    from dataclasses import replace

    from mjhop.solution import StartRecord

    seen: list[str] = []

    def run(tasks, stage):
        out = []
        for t in tasks:
            seen.append(t.guess.label)
            cost = fine[t.guess.label]
            record = StartRecord(
                t.guess.origin.then(Step.POLISH),
                Status.SOLVE_SUCCEEDED if cost else Status.MAX_CPU_TIME,
                cost is not None,
                cost or float("nan"),
                10,
                0.1,
                (48, 40, 48),
            )
            out.append(solver.StartOutcome(t.problem.name, record, replace(t.guess, origin=record.origin)))
        return out

    return run, seen


def _coarse_outcomes(problem, costs: dict[str, float]):
    from dataclasses import replace

    from mjhop.solution import StartRecord

    guess = build(problem.actuator, problem.params, default_specs(problem.actuator, 1.0, 1)[0])
    return [
        solver.StartOutcome(
            problem.name,
            StartRecord(Origin.parse(label), Status.SOLVE_SUCCEEDED, True, c, 10, 0.1, (24, 20, 24)),
            replace(guess, origin=Origin.parse(label)),
        )
        for label, c in costs.items()
    ]


def test_a_repeated_coarse_optimum_is_polished_only_where_its_polish_failed():
    """The same coarse optimum polishes to the same fine one: a second start that reached it takes a free
    polish slot only where the first start's polish failed."""

    problem = make_problem("pea", "el", "frictionless")
    coarse = _coarse_outcomes(problem, {"a": 0.25, "b": 0.25 * (1 + 1e-7)})
    options = SolverOptions(polish_candidates=2, extra_polishes=0)
    for fine_a, expected in ((0.24, ["a"]), (None, ["a", "b"])):
        run, seen = _fake_polish({"a": fine_a, "b": 0.24})
        chosen = {problem.name: search._polish_candidates(coarse, 2)}
        tasks = [ocp_tasks.Task(Kind.POLISH, problem, o.trajectory, options) for o in chosen[problem.name]]
        polished = solver.by_problem(run(tasks, "polish"))
        search._polish_repeats([problem], {problem.name: coarse}, chosen, polished, options, run)
        assert seen == expected
        assert [o.record.converged for o in polished[problem.name]] == [fine_a is not None, True][: len(expected)]


def test_coarse_optima_polished_before_are_not_polished_again(coarse_solution):
    """A warm-only pass (the chain) whose starts reach only coarse optima polished before polishes nothing
    and reports no optimum (a coarse start is never one); a start that reaches a new one is polished."""
    from dataclasses import replace

    from mjhop.solution import StartRecord

    problem = coarse_solution.problem
    grid = coarse_solution.grid.intervals
    polishes: list[str] = []

    def fake_run(tasks, stage):
        out = []
        for t in tasks:
            label = t.guess.label
            if t.kind is Kind.POLISH:
                polishes.append(label)
                label = f"polish[{label}]"
            cost = {"x": 0.25, "y": 0.27}[t.guess.label] * (0.9 if t.kind is Kind.POLISH else 1.0)
            record = StartRecord(Origin.parse(label), Status.SOLVE_SUCCEEDED, True, cost, 10, 0.1, grid)
            out.append(
                solver.StartOutcome(
                    problem.name, record, replace(coarse_solution.trajectory, origin=Origin.parse(label))
                )
            )
        return out

    warm = {problem.name: [replace(coarse_solution.trajectory, origin=Origin(Step.GUESS, x)) for x in ("x", "y")]}
    options = replace(SolverOptions(), fine_grid=coarse_solution.grid, extra_polishes=0)

    def run(problems, options, **kw):
        return search.solve_many(problems, options, run=fake_run, **kw)

    nothing_new = run([problem], options, warm=warm, warm_only=True, polished_before={problem.name: (0.25, 0.27)})
    assert polishes == [] and not nothing_new[problem.name].converged
    assert nothing_new[problem.name].status == Status.NOT_POLISHED
    one_new = run([problem], options, warm=warm, warm_only=True, polished_before={problem.name: (0.25 * (1 + 1e-7),)})
    assert polishes == ["y"] and one_new[problem.name].converged


def test_the_coarse_costs_a_record_shows_polished():
    """Polish records name their coarse start by origin; a failed polish, a coarse start without a polish, an
    origin shared by coarse starts of different costs and a solve on another grid give nothing."""
    from mjhop.ocp.search import polished_coarse_costs
    from mjhop.solution import StartRecord

    def rec(label, cost, converged=True, grid=(2, 2, 2)):
        return StartRecord(Origin.parse(label), Status.SOLVE_SUCCEEDED, converged, cost, 1, 0.1, grid)

    fine = (4, 4, 4)
    records = (
        rec("a", 0.3),
        rec("b", 0.4),
        rec("c", 0.5),
        rec("w", 0.6),
        rec("w", 0.7),
        rec("polish[a]", 0.29, grid=fine),
        rec("polish[b]", float("nan"), converged=False, grid=fine),
        rec("polish[w]", 0.55, grid=fine),
        rec("refine[polish[a]]", 0.28, grid=(6, 6, 6)),
        rec("polish[refine[polish[a]]]", 0.27, grid=fine),
    )

    class Record:
        starts = records

    assert polished_coarse_costs(Record(), Grid((2, 2, 2))) == (0.3,)


def test_a_long_polish_rescues_a_problem_whose_polishes_hit_their_limit():
    """Ordinary polishes starved of CPU time fail; the long polish (own budget) converges; without it, none."""
    from dataclasses import replace

    from mjhop.ocp.search import solve
    from tests.conftest import COARSE

    problem = make_problem("pea", "el", "frictionless")
    starved = replace(
        COARSE,
        starts=1,
        polish_candidates=1,
        polish=replace(COARSE.polish, max_cpu_s=0.005),
        long_polish=replace(COARSE.long_polish, max_cpu_s=60.0),
    )
    rescued = solve(problem, starved)
    assert rescued.converged
    assert [r.origin.step for r in rescued.starts][1:] == [Step.POLISH, Step.LONG_POLISH]
    assert not solve(problem, replace(starved, long_polish=replace(starved.long_polish, max_cpu_s=0.0))).converged


def test_a_polish_that_lost_its_coarse_basin_polishes_the_next_candidate():
    """Candidates go to the fine grid cheapest first; while the best polish converged more than the margin
    above the next distinct coarse optimum's cost, that one is polished too (a coarse optimum can be an
    artefact of the coarse grid), up to extra_polishes. Polishes near their coarse cost stop it."""

    from mjhop.solution import StartRecord

    problem = make_problem("sea", "mech", "frictionless")
    guess = build(problem.actuator, problem.params, default_specs("sea", 1.0, 1)[0])

    def outcome(label, cost, converged=True):
        record = StartRecord(Origin.parse(label), Status.SOLVE_SUCCEEDED, converged, cost, 10, 0.1, (24, 20, 24))
        return solver.StartOutcome(problem.name, record, replace(guess, origin=Origin.parse(label)))

    coarse = [outcome(f"c{i}", c) for i, c in enumerate((0.20, 0.201, 0.23, 0.24, 0.25))]
    fine = {"c0": 1.1, "c1": 1.1, "c2": 1.05, "c3": 0.22, "c4": 0.21}  # what polishing each would give
    polished_labels = []

    def run(tasks, stage):
        polished_labels.extend(t.guess.label for t in tasks)
        return [outcome(f"polish[{t.guess.label}]", fine[t.guess.label]) for t in tasks]

    options = SolverOptions(polish_candidates=2, extra_polishes=3, extra_polish_margin=0.1)
    first_two = [ocp_tasks.Task(Kind.POLISH, problem, o.trajectory, options) for o in coarse[:2]]
    polished = {problem.name: run(first_two, "polish")}
    search._polish_further([problem], {problem.name: coarse}, polished, options, run)
    assert polished_labels == ["c0", "c1", "c2", "c3"]  # c3's 0.22 is within 10 % of c4's 0.25: stop
    assert min(o.record.cost for o in polished[problem.name]) == 0.22

    polished_labels.clear()
    polished = {problem.name: run(first_two, "polish")}
    search._polish_further([problem], {problem.name: coarse}, polished, replace(options, extra_polishes=1), run)
    assert polished_labels == ["c0", "c1", "c2"]  # the cap
