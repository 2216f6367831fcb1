"""Sweeps: continuation along n_l on a coarse grid, resumable, and the crossover search."""

from __future__ import annotations

import json
import math
import shutil
from dataclasses import replace
from pathlib import Path

import pytest
from typer.testing import CliRunner

from mjhop.cli import app
from mjhop.model.problem import Problem, make_problem
from mjhop.ocp.search import solve
from mjhop.present.report import _sweep_section
from mjhop.studies import summary, sweep
from tests.conftest import COARSE


def test_points_and_parameters():
    pts = sweep.log_points(1.0, 1000.0, 4)
    assert pts[0] == pytest.approx(1.0) and pts[-1] == pytest.approx(1000.0)
    assert pts[1] / pts[0] == pytest.approx(10.0)
    assert sweep.params_at("n_l", 20.0).transmission.n_l == 20.0
    assert sweep.params_at("n_l", 20.0).transmission.friction
    assert sweep.params_at("apex", 1.4).apex_height == 1.4
    with pytest.raises(ValueError, match="sweep quantity"):
        sweep.SweepOptions("height", (1.0, 2.0))
    with pytest.raises(ValueError, match="0 < from < to"):
        sweep.log_points(10.0, 1.0, 5)


def test_the_paper_cases_are_added_to_the_line():
    values = sweep.with_cases(sweep.log_points(1.0, 1000.0, 15), "n_l")
    assert len(values) == 17 and 2.0 in values and 200.0 in values
    assert list(values) == sorted(values)
    assert sweep.with_cases((1.0, 2.0, 200.0), "n_l") == (1.0, 2.0, 200.0)
    assert sweep.params_at("n_l", 200.0).transmission.n_l == sweep.case_values("n_l")["ballscrew"]
    assert sweep.case_values("apex") == {"frictionless": 1.3}
    with pytest.raises(ValueError, match="use local or dask"), sweep.starts_pool("ray"):
        pass


THERM = sweep.SweepOptions(
    "n_l",
    (200.0, 250.0),
    cost_fns=("therm",),
    solver=replace(COARSE, start=replace(COARSE.start, max_cpu_s=1e4), polish=replace(COARSE.polish, max_cpu_s=1e4)),
    recheck_every=1,
)
"""Two points of C_therm along n_l on the coarse test grid, the first the ballscrew case (n_l = 200). Only
iteration limits may stop IPOPT here (a time limit depends on the machine), so every run finds the same optima."""


@pytest.fixture(scope="module")
def therm_sweep(tmp_path_factory) -> tuple[Path, list[sweep.Point]]:
    """(folder, points) of THERM solved once for this module's tests; a test that writes copies the folder."""
    out = tmp_path_factory.mktemp("therm_sweep")
    return out, sweep.run(out, THERM)


def test_coarse_sweep_resumes_and_reports_the_crossover(therm_sweep, tmp_path):
    """A second run in a copy of the sweep's folder loads every optimum instead of solving."""
    out = tmp_path / "sweep" / "n_l"
    shutil.copytree(therm_sweep[0], out)
    points = therm_sweep[1]
    assert [p.value for p in points] == [200.0, 250.0]
    assert all(set(p.solutions) == {"pea-therm", "sea-therm"} for p in points)
    files = sorted(out.rglob("*.json"))
    stamps = [f.stat().st_mtime_ns for f in files]
    again = sweep.run(out, THERM)
    assert [f.stat().st_mtime_ns for f in files] == stamps
    assert [p.cost("pea", "therm") for p in again] == [p.cost("pea", "therm") for p in points]
    (cross,) = sweep.crossovers(out, THERM, points, max_bisections=0)
    pea, sea = points[0].cost("pea", "therm"), points[0].cost("sea", "therm")
    if cross.value is None:
        assert "no sign change" in cross.note
    else:
        assert 200.0 <= cross.value <= 250.0
    assert math.isfinite(pea) and math.isfinite(sea)

    # the CLI resumes the same folder (nothing solved), writes the table, the record and the plot
    args = [
        "sweep",
        "n_l",
        "--from",
        "200",
        "--to",
        "250",
        "--points",
        "2",
        "--cost",
        "therm",
        "--no-cases",
        "--no-mujoco",
        "--out",
        str(out),
    ]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    assert [f.stat().st_mtime_ns for f in files] == stamps
    record = json.loads((out / "sweep.json").read_text())
    assert [p["value"] for p in record["points"]] == [200.0, 250.0]
    assert record["points"][0]["pea-therm"]["cost"] == pytest.approx(pea)
    assert f"{pea:.4g}" in (out / "sweep.md").read_text() and (out / "sweep.png").stat().st_size > 0
    # --no-solve reports the saved points only: the unsolved middle point shows as missing
    res = CliRunner().invoke(app, [*args[:7], "3", *args[8:], "--no-solve"])
    assert res.exit_code == 0, res.output
    assert "| 223.6 | - | - |" in (out / "sweep.md").read_text()
    section = _sweep_section(tmp_path)
    assert "## Sweep along n_l" in section and (tmp_path / "sweep/n_l/sweep.png").exists()


def test_sweep_agrees_with_a_direct_solve_at_a_paper_case(therm_sweep, tmp_path):
    """The sweep's point at n_l = 200 is the ballscrew problem: its optimum equals a direct solve's (1 %)."""
    reference = tmp_path / "reproduce"
    for actuator in ("pea", "sea"):
        solve(make_problem(actuator, "therm", "ballscrew"), COARSE).save(reference)
    rows = sweep.case_agreement(therm_sweep[1], "n_l", reference)
    assert {r["problem"] for r in rows} == {"pea-therm", "sea-therm"}
    assert all(r["case"] == "ballscrew" and r["converged"] for r in rows)
    assert max(abs(r["relative"]) for r in rows) < 0.01


def test_dask_sweep_equals_the_local_sweep(therm_sweep, tmp_path):
    """Same starts, same optima, on a Dask cluster as on this process."""
    distributed = pytest.importorskip("dask.distributed")
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True)
    with cluster, distributed.Client(cluster) as client:
        remote = sweep.run(tmp_path / "dask", THERM, executor="dask", address=client)
    for a, b in zip(therm_sweep[1], remote, strict=True):
        for key in ("pea-therm", "sea-therm"):
            assert b.solutions[key].converged == a.solutions[key].converged
            assert b.cost(*key.split("-")) == pytest.approx(a.cost(*key.split("-")), rel=1e-9)


def test_unconverged_points_are_solved_again_only_when_asked(tmp_path):
    """A CPU limit too short for IPOPT leaves the points unconverged; a plain rerun keeps them, a retry solves."""
    starved = replace(
        COARSE, start=replace(COARSE.start, max_cpu_s=0.005), polish=replace(COARSE.polish, max_cpu_s=0.005)
    )
    opts = sweep.SweepOptions("n_l", (150.0, 250.0), cost_fns=("therm",), solver=starved, recheck_every=1)
    first = sweep.run(tmp_path, opts)
    assert not any(s.converged for p in first for s in p.solutions.values())
    again = sweep.run(tmp_path, replace(opts, solver=COARSE))
    assert not any(s.converged for p in again for s in p.solutions.values())
    retried = sweep.run(tmp_path, replace(opts, solver=COARSE, retry_unconverged=True))
    assert all(s.converged for p in retried for s in p.solutions.values())
    assert any("retry[" in r.label for r in retried[0].solutions["pea-therm"].starts)


def _as(solution, actuator: str, cost_fn: str, value: float, cost: float, *, converged: bool, violation: float):
    """The coarse optimum relabelled as another problem of a sweep point, with a chosen cost and feasibility."""
    problem = Problem(actuator, cost_fn, sweep.params_at("n_l", value))
    costs = {**solution.costs_smoothed, cost_fn: cost}
    return replace(solution, problem=problem, converged=converged, max_violation=violation, costs_smoothed=costs)


def _point(solution, value: float, pea: float, sea: float, *, sea_converged=True, sea_violation=0.0):
    return sweep.Point(
        value,
        {
            "pea-mech": _as(solution, "pea", "mech", value, pea, converged=True, violation=0.0),
            "sea-mech": _as(solution, "sea", "mech", value, sea, converged=sea_converged, violation=sea_violation),
        },
    )


def test_a_crossover_is_bracketed_by_feasible_designs_where_optima_are_missing(coarse_solution, tmp_path):
    """The cheaper actuator changes between two points where it is decided: by two optima (the crossover
    interpolated) or by an unconverged side's feasible design below the other optimum (bracketed only, since
    a bound says nothing of where between the points the costs cross). An infeasible attempt decides nothing."""
    opts = sweep.SweepOptions("n_l", (10.0, 100.0), cost_fns=("mech",))
    optima = [_point(coarse_solution, 10.0, 0.1, 0.3), _point(coarse_solution, 100.0, 0.3, 0.1)]
    x = sweep._crossover(tmp_path, opts, optima, "mech", None, max_bisections=0)
    assert x.basis == "optima" and x.value == pytest.approx(math.sqrt(10.0 * 100.0))  # equal and opposite gaps

    bound = [
        optima[0],
        _point(coarse_solution, 20.0, 0.2, 0.25, sea_converged=False),  # undecided
        _point(coarse_solution, 100.0, 0.3, 0.1, sea_converged=False),
    ]
    x = sweep._crossover(tmp_path, opts, bound, "mech", None, max_bisections=0)
    assert x.basis == "feasible design" and x.bracket == (10.0, 100.0)
    assert "in the bracket" in summary.sweep_markdown("n_l", ("mech",), bound, [x], [])
    assert "| 20 | 0.2 | <= 0.25 |" in summary.sweep_markdown("n_l", ("mech",), bound, [x], [])

    attempt = [optima[0], _point(coarse_solution, 100.0, 0.3, 0.1, sea_converged=False, sea_violation=0.1)]
    x = sweep._crossover(tmp_path, opts, attempt, "mech", None, max_bisections=0)
    assert x.value is None and "no sign change over the 1 points" in x.note
    assert "| 100 | 0.3 | (0.1) |" in summary.sweep_markdown("n_l", ("mech",), attempt, [x], [])


def test_a_saved_unconverged_attempt_loads_as_the_points_feasible_design(coarse_solution, tmp_path):
    """A sibling optimum (same actuator and parameters, another cost function) is a hop that satisfies the
    unconverged problem's constraints: the point reports it, costed in the problem's own cost function."""
    opts = sweep.SweepOptions("n_l", (50.0, 500.0), cost_fns=("mech", "el"))
    folder = tmp_path / "n_l=50"
    _as(coarse_solution, "pea", "el", 50.0, 0.4, converged=True, violation=0.0).save(folder)
    _as(coarse_solution, "pea", "mech", 50.0, 0.9, converged=False, violation=0.2).save(folder)
    (point, _) = sweep.load_points(tmp_path, opts)
    design = point.solutions["pea-mech"]
    assert not design.converged and design.feasible and design.trajectory.label == "feasible[n_l=50-pea-el]"
    assert design.cost == pytest.approx(coarse_solution.costs_smoothed["mech"])


def test_refine_re_solves_the_points_inaccurate_optima_on_the_finer_mesh(therm_sweep, tmp_path, monkeypatch):
    """With refine, every optimum of a point is re-integrated (checks.json in the point's folder) and one that
    misses the accuracy requirement is re-solved on `refine_grid` (and, where that still misses, on its mesh
    refined locally); no optimum's miss grows. The coarse test grid's optima meet the re-integration
    requirement, so the test asks for an apex within 1e-5 instead (and refines uniformly beyond it)."""
    from mjhop.model.trajectory import Grid
    from mjhop.studies import pipeline
    from mjhop.studies.pipeline import Workers
    from mjhop.studies.store import Store
    from mjhop.verify import accuracy, verdicts

    for bounds in (verdicts.REINTEGRATION, verdicts.REINTEGRATION_UNIFORM):
        monkeypatch.setitem(bounds, "apex", 1e-5)
    shutil.copytree(therm_sweep[0], tmp_path, dirs_exist_ok=True)
    folders = [sweep._folder(tmp_path, "n_l", p.value) for p in therm_sweep[1]]
    misses = [
        {k: accuracy.miss(c) for k, c in pipeline.checks(Store(folder), p.solutions, Workers()).items()}
        for folder, p in zip(folders, therm_sweep[1], strict=True)
    ]
    opts = replace(THERM, solver=replace(THERM.solver, refine_grid=Grid((24, 20, 24))), refine=True)
    after = sweep.run(tmp_path, opts)
    refined = 0
    for p, old in zip(after, misses, strict=True):
        checks = json.loads((sweep._folder(tmp_path, "n_l", p.value) / "checks.json").read_text())
        for key, s in p.solutions.items():
            assert accuracy.miss(checks[key]) <= old[key] and checks[key]["fingerprint"].startswith(s.content_sha256())
            refined += s.grid == Grid((24, 20, 24)) or s.grid.widths is not None
    assert refined > 0 and any(m >= 1 for old in misses for m in old.values())


def test_the_optima_solved_at_a_point_go_through_the_chain_pass(coarse_solution, tmp_path, monkeypatch):
    """After the multistart, the optima solved at a point are solved once more from the point's other optima
    (`fallbacks.chain_many`); what the chain returns is what the point keeps and saves. Saved optima loaded on a
    resume are not chained again."""
    from mjhop.studies import pipeline

    value = 200.0
    opts = sweep.SweepOptions("n_l", (value, 300.0), cost_fns=("el", "mech"), solver=COARSE)

    def fake_solve_many(problems, *args, **kwargs):  # PEA optima only (a SEA's state has other dimensions)
        return {p.name: replace(coarse_solution, problem=p) for p in problems if p.actuator == "pea"}

    chained: list[list[str]] = []

    def fake_chain(solutions, targets, options, **kwargs):
        chained.append(sorted(targets))
        if "pea-mech" not in targets:
            return {}
        cheaper = {**coarse_solution.costs_smoothed, "mech": 0.5 * solutions["pea-mech"].cost}
        return {"pea-mech": replace(solutions["pea-mech"], costs_smoothed=cheaper)}

    monkeypatch.setattr(pipeline, "solve_many", fake_solve_many)
    monkeypatch.setattr(pipeline, "chain_many", fake_chain)
    point = sweep.solve_point(tmp_path, opts, value, {}, fresh=True)
    assert chained == [["pea-el", "pea-mech"]]
    saved = sweep.load_points(tmp_path, opts)[0].solutions["pea-mech"]
    assert point.solutions["pea-mech"].cost == pytest.approx(saved.cost)
    assert saved.cost == pytest.approx(0.5 * coarse_solution.costs_smoothed["mech"])
    sweep.solve_point(tmp_path, opts, value, {}, fresh=True)
    assert chained[1:] == [[]]  # the SEA problems are solved again (the fake leaves them out), no PEA one
    # a point saved before the sweep chained: chain_point chains every saved optimum, solving nothing else
    monkeypatch.setattr(pipeline, "solve_many", None)
    again = sweep.chain_point(tmp_path, opts, value)
    assert chained[2:] == [["pea-el", "pea-mech"]] and set(again.solutions) == {"pea-el", "pea-mech"}
    assert again.cost("pea", "mech") == pytest.approx(0.25 * coarse_solution.costs_smoothed["mech"])
