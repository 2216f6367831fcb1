"""One solve: a problem solved on a coarse grid inside the default test run (its optimum, its books, its
bounds), the continuation's halving and restarts, and the sticking motor."""

from dataclasses import replace

import numpy as np
import pytest

from mjhop.model.params import ParameterError
from mjhop.model.problem import make_problem
from mjhop.model.trajectory import Grid
from mjhop.ocp import search, solver
from mjhop.ocp.collocation import Transcription
from mjhop.ocp.options import SolverOptions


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


def _run_schedule(monkeypatch, schedule, max_ratio, split_cpu_s=180.0, **budget):
    """solve_start over `schedule` on a start budget with `budget`'s fallbacks, with the step-limited stand-in;
    (record, alphas tried)."""

    from tests.conftest import COARSE

    log: list[float] = []
    fake = _StepLimitedSolver(log, max_ratio)
    monkeypatch.setattr(solver, "ipopt_solver", lambda *a, **k: fake)
    problem = make_problem("pea", "el", "knee")
    guess = search.cold_guesses(problem, 1)[0]
    options = replace(COARSE, split_cpu_s=split_cpu_s)
    out = solver.solve_start(problem, guess, options, replace(options.start, **budget), schedule=schedule)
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
    from mjhop.ocp.options import Budget
    from mjhop.ocp.solver import _attempts

    opts = SolverOptions()
    kinds = lambda **kw: [k for k, _ in _attempts(options=opts, **kw)]  # noqa: E731
    assert kinds(first="cold", warm=False, splittable=False, budget=opts.start) == ["cold"]
    # a cold start's first call on the shorter budget (a failing one stalls there), the stages after it not
    short_first = SolverOptions(cold_max_cpu_s=4.0)
    [(_, first)] = _attempts(first="cold", warm=False, splittable=False, budget=short_first.start, options=short_first)
    assert first.max_cpu_s == 4.0 < short_first.start.max_cpu_s
    assert all(
        b.max_cpu_s == short_first.start.max_cpu_s
        for _, b in _attempts(first="cold", warm=True, splittable=False, budget=short_first.start, options=short_first)
    )
    polish = opts.polish
    assert kinds(first="near", warm=True, splittable=False, budget=polish) == ["warm", "near", "near-lbfgs"]
    short = _attempts(first="near", warm=True, splittable=True, budget=polish, options=opts)
    assert [k for k, _ in short] == ["warm", "near"]
    assert all(b.max_cpu_s == opts.step_max_cpu_s < polish.max_cpu_s for _, b in short)
    assert all(b.max_iter == polish.max_iter for _, b in short)
    capped = replace(polish, max_step_iter=100)
    short = _attempts(first="near", warm=True, splittable=True, budget=capped, options=opts)
    assert all(b.max_iter == 100 < polish.max_iter and b.max_cpu_s == opts.step_max_cpu_s for _, b in short)
    assert all(
        b.max_iter == polish.max_iter
        for _, b in _attempts(first="near", warm=True, splittable=False, budget=capped, options=opts)
    )
    assert polish.max_splits > 0 == opts.start.max_splits
    assert polish.lbfgs_fallback and opts.long_polish.lbfgs_fallback and not opts.start.lbfgs_fallback
    with pytest.raises(ValueError, match="max_splits"):
        Budget(800, 15.0, max_splits=-1)
    with pytest.raises(ValueError, match="max_step_iter"):
        Budget(800, 15.0, max_step_iter=0)
    with pytest.raises(ValueError, match="unscaled_polish"):
        SolverOptions(unscaled_polish=("pae",))
    for bad in (
        {"step_max_cpu_s": 0.0},
        {"split_cpu_s": float("nan")},
        {"cold_max_cpu_s": 0},
        {"unscaled_step_max_iter": 0},
    ):
        with pytest.raises(ValueError, match=next(iter(bad))):
            SolverOptions(**bad)
    with pytest.raises(ValueError, match=r"start\.max_cpu_s"):
        SolverOptions(start=Budget(500, 0.0))
    with pytest.raises(ValueError, match=r"max_cpu_s=-1\.0"):
        Budget(500, -1.0)
    with pytest.raises(ValueError, match="linear_solver"):
        SolverOptions(linear_solver="ma99")


def test_the_stage_tolerance_applies_to_every_stage_but_the_last(monkeypatch):
    """With stage_tol set, the intermediate continuation stages run at that tolerance and the last at tol (the
    optimum reported is solved to tol); without it every stage runs at tol."""
    from tests.conftest import COARSE

    tols: list[float] = []
    fake = _StepLimitedSolver([], max_ratio=1e9)

    def solver_for(actuator, grid, kind, budget, options):
        tols.append(options.tol)
        return fake

    monkeypatch.setattr(solver, "ipopt_solver", solver_for)
    problem = make_problem("pea", "el", "knee")
    guess = search.cold_guesses(problem, 1)[0]
    schedule = [(1e-3, 1.0), (1e-3, 10.0), (1e-3, 100.0)]
    solver.solve_start(problem, guess, replace(COARSE, stage_tol=1e-4), schedule=schedule)
    assert tols == [1e-4, 1e-4, COARSE.tol]
    tols.clear()
    solver.solve_start(problem, guess, COARSE, schedule=schedule)
    assert tols == [COARSE.tol] * 3
    with pytest.raises(ValueError, match="stage_tol"):
        SolverOptions(stage_tol=0.0)


def test_a_pea_polish_runs_unscaled_with_capped_steps_and_the_rest_as_ipopt_defaults(monkeypatch):
    """Starts and SEA polishes keep MUMPS's permuting scaling and uncapped halvable steps; a PEA polish
    (`SolverOptions.unscaled_polish`) runs without the scaling, its halvable steps' calls capped at
    `unscaled_step_max_iter` iterations; IPOPT is told about the scaling only where it is off."""
    from tests.conftest import COARSE

    seen: list[tuple[str, tuple[int, ...], bool, int]] = []
    fake = _StepLimitedSolver([], max_ratio=2.0)  # the polish's alpha steps (x3.2) are halved

    def solver_for(actuator, grid, kind, budget, options):
        seen.append((actuator, grid.intervals, options.mumps_permuting_scaling, budget.max_iter))
        return fake

    monkeypatch.setattr(solver, "ipopt_solver", solver_for)
    schedule_opts = replace(COARSE, polish_stages=3)
    for actuator in ("pea", "sea"):
        problem = make_problem(actuator, "el", "knee")
        guess = search.cold_guesses(problem, 1)[0]
        fake.last = None
        solver.solve_start(problem, guess, schedule_opts, schedule=[(1e-3, 1.0)])
        fake.last = None
        solver.polish(problem, guess, schedule_opts)
    fine = COARSE.fine_grid.intervals
    assert {s for a, g, s, _ in seen if g != fine} == {True}
    assert {s for a, g, s, _ in seen if g == fine and a == "sea"} == {True}
    assert {s for a, g, s, _ in seen if g == fine and a == "pea"} == {False}
    pea_iters = {i for a, g, _, i in seen if g == fine and a == "pea"}
    assert COARSE.unscaled_step_max_iter in pea_iters  # the halved steps' calls
    assert COARSE.unscaled_step_max_iter not in {i for a, g, _, i in seen if g == fine and a == "sea"}
    assert "ipopt.mumps_permuting_scaling" not in solver.ipopt_options("warm", COARSE.polish, COARSE)
    off = replace(COARSE, mumps_permuting_scaling=False)
    assert solver.ipopt_options("warm", COARSE.polish, off)["ipopt.mumps_permuting_scaling"] == 0


def test_a_call_near_an_optimum_starts_from_the_options_barrier_and_each_barrier_has_its_solver():
    """The "near" calls (and their L-BFGS restart) take IPOPT's initial barrier from `near_mu_init`; a solver
    is cached per barrier, so a refinement from another barrier does not reuse a polish's solver."""
    from tests.conftest import COARSE

    low = replace(COARSE, near_mu_init=1e-6)
    for kind in ("near", "near-lbfgs"):
        assert solver.ipopt_options(kind, COARSE.release, COARSE)["ipopt.mu_init"] == COARSE.near_mu_init
        assert solver.ipopt_options(kind, COARSE.release, low)["ipopt.mu_init"] == 1e-6
    grid = Grid((8, 6, 8))
    assert solver.ipopt_solver("pea", grid, "near", COARSE.release, COARSE) is not solver.ipopt_solver(
        "pea", grid, "near", COARSE.release, low
    )
    with pytest.raises(ParameterError, match="barrier"):
        replace(COARSE, refine_mu_init=0.0)


def test_no_halving_once_a_start_has_used_its_split_cpu_time(monkeypatch):
    record, tried = _run_schedule(
        monkeypatch, [(1e-3, 10.0), (1e-3, 100.0)], max_ratio=4.0, max_splits=3, split_cpu_s=0.0
    )
    assert not record.converged and [round(a, 1) for a in tried] == [10.0, 100.0, 100.0]


def test_sticking_motor_converges_with_the_scaled_motor_velocity():
    """Knee SEA C_mech, the problem whose motor sticks and slips under the gearbox's Coulomb friction
    (tanh(alpha n ud / 2), alpha 100), with k and n_r held at the knee SEA C_el optimum's design and started
    from that optimum (a feasible hop) at the paper's smoothing on its 48/40/48 grid: it converges to a C_mech
    optimum below that hop's C_mech (11 s). Without the motor velocity scaling the same solve stopped at a CPU
    limit of 120 s after 4406 iterations."""

    from mjhop.model.problem import make_problem
    from mjhop.ocp.solver import solve_start
    from mjhop.solution import load
    from tests.conftest import OPTIMA

    el = load(OPTIMA / "knee-sea-el.json")
    held = make_problem("sea", "mech", "knee", fix_k=el.k, fix_nr=el.n_r)
    opts = SolverOptions()
    budget = replace(opts.release, lbfgs_fallback=False)
    out = solve_start(held, el.trajectory, opts, budget, grid=el.grid, schedule=[(opts.sigma, opts.alpha)], near=True)
    assert out.record.converged, out.record.status
    assert out.record.cost < el.costs_smoothed["mech"]


def test_solvers_of_one_grid_share_its_derivative_functions_and_solve_alike(monkeypatch):
    """The derivative functions generated by the first exact-Hessian solver of a grid are given to the later
    ones (`solver.DERIVATIVES`); a solver given them takes the same IPOPT iterates as one that generates its
    own, so the sharing changes the build time only."""
    problem = make_problem("pea", "el", "frictionless")
    grid = Grid((8, 6, 8))
    options = SolverOptions(grid=grid)
    tc = solver.transcription("pea", grid)
    lbx, ubx = tc.bounds(problem.params)
    guess = search.cold_guesses(problem, 1)[0]
    w0 = np.clip(tc.pack(guess, problem.params.T_mmax), lbx, ubx)
    par = tc.parameters(problem.params, problem.cost_fn, sigma=0.05, alpha=0.1)
    budget = replace(options.start, max_iter=40)

    def iterate(kind: str) -> np.ndarray:
        s = solver.ipopt_solver("pea", grid, kind, budget, options)
        res = s(x0=w0, p=par, lbx=lbx, ubx=ubx, lbg=tc.nlp["lbg"], ubg=tc.nlp["ubg"])
        return np.asarray(res["x"]).ravel()

    monkeypatch.setattr(solver, "_SOLVERS", {})
    monkeypatch.setattr(solver, "_DERIVATIVES", {})
    first = iterate("cold")
    assert set(solver._DERIVATIVES[("pea", grid)]) == set(solver.DERIVATIVES)
    shared = iterate("near")
    monkeypatch.setattr(solver, "_SOLVERS", {})
    monkeypatch.setattr(solver, "_DERIVATIVES", {})
    monkeypatch.setattr(solver, "DERIVATIVES", {})
    assert np.array_equal(iterate("cold"), first)
    assert np.array_equal(iterate("near"), shared)
