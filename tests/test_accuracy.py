"""The accuracy step: the refinement of an inaccurate optimum on a finer mesh."""

import math
from dataclasses import replace

from mjhop.model.trajectory import Grid, Step
from mjhop.solution import Status
from mjhop.verify import verdicts
from mjhop.verify.accuracy import check, far_miss, miss, refine, toward_requirement
from mjhop.verify.integrate import reintegrate
from tests.conftest import COARSE


def test_an_optimum_that_misses_the_accuracy_requirement_is_refined_on_a_finer_mesh(coarse_solution):
    """An optimum whose check misses (here a check that says apex error 1 %) is solved again on `refine_grid`;
    the refined optimum comes back with its own re-integration, which misses by less. An optimum that meets the
    requirement is left alone, and a failed check misses without bound."""
    options = replace(COARSE, refine_grid=Grid((24, 20, 24)), local_refine_rounds=0, final_rounds=0)  # uniform only
    name = coarse_solution.name
    refined = refine({name: coarse_solution}, {name: {"apex_error": 1e-2, "cost_rel_error": 0.0}}, options)
    got, record = refined[name]
    assert got.converged and got.grid == Grid((24, 20, 24)) and got.starts[-1].label.startswith("release[refine[")
    assert miss(record) == reintegrate(got).miss < 10.0
    met = {name: {"apex_error": 1e-5, "cost_rel_error": 1e-5}}
    assert refine({name: coarse_solution}, met, options) == {}
    assert miss({"error": "diverged"}) == float("inf")


def test_a_refinement_that_fails_set_free_is_held_first(coarse_solution, monkeypatch):
    """Where the refinement from the optimum with k and n_r free fails, it is tried once more with the
    optimum's own k and n_r held on the finer mesh first, then set free; both attempts join the record."""
    from mjhop.ocp import fallbacks, solver
    from mjhop.ocp import tasks as ocp_tasks
    from mjhop.solution import StartRecord

    real = solver.release

    def free_fails(problem, design, grid, options, *, hold=False):
        if hold:
            return real(problem, design, grid, options, hold=True)
        record = StartRecord(
            design.origin.then(Step.RELEASE), Status.MAX_CPU_TIME, False, math.nan, 9, 1.0, grid.intervals
        )
        return solver.StartOutcome(problem.name, record, None)

    monkeypatch.setattr(ocp_tasks, "release", free_fails)
    options = replace(COARSE, refine_grid=Grid((24, 20, 24)))
    got = fallbacks.refine_many([coarse_solution], options)[coarse_solution.name]
    labels = [r.label for r in got.starts[-2:]]
    assert got.converged and got.grid == Grid((24, 20, 24))
    assert labels[0].startswith("release[refine[") and labels[1].startswith("release[hold[refine[")
    assert not got.starts[-2].converged and got.starts[-1].converged
    monkeypatch.setattr(ocp_tasks, "release", lambda *a, **k: free_fails(*a, **{**k, "hold": False}))
    assert fallbacks.refine_many([coarse_solution], options) == {}


def test_the_uniform_refinement_starts_from_its_own_barrier_and_the_local_ones_from_the_near_one(
    coarse_solution, monkeypatch
):
    """The refinement on `refine_grid` (and its held fallback) calls IPOPT from `refine_mu_init`, a local
    refinement from `near_mu_init`: the smaller barrier is the uniform refinement's only (`SolverOptions`)."""
    from mjhop.ocp import fallbacks, solver
    from mjhop.ocp import tasks as ocp_tasks
    from mjhop.solution import StartRecord

    seen = []

    def failing_release(problem, design, grid, options, *, hold=False):
        seen.append((grid.intervals, hold, options.near_mu_init))
        record = StartRecord(design.origin, Status.MAX_CPU_TIME, False, math.nan, 1, 0.0, grid.intervals)
        return solver.StartOutcome(problem.name, record, None)

    monkeypatch.setattr(ocp_tasks, "release", failing_release)
    options = replace(COARSE, refine_grid=Grid((24, 20, 24)), near_mu_init=1e-4, refine_mu_init=1e-6)
    assert fallbacks.refine_many([coarse_solution], options) == {}
    assert seen == [((24, 20, 24), False, 1e-6), ((24, 20, 24), True, 1e-6)]
    seen.clear()
    assert fallbacks.refine_locally_many([coarse_solution], options, polish=False) == {}
    assert [mu for _, _, mu in seen] == [1e-4]


def test_where_the_finer_mesh_still_misses_the_mesh_is_refined_where_the_residual_concentrates(
    coarse_solution, monkeypatch
):
    """An optimum whose uniformly refined solve still misses (a check that says so of every uniform mesh) is
    solved again on its own mesh split where its collocation residual concentrates: a non-uniform mesh with
    more intervals, one local round since that one meets the requirement. The law behind it: the locally
    refined mesh's own re-integration error is smaller than the coarse optimum's."""
    from mjhop.ocp import fallbacks
    from mjhop.verify import accuracy

    monkeypatch.setattr(
        accuracy,
        "check",
        lambda sol: {"apex_error": 1e-2 if sol.grid.widths is None else 1e-5, "cost_rel_error": 0.0},
    )
    rounds = []
    real = fallbacks.refine_locally_many
    monkeypatch.setattr(
        accuracy, "refine_locally_many", lambda sols, *a, **kw: rounds.append(1) or real(sols, *a, **kw)
    )
    name = coarse_solution.name
    options = replace(COARSE, refine_grid=Grid((12, 10, 12)))
    got, record = refine({name: coarse_solution}, {name: {"apex_error": 1e-2, "cost_rel_error": 0.0}}, options)[name]
    assert got.converged and got.grid.widths is not None and len(rounds) == 1
    assert sum(got.grid.intervals) > sum(coarse_solution.grid.intervals)
    assert got.starts[-1].label.startswith("release[refine[") and miss(record) < 1
    assert reintegrate(got).miss < reintegrate(coarse_solution).miss


def test_an_optimum_that_misses_the_requirement_by_little_gets_a_local_refinement(coarse_solution, monkeypatch):
    """An optimum that misses the accuracy requirement by less than the uniform refinement's bounds is solved
    again on its locally refined mesh, one call on `final_release` a round (here one: its result meets the
    requirement), and comes back on a non-uniform mesh whose own re-integration misses by less (the law behind
    it: a finer mesh shrinks the collocation error), its cost moved by less than the cost error of the optimum's
    record. Here the record says apex 5e-4 and cost 2 %, under a uniform bound loosened to 5 % (the coarse test
    mesh's re-optimised cost moves by about 1 %); a final budget of no CPU time refines nothing."""

    monkeypatch.setitem(verdicts.REINTEGRATION_UNIFORM, "cost", 0.05)
    name = coarse_solution.name
    record = {"apex_error": 5e-4, "cost_rel_error": 0.02}
    assert far_miss(record) < 1 <= miss(record)
    got, again = toward_requirement({name: (coarse_solution, record)}, COARSE)[name]
    assert got.converged and got.grid.widths is not None and got.starts[-1].label.startswith("release[refine[")
    assert sum(got.grid.intervals) > sum(coarse_solution.grid.intervals)
    assert again == check(got) and miss(again) < miss(check(coarse_solution))
    assert abs(got.cost / coarse_solution.cost - 1) <= 0.02
    idle = replace(COARSE, final_release=replace(COARSE.final_release, max_cpu_s=0.0))
    assert toward_requirement({name: (coarse_solution, record)}, idle) == {}


def test_a_final_refinement_that_finds_a_cheaper_optimum_keeps_it(coarse_solution):
    """A refinement whose cost falls by more than the requirement's cost bound (and the optimum's own
    re-integrated cost error) found another, cheaper optimum; where it misses by little it is kept, as the study
    reports the cheapest accurate optimum it finds (here a record that says the cost is exact to 1e-12 and the
    apex error is 5e-4, five times the requirement and within the uniform bound; the coarse test mesh's
    refinement falls about 1 %)."""
    name = coarse_solution.name
    record = {"apex_error": 5e-4, "cost_rel_error": 1e-12}
    assert far_miss(record) < 1 <= miss(record)
    got, again = toward_requirement({name: (coarse_solution, record)}, COARSE)[name]
    assert got.cost < coarse_solution.cost * (1 - verdicts.REINTEGRATION["cost"])
    assert got.converged and again == check(got) and far_miss(again) < 1


def test_a_final_refinement_that_finds_a_dearer_optimum_counts_as_failed_and_the_next_try_runs(
    coarse_solution, monkeypatch
):
    """A try whose cost rises by more than the requirement's cost bound found another, dearer optimum: it is not
    kept, and the round goes on to the next try as if it had not converged (whether a slow try converges within
    its CPU-time limit depends on the machine's speed; a dearer result must not end the refinement where a
    failure would not). Here the optimum claims a cost 3 % below its own, so every try lands about 2 % above the
    claim: each of the tries runs once, nothing is kept, and no second round follows."""
    from mjhop.ocp import solver
    from mjhop.ocp import tasks as ocp_tasks
    from mjhop.verify import accuracy

    rounds, calls = [], []
    real_tried, real_release = accuracy.refine_locally_tried, solver.release
    monkeypatch.setattr(
        accuracy, "refine_locally_tried", lambda *a, **kw: rounds.append(real_tried(*a, **kw)) or rounds[-1]
    )
    monkeypatch.setattr(ocp_tasks, "release", lambda *a, **kw: calls.append(real_release(*a, **kw)) or calls[-1])
    name = coarse_solution.name
    claimed = replace(coarse_solution, costs_smoothed={k: 0.97 * v for k, v in coarse_solution.costs_smoothed.items()})
    record = {"apex_error": 5e-4, "cost_rel_error": 1e-12}
    assert toward_requirement({name: (claimed, record)}, COARSE) == {}
    assert rounds == [{}] and len(calls) == len(accuracy.FINAL_TRIES)
    assert all(c.record.converged for c in calls)


def test_a_local_refinement_not_accepted_gives_way_to_the_next_try(coarse_solution):
    """`refine_locally_tried` with `accept`: a converged try that `accept` refuses counts as failed, the next try
    runs, and the result is the first one taken, with every attempt in its record."""
    from mjhop.ocp.fallbacks import LocalTry, refine_locally_tried

    offered = []

    def second_only(name, solution):
        offered.append(solution)
        return len(offered) > 1

    tries = (LocalTry(), LocalTry(share=0.1, split=2))
    options = replace(COARSE, release=COARSE.final_release)
    name = coarse_solution.name
    got, how = refine_locally_tried([coarse_solution], {name: tries}, options, accept=second_only)[name]
    assert how == tries[1] and len(offered) == 2 and got is offered[1]
    assert [r.converged for r in got.starts[len(coarse_solution.starts) :]] == [True, True]


def test_a_final_refinement_that_fails_gets_the_next_try_and_the_next_round_starts_with_it(
    coarse_solution, monkeypatch
):
    """Within a round the final tries run in order until one converges, every attempt joining the record; the
    next round starts with the try that worked. Here every call with MUMPS's scaling on fails, the first try
    keeps it on and the second flips it, and a check that always misses the requirement keeps the rounds going:
    the calls are on, off, then off again, and on only as that fails (every call after the first that converges
    fails, so the second round ends without a result and the first round's optimum is the one kept)."""
    from mjhop.ocp import solver
    from mjhop.ocp import tasks as ocp_tasks
    from mjhop.ocp.fallbacks import LocalTry
    from mjhop.solution import StartRecord
    from mjhop.verify import accuracy

    real = solver.release
    scaling = []
    converged = []

    def scaled_fails(problem, design, grid, options, *, hold=False):
        scaling.append(options.mumps_permuting_scaling)
        if options.mumps_permuting_scaling or converged:
            record = StartRecord(design.origin, Status.MAX_CPU_TIME, False, math.nan, 9, 1.0, grid.intervals)
            return solver.StartOutcome(problem.name, record, None)
        converged.append(real(problem, design, grid, options, hold=hold))
        return converged[-1]

    monkeypatch.setattr(ocp_tasks, "release", scaled_fails)
    monkeypatch.setattr(accuracy, "FINAL_TRIES", (LocalTry(), LocalTry(rescaled=True)))
    monkeypatch.setattr(accuracy, "check", lambda sol: {"apex_error": 5e-4, "cost_rel_error": 0.0})
    name = coarse_solution.name
    record = {"apex_error": 5e-4, "cost_rel_error": 0.0}
    got, _ = toward_requirement({name: (coarse_solution, record)}, replace(COARSE, final_rounds=2))[name]
    assert scaling == [True, False, False, True] and converged[0].record.converged
    assert got.converged and [r.converged for r in got.starts[len(coarse_solution.starts) :]] == [False, True]


def test_an_accurate_optimum_whose_mesh_refines_locally_is_refined_and_kept_where_cheaper(coarse_solution, monkeypatch):
    """An optimum that meets the requirement is still refined where its refinement is local (`CONVERGENCE_SPLIT`, here
    raised to every interval so the coarse test mesh counts as local): the coarse mesh's refinement falls about
    1 %, another, cheaper optimum, kept with its own re-integration. Where no refinement counts as local
    (`CONVERGENCE_SPLIT` (0, 0)) nothing is tried."""
    from mjhop.verify import accuracy

    name = coarse_solution.name
    record = {"apex_error": 1e-6, "cost_rel_error": 1e-12}
    assert miss(record) < 1
    monkeypatch.setattr(accuracy, "CONVERGENCE_SPLIT", (0.0, 1.0))
    assert accuracy.refinable(coarse_solution, record)
    got, again = toward_requirement({name: (coarse_solution, record)}, COARSE)[name]
    assert got.cost < coarse_solution.cost * (1 - verdicts.REINTEGRATION["cost"])
    assert got.converged and again == check(got) and far_miss(again) < 1
    monkeypatch.setattr(accuracy, "CONVERGENCE_SPLIT", (0.0, 0.0))
    assert not accuracy.refinable(coarse_solution, record)
    assert toward_requirement({name: (coarse_solution, record)}, COARSE) == {}


def test_a_lone_final_try_runs_on_its_own_budget_and_the_others_on_the_final_one(coarse_solution, monkeypatch):
    """An optimum within the requirement whose refinement is local gets one try, with no next one to give way to:
    it runs on `single_release`; an optimum that misses by little runs its tries on `final_release`."""
    from mjhop.ocp import solver
    from mjhop.ocp import tasks as ocp_tasks
    from mjhop.verify import accuracy

    budgets = []
    real = solver.release

    def recording(problem, design, grid, options, *, hold=False):
        budgets.append(options.release)
        return real(problem, design, grid, options, hold=hold)

    monkeypatch.setattr(ocp_tasks, "release", recording)
    monkeypatch.setattr(accuracy, "CONVERGENCE_SPLIT", (0.0, 1.0))
    options = replace(COARSE, single_release=replace(COARSE.final_release, max_cpu_s=33.0), final_rounds=1)
    name = coarse_solution.name
    toward_requirement({name: (coarse_solution, {"apex_error": 1e-6, "cost_rel_error": 1e-12})}, options)
    assert budgets == [options.single_release]
    budgets.clear()
    toward_requirement({name: (coarse_solution, {"apex_error": 5e-4, "cost_rel_error": 1e-12})}, options)
    assert budgets and set(budgets) == {options.final_release}


def test_with_a_pool_each_optimum_is_refined_in_its_own_chain(coarse_solution, monkeypatch):
    """With a pool, `refine` hands each optimum to its own chain (the chains at once, all on the one pool), the
    longest chains first (a finer mesh needed, then a miss of the requirement), and returns every chain's result."""
    import concurrent.futures as cf
    import threading

    from mjhop.verify import accuracy

    far = {"apex_error": 1e-2, "cost_rel_error": 0.0}  # refined on the finer mesh first
    near = {"apex_error": 2e-4, "cost_rel_error": 0.0}  # misses by little: final tries only
    met = {"apex_error": 1e-6, "cost_rel_error": 1e-6}
    solutions = {key: coarse_solution for key in ("met", "near", "far")}
    checks = {"met": met, "near": near, "far": far}
    calls, lock = [], threading.Lock()
    together = threading.Barrier(3)  # breaks (timeout) unless the three chains run at once

    def chain(sols, records, options, *, jobs=1, pool=None, progress=None):
        (key,) = sols
        assert records[key] is checks[key] and pool is given
        with lock:
            calls.append(key)
        together.wait(timeout=30)
        return {key: (sols[key], records[key])}

    monkeypatch.setattr(accuracy, "_refine_together", chain)
    given = cf.ThreadPoolExecutor(1)
    try:
        got = refine(solutions, checks, COARSE, pool=given)
    finally:
        given.shutdown()
    assert got == {key: (coarse_solution, checks[key]) for key in solutions}
    assert sorted(calls) == ["far", "met", "near"]
    assert sorted(solutions, key=lambda k: accuracy._chain_order(solutions[k], checks[k])) == ["far", "near", "met"]


def test_the_chains_progress_is_summed_per_stage():
    """Two chains' bars of one stage show as one: done and total summed over the chains."""
    from mjhop.verify.accuracy import SummedProgress

    seen = []
    summed = SummedProgress(lambda stage, done, total: seen.append((stage, done, total)))
    a, b = summed.part("a"), summed.part("b")
    a("refine", 0, 2)
    b("refine", 1, 3)
    a("refine", 2, 2)
    b("other", 0, 1)
    assert seen == [("refine", 0, 2), ("refine", 1, 5), ("refine", 3, 5), ("other", 0, 1)]
