"""The stages a study runs over its store: each saves what it changes, and the accuracy stage keeps its cache in
step with the refined optima."""

import json
from dataclasses import replace

from mjhop.model.trajectory import Grid
from mjhop.solution import load, solution_path
from mjhop.studies import pipeline
from mjhop.studies.pipeline import Workers
from mjhop.studies.store import Store
from mjhop.verify import accuracy, verdicts
from tests.conftest import COARSE


def test_an_inaccurate_optimum_is_refined_saved_and_its_check_cached(coarse_solution, tmp_path, monkeypatch):
    """With an apex requirement the coarse optimum misses, the accuracy stage re-solves it on `refine_grid`: the
    refined optimum (its re-integration misses by less) replaces it in the result and on disk, and its own
    check replaces the old one in checks.json, fingerprinted with the new content, so it is not computed again."""
    store = Store(tmp_path)
    coarse_solution.save(tmp_path)
    name = coarse_solution.name
    before = accuracy.check(coarse_solution)
    monkeypatch.setitem(verdicts.REINTEGRATION, "apex", abs(before["apex_error"]) / 2)
    options = replace(COARSE, refine_grid=Grid((24, 20, 24)))
    solutions, checks = pipeline.accurate(store, {name: coarse_solution}, options, Workers())
    got = solutions[name]
    assert got.grid == Grid((24, 20, 24)) and accuracy.miss(checks[name]) < accuracy.miss(before)
    assert load(solution_path(tmp_path, coarse_solution.problem)).content_sha256() == got.content_sha256()
    cached = json.loads((tmp_path / pipeline.CHECKS).read_text())[name]
    assert cached == checks[name] and cached["fingerprint"].startswith(got.content_sha256())
    monkeypatch.setattr(accuracy, "check_file", lambda path: 1 / 0)  # a second pass reads the cache
    assert pipeline.checks(store, solutions, Workers()) == checks
