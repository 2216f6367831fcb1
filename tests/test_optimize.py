"""One problem solved on a coarse grid inside the default test run, and its books."""

import itertools
from dataclasses import replace

import numpy as np
import pytest

from mjhop.model.params import HopperParams
from mjhop.model.problem import make_problem
from mjhop.model.trajectory import Grid
from mjhop.ocp import search, solver
from mjhop.ocp import tasks as ocp_tasks
from mjhop.ocp.collocation import Transcription
from mjhop.ocp.guesses import GuessSpec, build, default_specs
from mjhop.ocp.options import SolverOptions
from mjhop.ocp.search import adapt
from mjhop.ocp.solver import transcription


def test_coarse_solve_converges_near_the_paper(coarse_solution):
    sol = coarse_solution
    assert sol.converged, sol.status
    assert sol.status in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    # paper: frictionless PEA C_el = 0.25; a coarse grid is allowed 15 %
    assert sol.cost == pytest.approx(0.25, rel=0.15)
    assert sol.cost_exact <= sol.cost + 1e-12  # softplus >= max
    assert 0.0 < sol.cost - sol.cost_exact < 0.001 * np.log(2) * sol.period + 1e-9


def test_optimum_is_periodic_and_at_apex(coarse_solution):
    sol = coarse_solution
    x = sol.trajectory.phases
    np.testing.assert_allclose(x[2].x[-1], x[0].x[0], atol=1e-7)
    assert x[0].x[0][0] == pytest.approx(1.3, abs=1e-8)
    assert x[0].x[0][2] == pytest.approx(0.0, abs=1e-8)
    assert x[0].x[-1][0] - x[0].x[-1][1] == pytest.approx(0.0, abs=1e-8)  # touchdown: foot on ground


def test_energy_books_close_on_the_periodic_orbit(coarse_solution):
    """Net motor work = damping + friction + impact losses over one period (stored energy returns)."""
    b = coarse_solution.breakdown
    assert abs(b.residual_rel) < 1e-3
    assert b.positive_work > 0 and b.negative_work <= 0 and b.thermal > 0


def test_bounds_hold_at_the_optimum(coarse_solution):
    sol = coarse_solution
    p = sol.params
    for ph in (0, 2):
        l = sol.trajectory.phases[ph].x[:, 1]
        assert l.min() >= p.bounds.l[0] - 1e-8 and l.max() <= p.bounds.l[1] + 1e-8
    assert np.max(np.abs(sol.trajectory.control_T)) <= p.T_mmax * (1 + 1e-9)
    assert p.bounds.k[0] <= sol.k <= p.bounds.k[1]


def test_fixed_design_is_held():
    problem = make_problem("pea", "el", "frictionless", fix_k=7.8, fix_nr=103.0)
    tc = Transcription("pea", Grid((6, 5, 6)))
    lb, ub = tc.bounds(problem.params, fix_k=problem.fix_k, fix_nr=problem.fix_nr)
    assert np.exp(lb[:2]) == pytest.approx([7.8, 103.0]) and np.exp(ub[:2]) == pytest.approx([7.8, 103.0])


def test_pack_unpack_round_trip():
    tc = Transcription("sea", Grid((6, 5, 6)))
    p = HopperParams()
    g = build("sea", p, GuessSpec("clamp", 50.0, 300.0))
    w = tc.pack(g, p.T_mmax)
    traj = tc.unpack_numeric(w, p.T_mmax)
    np.testing.assert_allclose(tc.pack(traj, p.T_mmax), w, atol=1e-12)


def test_motor_velocity_scaling_changes_variables_not_the_problem():
    """The SEA's NLP variable for ud is 100 ud; the costs, constraints and bounds in physical units are
    those of the unscaled transcription (scale 1), so the same trajectory is equally feasible and costly."""
    grid = Grid((6, 5, 6))
    tc = Transcription("sea", grid)
    plain = Transcription("sea", grid)
    plain.scale = np.ones(plain.nw)
    p = HopperParams(transmission="knee")
    g = build("sea", p, GuessSpec("clamp", 50.0, 150.0))
    x, w = tc.pack(g, p.T_mmax), plain.pack(g, p.T_mmax)
    ud = tc.model.layout.flight.index("ud")
    first_flight = slice(tc.slices[2].start, tc.slices[2].stop)
    np.testing.assert_allclose(x[first_flight][ud :: tc.nx[0]], 100.0 * w[first_flight][ud :: tc.nx[0]])
    par = tc.parameters(p, "mech", sigma=1e-3, alpha=100.0)
    tc.nlp, plain.nlp  # noqa: B018 (builds the constraint and cost functions)
    for fn in ("constraint_function", "cost_function"):
        np.testing.assert_allclose(np.asarray(getattr(tc, fn)(x, par)), np.asarray(getattr(plain, fn)(w, par)))
    (lb, ub), (lb0, ub0) = tc.bounds(p), plain.bounds(p)
    np.testing.assert_allclose(lb * tc.scale, lb0)
    np.testing.assert_allclose(ub * tc.scale, ub0)
    assert tc.violation(g, p, alpha=100.0) == pytest.approx(plain.violation(g, p, alpha=100.0))
    assert np.all(Transcription("pea", grid).scale == 1.0)


def test_guesses_cover_the_paper_strategies():
    assert {s.strategy for s in default_specs("pea", 1.0, 8)} == {"clamp", "passive", "oscillate"}
    assert {s.strategy for s in default_specs("sea", 1.0, 8)} == {"clamp", "passive"}
    specs = default_specs("pea", 200.0, 12)
    assert len(set(specs)) == 12 and all(s.n_r >= 1.0 for s in specs)


def test_adapt_keeps_the_overall_ratio():
    g = build("pea", HopperParams(), GuessSpec("passive", 20.0, 400.0))
    target = make_problem("pea", "el", "knee")
    a = adapt(g, 1.0, target, "x")
    assert a.n_r * 2.0 == pytest.approx(400.0)
    np.testing.assert_allclose(a.control_T, g.control_T)


def test_schedule_ends_at_the_paper_smoothing():
    opts = SolverOptions()
    coarse, fine = opts.schedule(), opts.polish_schedule()
    assert len(coarse) == opts.stages and coarse[0] == (0.05, 0.1) and coarse[-1][0] == pytest.approx(0.001)
    assert opts.schedule(sharp=True)[0][1] == 10.0
    assert all(a[0] > b[0] and a[1] <= b[1] for a, b in itertools.pairwise(coarse))
    assert fine[-1] == pytest.approx((0.001, 100.0)) and fine[0] == coarse[-opts.polish_sigma_stages]
    assert opts.polish_schedule(friction=False) == coarse[-opts.polish_sigma_stages :]


def test_odd_cold_starts_take_the_sharp_path_only_where_the_gear_friction_is_small():
    """eps_max = n_r^gamma: the ballscrew's guesses (n_r <= 4) keep the sharp path on every odd start; the
    knee's (n_r >= 20, eps_max <= 0.75) take the gentle one throughout; without friction (frictionless, or n_r
    held at 1: T_f = 0) alpha multiplies nothing and no start is sharp."""
    from mjhop.ocp.search import _sharp, cold_guesses

    opts = SolverOptions()
    cases = (
        ("frictionless", None, False),
        ("ballscrew", None, True),
        ("ballscrew", 1.0, False),
        ("ballscrew", 2.5, True),
        ("knee", None, False),
    )
    for transmission, fix_nr, odd_sharp in cases:
        p = make_problem("sea", "mech", transmission, fix_nr=fix_nr)
        flags = [_sharp(p, g, i, opts) for i, g in enumerate(cold_guesses(p, 8))]
        assert flags == [odd_sharp and i % 2 == 1 for i in range(8)], (transmission, fix_nr)
    with pytest.raises(ValueError, match="sharp_min_efficiency"):
        SolverOptions(sharp_min_efficiency=1.5)


def test_polish_candidates_are_distinct_optima():
    from mjhop.ocp.search import _polish_candidates
    from mjhop.ocp.solver import StartOutcome
    from mjhop.solution import StartRecord

    def outcome(cost, label):
        return StartOutcome("p", StartRecord(label, "Solve_Succeeded", True, cost, 1, 0.1, (2, 2, 2)), None)

    ranked = [outcome(0.25, "a"), outcome(0.25 * (1 + 1e-9), "b"), outcome(0.30, "c")]
    assert [o.record.label for o in _polish_candidates(ranked, 2)] == ["a", "c"]
    assert [o.record.label for o in _polish_candidates(ranked[:2], 2)] == ["a"]


def test_repeated_cold_starts_of_a_held_design_are_solved_once():
    """With k and n_r held, the cold starts' designs collapse onto the held one: the SEA's 8 specs give 6
    distinct guesses; the repeats (deterministic solves, nothing new to find) are dropped, the rest kept."""
    from mjhop.ocp.search import _unique_starts, cold_guesses
    from mjhop.ocp.tasks import Task

    held = make_problem("sea", "el", "ballscrew", fix_k=23.4, fix_nr=2.5)
    tasks = [Task("start", held, g, SolverOptions()) for g in cold_guesses(held, 8)]
    labels = [t.guess.label for t in tasks]
    assert len(set(labels)) < len(labels)
    kept = _unique_starts(tasks)
    assert sorted(t.guess.label for t in kept) == sorted(set(labels))
    free = make_problem("sea", "el", "ballscrew")
    assert len(_unique_starts([Task("start", free, g, SolverOptions()) for g in cold_guesses(free, 8)])) == 8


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
                f"polish[{t.guess.label}]",
                "Solve_Succeeded" if cost else "Maximum_CpuTime_Exceeded",
                cost is not None,
                cost or float("nan"),
                10,
                0.1,
                (48, 40, 48),
            )
            out.append(solver.StartOutcome(t.problem.name, record, replace(t.guess, label=record.label)))
        return out

    return run, seen


def _coarse_outcomes(problem, costs: dict[str, float]):
    from dataclasses import replace

    from mjhop.solution import StartRecord

    guess = build(problem.actuator, problem.params, default_specs(problem.actuator, 1.0, 1)[0])
    return [
        solver.StartOutcome(
            problem.name,
            StartRecord(label, "Solve_Succeeded", True, c, 10, 0.1, (24, 20, 24)),
            replace(guess, label=label),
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
        tasks = [ocp_tasks.Task("polish", problem, o.trajectory, options) for o in chosen[problem.name]]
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
            if t.kind == "polish":
                polishes.append(label)
                label = f"polish[{label}]"
            cost = {"x": 0.25, "y": 0.27}[t.guess.label] * (0.9 if t.kind == "polish" else 1.0)
            record = StartRecord(label, "Solve_Succeeded", True, cost, 10, 0.1, grid)
            out.append(solver.StartOutcome(problem.name, record, replace(coarse_solution.trajectory, label=label)))
        return out

    warm = {problem.name: [replace(coarse_solution.trajectory, label=x) for x in ("x", "y")]}
    options = replace(SolverOptions(), fine_grid=coarse_solution.grid, extra_polishes=0)

    def run(problems, options, **kw):
        return search.solve_many(problems, options, run=fake_run, **kw)

    nothing_new = run([problem], options, warm=warm, warm_only=True, polished_before={problem.name: (0.25, 0.27)})
    assert polishes == [] and not nothing_new[problem.name].converged
    assert nothing_new[problem.name].status == search.NOT_POLISHED
    one_new = run([problem], options, warm=warm, warm_only=True, polished_before={problem.name: (0.25 * (1 + 1e-7),)})
    assert polishes == ["y"] and one_new[problem.name].converged


def test_the_coarse_costs_a_record_shows_polished():
    """Polish records name their coarse start by label; a failed polish, a coarse start without a polish, a
    label shared by coarse starts of different costs and a solve on another grid give nothing."""
    from mjhop.ocp.search import polished_coarse_costs
    from mjhop.solution import StartRecord

    def rec(label, cost, converged=True, grid=(2, 2, 2)):
        return StartRecord(label, "Solve_Succeeded", converged, cost, 1, 0.1, grid)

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
    starved = replace(COARSE, starts=1, polish_candidates=1, polish_max_cpu_s=0.005, long_polish_max_cpu_s=60.0)
    rescued = solve(problem, starved)
    assert rescued.converged
    assert [r.label.split("[")[0] for r in rescued.starts][1:] == ["polish", "long-polish"]
    assert not solve(problem, replace(starved, long_polish_max_cpu_s=0.0)).converged


class _StepLimitedSolver:
    """Stands in for IPOPT: a stage converges only if alpha grew by at most `max_ratio` since the last
    converged stage (a continuation that cannot take long steps). Records the alphas it was asked for."""

    def __init__(self, log: list[float], max_ratio: float):
        self.log, self.max_ratio, self.last = log, max_ratio, None
        self._stats = {}

    def __call__(self, *, x0, p, **_):
        import numpy as np

        from mjhop.model.dynamics import PARAM_NAMES

        alpha = float(np.asarray(p).ravel()[PARAM_NAMES.index("alpha")])
        self.log.append(alpha)
        ok = self.last is None or alpha <= self.last * self.max_ratio
        self._stats = {"return_status": "Solve_Succeeded" if ok else "Maximum_Iterations_Exceeded", "iter_count": 1}
        if ok:
            self.last = alpha
        x = np.asarray(x0, dtype=float)
        return {"x": x, "f": 1.0, "lam_x": np.zeros_like(x), "lam_g": np.zeros(1)}

    def stats(self):
        return self._stats


def _run_schedule(monkeypatch, schedule, max_ratio, **options):
    """solve_start over `schedule` with the step-limited stand-in; (record, alphas tried)."""
    from dataclasses import replace

    from tests.conftest import COARSE

    log: list[float] = []
    fake = _StepLimitedSolver(log, max_ratio)
    monkeypatch.setattr(solver, "ipopt_solver", lambda *a, **k: fake)
    problem = make_problem("pea", "el", "knee")
    guess = search.cold_guesses(problem, 1)[0]
    out = solver.solve_start(problem, guess, replace(COARSE, **options), schedule=schedule)
    return out.record, log


def test_a_continuation_step_that_fails_is_halved_until_it_converges(monkeypatch):
    """alpha 10 -> 100 in one step is too long for a solver that takes at most x4: halved (geometrically)
    into 10 -> 31.6 -> 100, both within reach, and the start ends converged at alpha 100."""
    record, tried = _run_schedule(monkeypatch, [(1e-3, 10.0), (1e-3, 100.0)], max_ratio=4.0, max_splits=3)
    assert record.converged
    # cold 10; the step to 100 fails warm and restarted, and is halved; its midpoint and then 100 converge
    assert [round(a, 1) for a in tried] == [10.0, 100.0, 100.0, 31.6, 100.0]


def test_halving_is_bounded_then_the_restarts_are_tried(monkeypatch):
    """A step no halving within max_splits can bridge ends unconverged, after the restarts (primal point,
    then L-BFGS) of the last, unsplittable step. A failing first stage has nothing to halve from."""
    record, tried = _run_schedule(
        monkeypatch, [(1e-3, 1.0), (1e-3, 100.0)], max_ratio=1.01, max_splits=2, lbfgs_fallback=True
    )
    assert not record.converged
    # first stage; 100 fails (warm, restart), split; 10 fails, split; 3.16, unsplittable: warm, near, L-BFGS
    assert [round(a, 2) for a in tried] == [1.0, 100.0, 100.0, 10.0, 10.0, 3.16, 3.16, 3.16]
    record, tried = _run_schedule(monkeypatch, [(1e-3, 1.0)], max_ratio=1.01, max_splits=2)
    assert record.converged and tried == [1.0]


def test_the_polish_has_the_fallbacks_and_the_multistart_not():
    from mjhop.ocp.solver import _attempts

    opts = SolverOptions()
    kinds = lambda **kw: [k for k, _ in _attempts(**kw)]  # noqa: E731
    assert kinds(first="cold", warm=False, splittable=False, options=opts) == ["cold"]
    # a cold start's first call on the shorter budget (a failing one stalls there), the stages after it not
    short_first = SolverOptions(cold_max_cpu_s=4.0)
    [(_, first)] = _attempts(first="cold", warm=False, splittable=False, options=short_first)
    assert first.max_cpu_s == 4.0 < short_first.max_cpu_s
    assert all(
        o.max_cpu_s == short_first.max_cpu_s
        for _, o in _attempts(first="cold", warm=True, splittable=False, options=short_first)
    )
    polish = opts.for_polish()
    assert kinds(first="near", warm=True, splittable=False, options=polish) == ["warm", "near", "near-lbfgs"]
    short = _attempts(first="near", warm=True, splittable=True, options=polish)
    assert [k for k, _ in short] == ["warm", "near"]
    assert all(o.max_cpu_s == opts.step_max_cpu_s < polish.max_cpu_s for _, o in short)
    assert polish.max_splits == opts.polish_max_splits > 0 == opts.max_splits
    with pytest.raises(ValueError, match="max_splits"):
        SolverOptions(polish_max_splits=-1)
    for bad in ({"step_max_cpu_s": 0.0}, {"max_cpu_s": -1.0}, {"split_cpu_s": float("nan")}, {"cold_max_cpu_s": 0}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            SolverOptions(**bad)
    with pytest.raises(ValueError, match="linear_solver"):
        SolverOptions(linear_solver="ma99")


def test_no_halving_once_a_start_has_used_its_split_cpu_time(monkeypatch):
    record, tried = _run_schedule(
        monkeypatch, [(1e-3, 10.0), (1e-3, 100.0)], max_ratio=4.0, max_splits=3, split_cpu_s=0.0
    )
    assert not record.converged and [round(a, 1) for a in tried] == [10.0, 100.0, 100.0]


def test_an_optimum_satisfies_its_constraints_and_a_lifted_apex_does_not(coarse_solution):
    """A converged optimum is feasible (IPOPT's tolerance); raising the initial apex by 0.01 l0 violates the
    apex condition y(0) = 1.3 by 0.01 (and the defects of the first interval), so the violation is at least 0.01."""
    from dataclasses import replace

    from mjhop.solution import FEASIBILITY_TOL

    sol = coarse_solution
    tc = transcription(sol.problem.actuator, sol.grid)
    assert sol.max_violation == tc.violation(sol.trajectory, sol.problem.params, alpha=sol.alpha)
    assert sol.feasible and sol.max_violation <= FEASIBILITY_TOL
    x = sol.trajectory.phases[0].x.copy()
    x[0, 0] += 0.01
    lifted = replace(sol.trajectory, phases=(replace(sol.trajectory.phases[0], x=x), *sol.trajectory.phases[1:]))
    assert tc.violation(lifted, sol.problem.params, alpha=sol.alpha) >= 0.01 - 1e-12


def test_an_unconverged_problem_reports_the_cheapest_feasible_design(coarse_solution):
    """A sibling's optimum (same actuator and parameters, another cost function) satisfies the same constraints:
    for a problem whose own attempt is infeasible it is the design reported, priced in this problem's cost,
    still unconverged and labelled with its origin. Other transmissions (other constraints) are not used."""
    from dataclasses import replace

    from mjhop.model.problem import make_problem
    from mjhop.ocp.feasible import best_feasible

    el = coarse_solution  # frictionless PEA C_el
    failed = replace(
        el,
        problem=make_problem("pea", "mech", "frictionless"),
        converged=False,
        status="Maximum_CpuTime_Exceeded",
        max_violation=0.1,
        trajectory=replace(el.trajectory, label="polish[cold-0]"),
    )
    got = best_feasible(failed, [el])
    assert got.name == "frictionless-pea-mech" and not got.converged and got.status == "Maximum_CpuTime_Exceeded"
    assert got.cost == el.costs_smoothed["mech"] and got.trajectory.label == "feasible[frictionless-pea-el]"
    assert got.feasible and got.starts == failed.starts
    elsewhere = replace(el, problem=make_problem("pea", "el", "ballscrew"))
    assert best_feasible(failed, [elsewhere]) is failed
    own = replace(failed, max_violation=0.0, costs_smoothed={**el.costs_smoothed, "mech": 0.5 * got.cost})
    assert best_feasible(own, [el]) is own
    assert best_feasible(el, [failed]) is el


def test_a_fixed_design_optimum_stands_for_the_free_problem_not_the_reverse(coarse_solution):
    """Holding k and n_r restricts the feasible set: an optimum at a fixed design satisfies the free problem's
    constraints, a free optimum at another design does not satisfy the fixed problem's."""
    from dataclasses import replace

    from mjhop.model.problem import make_problem
    from mjhop.ocp.feasible import best_feasible

    free = coarse_solution
    held = make_problem("pea", "el", "frictionless", fix_k=free.k, fix_nr=free.n_r)
    at_design = replace(free, problem=held)
    failed_free = replace(free, converged=False, max_violation=0.1)
    assert best_feasible(failed_free, [at_design]).trajectory.label == f"feasible[{held.name}]"
    other_design = make_problem("pea", "el", "frictionless", fix_k=2 * free.k, fix_nr=free.n_r)
    failed_fixed = replace(free, problem=other_design, converged=False, max_violation=0.1)
    assert best_feasible(failed_fixed, [free]) is failed_fixed


def test_a_polish_that_lost_its_coarse_basin_polishes_the_next_candidate():
    """Candidates go to the fine grid cheapest first; while the best polish converged more than the margin
    above the next distinct coarse optimum's cost, that one is polished too (a coarse optimum can be an
    artefact of the coarse grid), up to extra_polishes. Polishes near their coarse cost stop it."""

    from mjhop.solution import StartRecord

    problem = make_problem("sea", "mech", "frictionless")
    guess = build(problem.actuator, problem.params, default_specs("sea", 1.0, 1)[0])

    def outcome(label, cost, converged=True):
        record = StartRecord(label, "Solve_Succeeded", converged, cost, 10, 0.1, (24, 20, 24))
        return solver.StartOutcome(problem.name, record, replace(guess, label=label))

    coarse = [outcome(f"c{i}", c) for i, c in enumerate((0.20, 0.201, 0.23, 0.24, 0.25))]
    fine = {"c0": 1.1, "c1": 1.1, "c2": 1.05, "c3": 0.22, "c4": 0.21}  # what polishing each would give
    polished_labels = []

    def run(tasks, stage):
        polished_labels.extend(t.guess.label for t in tasks)
        return [outcome(f"polish[{t.guess.label}]", fine[t.guess.label]) for t in tasks]

    options = SolverOptions(polish_candidates=2, extra_polishes=3, extra_polish_margin=0.1)
    first_two = [ocp_tasks.Task("polish", problem, o.trajectory, options) for o in coarse[:2]]
    polished = {problem.name: run(first_two, "polish")}
    search._polish_further([problem], {problem.name: coarse}, polished, options, run)
    assert polished_labels == ["c0", "c1", "c2", "c3"]  # c3's 0.22 is within 10 % of c4's 0.25: stop
    assert min(o.record.cost for o in polished[problem.name]) == 0.22

    polished_labels.clear()
    polished = {problem.name: run(first_two, "polish")}
    search._polish_further([problem], {problem.name: coarse}, polished, replace(options, extra_polishes=1), run)
    assert polished_labels == ["c0", "c1", "c2"]  # the cap


def test_a_held_design_set_free_reaches_the_free_optimum(coarse_solution, held_solution):
    """The optimum of the same problem with k held at 1.5x the free optimum's is feasible for the free problem;
    released from it (k, n_r free, one IPOPT call at the paper's smoothing) IPOPT converges to the free
    optimum, cheaper than the held one. A release that stops at its iteration limit only joins the record."""
    from dataclasses import replace

    from mjhop.ocp.fallbacks import release_many, release_sources
    from tests.conftest import COARSE

    free, held = coarse_solution, held_solution
    assert held.converged and held.cost > free.cost * (1 + 1e-3)
    failed = replace(free, converged=False, status="Maximum_CpuTime_Exceeded")
    assert release_sources(failed, [free, held], siblings=False) == [(held, False)]
    assert release_sources(free, [held], siblings=False) == [] and release_sources(held, [held], siblings=True) == []
    got = release_many({free.name: failed}, [held], COARSE)[free.name]
    assert got.converged and got.status == "Solve_Succeeded" and got.problem == free.problem
    assert got.cost == pytest.approx(free.cost, rel=1e-4) and got.k == pytest.approx(free.k, rel=1e-2)
    assert got.starts[:-1] == failed.starts and got.starts[-1].label == f"release[{held.trajectory.label}]"
    stopped = release_many({free.name: failed}, [held], replace(COARSE, release_max_iter=1))[free.name]
    assert not stopped.converged and stopped.trajectory is failed.trajectory
    assert stopped.starts[-1].status == "Maximum_Iterations_Exceeded"
    assert release_many({free.name: failed}, [held], replace(COARSE, release_max_cpu_s=0)) == {}


def test_a_sibling_optimum_is_held_for_this_cost_then_released(coarse_solution):
    """With release_siblings, a free optimum of another cost function (C_el) is a source for an unconverged
    C_therm problem: re-solved for C_therm at the C_el design (held), then set free. The result is a converged
    C_therm optimum no dearer than the C_el design costs in C_therm, and its record says both calls."""
    from dataclasses import replace

    from mjhop.model.problem import make_problem
    from mjhop.ocp.fallbacks import release_many, release_sources
    from tests.conftest import COARSE

    el = coarse_solution
    therm = make_problem("pea", "therm", "frictionless")
    failed = replace(el, problem=therm, converged=False, status="Maximum_CpuTime_Exceeded")
    assert release_sources(failed, [el], siblings=False) == []
    assert release_sources(failed, [el], siblings=True) == [(el, True)]
    got = release_many({therm.name: failed}, [el], replace(COARSE, release_siblings=True))[therm.name]
    assert got.converged and got.problem == therm
    assert got.cost <= el.costs_smoothed["therm"] * (1 + 1e-9) and got.k != el.k
    assert got.starts[-1].label == f"release[hold[{el.trajectory.label}]]"


def test_sticking_motor_converges_with_the_scaled_motor_velocity():
    """Knee SEA C_mech, the problem whose motor sticks and slips under the gearbox's Coulomb friction
    (tanh(alpha n ud / 2), alpha 100), with k and n_r held at the knee SEA C_el optimum's design and started
    from that optimum (a feasible hop) at the paper's smoothing on its 48/40/48 grid: it converges to a C_mech
    optimum below that hop's C_mech (11 s). Without the motor velocity scaling the same solve stopped at a CPU
    limit of 120 s after 4406 iterations."""
    from dataclasses import replace

    from mjhop.model.problem import make_problem
    from mjhop.ocp.solver import solve_start
    from mjhop.solution import load
    from tests.conftest import OPTIMA

    el = load(OPTIMA / "knee-sea-el.json")
    held = make_problem("sea", "mech", "knee", fix_k=el.k, fix_nr=el.n_r)
    opts = SolverOptions()
    budget = replace(opts, max_iter=opts.release_max_iter, max_cpu_s=opts.release_max_cpu_s)
    out = solve_start(held, el.trajectory, budget, grid=el.grid, schedule=[(opts.sigma, opts.alpha)], near=True)
    assert out.record.converged, out.record.status
    assert out.record.cost < el.costs_smoothed["mech"]
