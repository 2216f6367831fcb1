"""The study driver: resume, fixed-design check, summary against the paper."""

import csv
import json

import pytest

from mjhop.model.trajectory import Origin
from mjhop.solution import Status, load, solution_path
from mjhop.studies import pipeline, reproduce, summary
from mjhop.studies.pipeline import Workers
from mjhop.studies.store import Store

from .conftest import COARSE


def test_resume_keeps_a_saved_optimum_and_writes_the_summary(coarse_solution, tmp_path, monkeypatch):
    from mjhop.verify import accuracy

    refined = []  # what goes through the accuracy refinement
    real = accuracy.refine
    monkeypatch.setattr(accuracy, "refine", lambda sols, *a, **kw: refined.append(sorted(sols)) or real(sols, *a, **kw))
    saved = coarse_solution.save(tmp_path)
    before = saved.stat().st_mtime_ns
    result = reproduce.run(tmp_path, options=COARSE, problems=[coarse_solution.problem])
    assert saved.stat().st_mtime_ns == before  # resumed: not solved again
    # converged: re-integrated and refined once; only what the release (or a sibling's design) changed
    # would go through the accuracy pass a second time
    assert refined == [[coarse_solution.name]]
    assert result.solutions[coarse_solution.name].cost == coarse_solution.cost

    # the fixed-design check at the paper's k = 7.80, n = 103
    fixed = result.fixed[coarse_solution.name]
    assert fixed.converged
    assert fixed.k == pytest.approx(7.80) and fixed.n == pytest.approx(103.0)
    assert load(solution_path(tmp_path / "fixed", fixed.problem)).cost == fixed.cost
    assert fixed.cost >= coarse_solution.cost - 1e-3  # the free optimum can only be better (up to the grid)

    rows = {r["problem"]: r for r in csv.DictReader((tmp_path / "summary.csv").open())}
    row = rows[coarse_solution.name]
    assert float(row["paper_cost"]) == 0.25
    assert float(row["cost_ratio"]) == pytest.approx(coarse_solution.cost / 0.25)
    assert float(row["cost_at_paper_design"]) == pytest.approx(fixed.cost)
    md = (tmp_path / "summary.md").read_text()
    assert coarse_solution.name in md and "Which actuator wins" in md
    assert rows["knee-sea-el"]["status"] == "missing"  # not asked for: shown, not hidden

    checks = result.checks[coarse_solution.name]
    assert abs(checks["apex_error"]) < 5e-3

    validation = json.loads((tmp_path / "validation.json").read_text())[coarse_solution.name]
    for form in ("callback", "native"):
        assert abs(validation[form]["apex_error"]) < 5e-3
    assert "MuJoCo validation" in md and f"| {coarse_solution.name} | yes | native |" in md

    timings = json.loads((tmp_path / "timings.json").read_text())  # what each stage of this run took
    assert {"solve", "fixed designs", "accuracy", "release", "MuJoCo validation", "summary"} <= set(timings["wall_s"])
    assert all(w >= 0 for w in timings["wall_s"].values())
    assert timings["wall_s"]["fixed designs"] > timings["wall_s"]["solve"]  # resumed: nothing solved; fixed: solved


def test_a_fixed_design_problem_is_warm_started_from_its_own_free_optimum(coarse_solution, tmp_path, monkeypatch):
    """Each held-design problem gets its own free optimum as a warm start, not the related free optima a free
    problem gets (the neighbours' coarse optima come in the multistart's own round)."""
    asked = {}

    def solve(store, missing, existing, options, workers, warm):
        asked.update(warm)
        return {}

    monkeypatch.setattr(pipeline, "solve", solve)
    problems = [reproduce.make_problem("pea", cost, "frictionless") for cost in ("el", "mech")]
    solutions = {p.name: coarse_solution for p in problems}  # one solution standing for both free optima
    reproduce._fixed_designs(
        tmp_path, problems, solutions, summary.published(), COARSE, Workers(), force=True, retry_unconverged=True
    )
    labels = {name: [str(g.origin) for g in guesses] for name, guesses in asked.items()}
    assert len(labels) == 2
    for name, got in labels.items():
        free = name.split("-k")[0]
        assert got == [f"warm[free:{free}]"], name


def test_the_refinement_runs_beside_the_fixed_design_problems():
    """`_beside` runs its two jobs at once where there is a pool (the side job here can only finish once the
    main one has started), and one after the other without one."""
    import threading

    started = threading.Event()
    main = lambda: started.set() or "main"  # noqa: E731
    side = lambda: "side" if started.wait(10) else "alone"  # noqa: E731
    assert reproduce._beside(main, side, parallel=True) == ("main", "side")
    started.clear()
    sequential = reproduce._beside(main, lambda: "side" if started.is_set() else "alone", parallel=False)
    assert sequential == ("main", "alone")


def test_corrupt_saved_solution_is_solved_again(coarse_solution, tmp_path):
    path = coarse_solution.save(tmp_path)
    path.write_text("{ not json")
    assert Store(tmp_path).load_all({coarse_solution.name: coarse_solution.problem}) == {}


def test_published_numbers_are_the_papers():
    pub = summary.published()
    assert pub["ballscrew"]["sea"]["mech"] == {"cost": 0.096, "k": 23.3, "n": 256.0}
    assert "knee" not in pub


def test_an_unconverged_problem_gets_no_verdict_against_the_paper(coarse_solution):
    """However low its cost, an unconverged attempt is not an optimum: never 'lower than paper'."""
    from dataclasses import replace

    pub = summary.published()
    cases = (
        (True, 0.0, "| within 10 % |"),
        (False, 1.0, "**unconverged** (not an optimum)"),
        (False, 0.0, "**unconverged**; the cost is a feasible design's"),
    )
    for converged, violation, verdict in cases:
        sol = replace(
            coarse_solution,
            converged=converged,
            costs_smoothed={**coarse_solution.costs_smoothed, "el": 0.2},
            max_violation=violation,
        )
        md = summary.summary_markdown(summary.summary_rows({sol.name: sol}, {}, {}, pub), {sol.name: sol}, pub)
        row = next(line for line in md.splitlines() if line.startswith(f"| {sol.name} | 0.2 | 0.25 |"))
        assert ("lower than paper" in row) == converged and (verdict in row) == (not converged)


def test_a_feasible_design_decides_the_winner_only_below_the_other_optimum(coarse_solution):
    """The unconverged side's optimum costs at most its feasible design: cheaper than the other side's optimum,
    it wins; dearer, nothing is decided. Without feasibility (a failed attempt) it never decides."""
    from dataclasses import replace

    from mjhop.model.problem import make_problem

    pea = coarse_solution  # frictionless PEA C_el, converged
    sea_problem = make_problem("sea", "el", "frictionless")
    for sea_cost, violation, expected in (
        (0.5 * pea.cost, 0.0, ("SEA", "feasible design")),
        (2.0 * pea.cost, 0.0, (None, None)),
        (0.5 * pea.cost, 1.0, (None, None)),
    ):
        sea = replace(
            pea,
            problem=sea_problem,
            converged=False,
            max_violation=violation,
            costs_smoothed={**pea.costs_smoothed, "el": sea_cost},
        )
        w = next(
            w
            for w in summary.winners({pea.name: pea, sea.name: sea}, summary.published())
            if w["transmission"] == "frictionless" and w["cost_fn"] == "el"
        )
        assert (w["ours"], w["basis"]) == expected
        assert w["paper"] == "SEA"


def test_a_kept_unconverged_problem_is_saved_as_its_cheapest_feasible_design(coarse_solution, tmp_path):
    """--no-retry-unconverged: a saved infeasible attempt is not solved again but replaced, on disk too, by the
    saved sibling optimum that satisfies its constraints; the default resume leaves it out (to be re-solved)."""
    from dataclasses import replace

    from mjhop.model.problem import make_problem

    mech = make_problem("pea", "mech", "frictionless")
    attempt = replace(coarse_solution.trajectory, origin=Origin.parse("polish[cold-0]"))
    failed = replace(
        coarse_solution,
        problem=mech,
        converged=False,
        status=Status.MAX_CPU_TIME,
        max_violation=0.1,
        trajectory=attempt,
    )
    coarse_solution.save(tmp_path)
    failed.save(tmp_path)
    store = Store(tmp_path)
    problems = {p.name: p for p in (coarse_solution.problem, mech)}
    assert set(store.load_all(problems)) == {coarse_solution.name}
    existing = store.load_all(problems, unconverged=True)
    kept = pipeline.feasible(store, existing, existing.values())
    back = load(solution_path(tmp_path, mech))
    for sol in (kept[mech.name], back):
        assert not sol.converged and sol.feasible and sol.status == Status.MAX_CPU_TIME
        assert sol.trajectory.label == "feasible[frictionless-pea-el]"
        assert sol.cost == pytest.approx(coarse_solution.costs_smoothed["mech"])


def test_the_chain_pass_keeps_a_cheaper_optimum_found_from_a_neighbour(coarse_solution, tmp_path):
    """A problem solved in this run is solved again from its neighbours' optima: PEA C_mech, whose saved
    'optimum' is a dear fake, gets the one reached from the C_el optimum, cheaper, with both records kept.
    A problem that is not a target (one loaded on a resume) is left alone."""
    from dataclasses import replace

    from mjhop.model.problem import make_problem

    mech = make_problem("pea", "mech", "frictionless")
    dear = {**coarse_solution.costs_smoothed, "mech": 10.0 * coarse_solution.costs_smoothed["mech"]}
    fake = replace(coarse_solution, problem=mech, costs_smoothed=dear)
    solutions = {coarse_solution.name: coarse_solution, mech.name: fake}
    chained = pipeline.chain(Store(tmp_path), solutions, [mech.name], COARSE, Workers())
    assert chained[coarse_solution.name] is coarse_solution
    best = chained[mech.name]
    assert best.converged and best.cost < fake.cost
    assert len(best.starts) > len(fake.starts) and any("warm[frictionless-pea-el]" in r.label for r in best.starts)
    assert load(solution_path(tmp_path, mech)).cost == pytest.approx(best.cost)
    assert not solution_path(tmp_path, coarse_solution.problem).exists()


def test_an_unconverged_free_problem_is_released_from_its_fixed_design_optimum(
    coarse_solution, held_solution, tmp_path
):
    """The reproduce step after the fixed-design check: a free problem whose optimum did not converge is solved
    from its converged fixed-design optimum with k and n_r free, and the converged result is saved."""
    from dataclasses import replace

    failed = replace(coarse_solution, converged=False, status=Status.MAX_CPU_TIME)
    got = pipeline.release(Store(tmp_path), {failed.name: failed}, [held_solution], COARSE, Workers())[failed.name]
    assert got.converged and got.cost < held_solution.cost
    back = load(solution_path(tmp_path, failed.problem))
    assert back.converged and back.cost == pytest.approx(got.cost) and back.starts[-1].label.startswith("release[")


def test_the_study_names_each_optimum_that_fails_a_check(coarse_solution):
    """`ReproduceResult.failed_checks` (what makes `mjhop reproduce` exit 1): none where the re-integration and
    both MuJoCo replays pass; the re-integration's verdict where it misses or failed; a replay's where it is
    missing or misses."""
    name = coarse_solution.name
    good_replay = {"apex_error": 1e-4, "costs_sim": {"el": 1.0}, "costs_opt": {"el": 1.0}, "energy_residual": 0.0}
    validation = {name: {"callback": good_replay, "native": good_replay}}

    def result(check: dict, validation: dict) -> reproduce.ReproduceResult:
        return reproduce.ReproduceResult({name: coarse_solution}, {}, {name: check}, [], "", validation=validation)

    ok = {"apex_error": 1e-5, "cost_rel_error": 1e-4}
    assert result(ok, validation).failed_checks() == []
    (line,) = result({"apex_error": 1e-5, "cost_rel_error": -5.6e-3}, validation).failed_checks()
    assert line.startswith(f"{name}: FAIL (re-integration)") and "cost error" in line
    (line,) = result({"error": "diverged"}, validation).failed_checks()
    assert "diverged" in line
    missing = result(ok, {name: {"callback": good_replay}}).failed_checks()
    assert len(missing) == 1 and "MuJoCo" in missing[0] and "no hop recorded" in missing[0]
