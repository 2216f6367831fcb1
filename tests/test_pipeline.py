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
from tests.conftest import COARSE, EXAMPLES, OPTIMA


def test_an_inaccurate_optimum_is_refined_saved_and_its_check_cached(coarse_solution, tmp_path, monkeypatch):
    """With an apex requirement the coarse optimum misses, the accuracy stage re-solves it on `refine_grid`: the
    refined optimum (its re-integration misses by less) replaces it in the result and on disk, and its own
    check replaces the old one in checks.json, fingerprinted with the new content, so it is not computed again."""
    store, name, before, options = _inaccurate(coarse_solution, tmp_path, monkeypatch)
    solutions, checks = pipeline.accurate(store, {name: coarse_solution}, options, Workers())
    got = solutions[name]
    assert got.grid == Grid((24, 20, 24)) and accuracy.miss(checks[name]) < accuracy.miss(before)
    assert load(solution_path(tmp_path, coarse_solution.problem)).content_sha256() == got.content_sha256()
    cached = json.loads((tmp_path / pipeline.CHECKS).read_text())[name]
    assert cached == checks[name] and cached["fingerprint"].startswith(got.content_sha256())
    monkeypatch.setattr(accuracy, "check_file", lambda path: 1 / 0)  # a second pass reads the cache
    assert pipeline.checks(store, solutions, Workers()) == checks


def test_a_library_optimum_of_the_same_problem_is_solved_again_on_its_own_grid(tmp_path):
    """The paper's knee hopper written in SI units states the same NLPs as `models/optima`'s knee problems
    (`Problem.same_nlp`), so their optimum, solved again for the design's problem on its own grid, is the
    design's optimum: converged, the same cost to 1e-6, saved under the design's problem, its origin naming
    the library. An optimum of another hopper is not taken, and one the design already matches is not
    solved again."""
    from mjhop.model.design import load_design
    from mjhop.studies.recommend import problems_of

    problems = {"sea-el": problems_of(load_design(EXAMPLES / "paper-knee.toml"))["sea-el"]}
    library = {n: load(OPTIMA / f"{n}.json") for n in ("knee-sea-el", "frictionless-sea-el")}
    store = Store(tmp_path)
    got = pipeline.from_library(store, problems, {}, library, COARSE, Workers())["sea-el"]
    shipped = library["knee-sea-el"]
    assert got.converged and got.problem == problems["sea-el"] and got.grid == shipped.grid
    assert abs(got.cost / shipped.cost - 1) < 1e-6
    assert got.trajectory.label.endswith("[warm[library:knee-sea-el]]")
    assert store.load(problems["sea-el"]).content_sha256() == got.content_sha256()
    again = pipeline.from_library(store, problems, {"sea-el": got}, library, COARSE, Workers(pool=_NoPool()))
    assert again["sea-el"] is got


class _NoPool:
    """A pool that fails the test if a stage hands it any work."""

    def map(self, fn, items):
        raise AssertionError(f"nothing should be solved, was asked for {list(items)}")


def test_a_resumed_study_does_not_refine_again_what_it_refined(coarse_solution, tmp_path, monkeypatch):
    """refinements.json records each refinement by the solution it started from and the one it gave: a second
    pass neither refines the refined optimum on the same mesh nor retries a refinement that did not help; a
    tighter requirement is another computation, so under it the refined optimum is asked about again."""
    store, name, _, options = _inaccurate(coarse_solution, tmp_path, monkeypatch)
    asked: list[set[str]] = []
    real = accuracy.refine

    def refine(todo, records, options, **kw):
        asked.append(set(todo))
        return real(todo, records, options, **kw)

    monkeypatch.setattr(accuracy, "refine", refine)
    solutions, _ = pipeline.accurate(store, {name: coarse_solution}, options, Workers())
    assert solutions[name].grid == Grid((24, 20, 24))
    pipeline.accurate(store, solutions, options, Workers())
    assert asked == [{name}, set()]
    monkeypatch.setattr(accuracy, "refine", lambda todo, records, options, **kw: asked.append(set(todo)) or {})
    for bounds in (verdicts.REINTEGRATION, verdicts.REINTEGRATION_UNIFORM):
        monkeypatch.setitem(bounds, "apex", 1e-12)
    pipeline.accurate(store, solutions, options, Workers())
    assert asked == [{name}, set(), {name}]

    monkeypatch.setattr(accuracy, "refine", lambda todo, records, options, **kw: asked.append(set(todo)) or {})
    asked.clear()
    other = Store(tmp_path / "other")
    coarse_solution.save(other.folder)
    for _ in range(2):
        pipeline.accurate(other, {name: coarse_solution}, options, Workers())
    assert asked == [{name}, set()], "a refinement that did not help is not retried"


def _inaccurate(solution, folder, monkeypatch):
    """A store holding `solution` under an apex requirement (and uniform bound) it misses by 2x, and options that
    refine on a 24/20/24 mesh: (store, its key, its check, options)."""
    solution.save(folder)
    before = accuracy.check(solution)
    for bounds in (verdicts.REINTEGRATION, verdicts.REINTEGRATION_UNIFORM):
        monkeypatch.setitem(bounds, "apex", abs(before["apex_error"]) / 2)
    return Store(folder), solution.name, before, replace(COARSE, refine_grid=Grid((24, 20, 24)))
