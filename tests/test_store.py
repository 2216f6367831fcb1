"""A study's folder: solutions load by problem (a corrupt file is solved again), and a cache serves a record only
to the solution content and computation it was computed from."""

import json
from dataclasses import replace

from mjhop.studies.store import Store
from mjhop.verify.accuracy import CHECK_COMPUTATION, check_file


def _checks(store, solutions, force=False):
    return store.cached(
        "checks.json", solutions, check_file, "re-integration", computation=CHECK_COMPUTATION, force=force
    )


def test_a_corrupt_saved_solution_is_not_loaded(coarse_solution, tmp_path):
    store = Store(tmp_path)
    problems = {coarse_solution.name: coarse_solution.problem}
    coarse_solution.save(tmp_path).write_text("{ not json")
    assert store.load_all(problems) == {} and store.load(coarse_solution.problem) is None


def test_a_solution_of_other_parameters_is_not_loaded(coarse_solution, tmp_path):
    """A file of the same name that solves another problem (here a heavier foot) is stale: solved again."""
    store = Store(tmp_path)
    coarse_solution.save(tmp_path)
    assert store.load(coarse_solution.problem).content_sha256() == coarse_solution.content_sha256()
    other = replace(coarse_solution.problem, params=coarse_solution.problem.params.replace(m2=0.06, m1=0.94))
    assert other.name == coarse_solution.name and store.load(other) is None


def test_records_are_cached_against_the_solutions_content_and_the_computation(coarse_solution, tmp_path):
    """A record is computed once per solution content: a second call reads the cache; a solution whose content
    changed (here its torque, not its cost) is computed again, and so is a record of another computation
    (another fingerprint); `force` computes everything again."""
    store = Store(tmp_path)
    coarse_solution.save(tmp_path)
    name = coarse_solution.name
    first = _checks(store, {name: coarse_solution})[name]
    assert first["fingerprint"].startswith(coarse_solution.content_sha256()) and "apex_error" in first
    cache = json.loads((tmp_path / "checks.json").read_text())
    cache[name]["apex_error"] = 0.5
    (tmp_path / "checks.json").write_text(json.dumps(cache))
    assert _checks(store, {name: coarse_solution})[name]["apex_error"] == 0.5  # from the cache
    traj = replace(coarse_solution.trajectory, control_T=coarse_solution.trajectory.control_T * 1.1)
    edited = replace(coarse_solution, trajectory=traj)
    edited.save(tmp_path)
    assert edited.cost == coarse_solution.cost
    again = _checks(store, {name: edited})[name]
    assert again["apex_error"] != 0.5 and again["fingerprint"].startswith(edited.content_sha256())
    cache = json.loads((tmp_path / "checks.json").read_text())
    cache[name]["apex_error"], cache[name]["fingerprint"] = 0.5, edited.content_sha256() + ":other settings"
    (tmp_path / "checks.json").write_text(json.dumps(cache))
    assert _checks(store, {name: edited})[name]["apex_error"] == again["apex_error"]
    coarse_solution.save(tmp_path)
    assert _checks(store, {name: coarse_solution}, force=True)[name]["apex_error"] == first["apex_error"]
