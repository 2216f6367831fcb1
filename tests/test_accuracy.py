"""The accuracy step: re-integration checks cached per folder, and the refinement of an inaccurate optimum."""

import json
import math
from dataclasses import replace

from mjhop.model.trajectory import Grid, Step
from mjhop.solution import Status, load, solution_path
from mjhop.verify.accuracy import check_all, miss, refine_inaccurate
from mjhop.verify.integrate import reintegrate
from tests.conftest import COARSE


def test_checks_are_cached_against_the_solutions_content(coarse_solution, tmp_path):
    """A check is computed once per solution content: a second call reads checks.json; a solution whose
    content changed (here its torque, not its cost) is computed again, and so is a record of another
    computation (another fingerprint)."""
    coarse_solution.save(tmp_path)
    name = coarse_solution.name
    first = check_all(tmp_path, {name: coarse_solution})[name]
    assert math.isfinite(miss(first)) and first["fingerprint"].startswith(coarse_solution.content_sha256())
    cache = json.loads((tmp_path / "checks.json").read_text())
    cache[name]["apex_error"] = 0.5
    (tmp_path / "checks.json").write_text(json.dumps(cache))
    assert check_all(tmp_path, {name: coarse_solution})[name]["apex_error"] == 0.5  # from the cache
    traj = replace(coarse_solution.trajectory, control_T=coarse_solution.trajectory.control_T * 1.1)
    edited = replace(coarse_solution, trajectory=traj)
    edited.save(tmp_path)
    assert edited.cost == coarse_solution.cost
    again = check_all(tmp_path, {name: edited})[name]
    assert again["apex_error"] != 0.5 and again["fingerprint"].startswith(edited.content_sha256())
    cache = json.loads((tmp_path / "checks.json").read_text())
    cache[name]["apex_error"], cache[name]["fingerprint"] = 0.5, edited.content_sha256() + ":other settings"
    (tmp_path / "checks.json").write_text(json.dumps(cache))
    assert check_all(tmp_path, {name: edited})[name]["apex_error"] == again["apex_error"]
    coarse_solution.save(tmp_path)
    assert check_all(tmp_path, {name: coarse_solution}, force=True)[name]["apex_error"] == first["apex_error"]
    assert miss({"error": "diverged"}) == float("inf")


def test_an_optimum_that_misses_the_accuracy_requirement_is_refined_on_a_finer_mesh(coarse_solution, tmp_path):
    """An optimum whose check misses (here a check that says apex error 1 %) is solved again on `refine_grid`;
    the refined optimum, whose own re-integration misses by less, replaces it and is saved. An optimum that
    meets the requirement is left alone."""
    options = replace(COARSE, refine_grid=Grid((24, 20, 24)))
    name = coarse_solution.name
    sols, checks = refine_inaccurate(
        tmp_path, {name: coarse_solution}, {name: {"apex_error": 1e-2, "cost_rel_error": 0.0}}, options
    )
    got = sols[name]
    assert got.converged and got.grid == Grid((24, 20, 24)) and got.starts[-1].label.startswith("release[refine[")
    assert reintegrate(got).miss < 10.0
    assert checks[name]["solution_cost"] == got.cost and miss(checks[name]) == reintegrate(got).miss
    assert json.loads((tmp_path / "checks.json").read_text())[name] == checks[name]  # cached: not redone
    assert load(solution_path(tmp_path, coarse_solution.problem)).grid == Grid((24, 20, 24))
    met = {name: {"apex_error": 1e-5, "cost_rel_error": 1e-5}}
    assert refine_inaccurate(tmp_path / "b", {name: coarse_solution}, met, options)[0][name] is coarse_solution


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
