"""Robustness studies: nominal tracking keeps hopping, studies resume, and Dask gives the local result exactly."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from mjhop.sim import control
from mjhop.solution import load
from mjhop.studies import robustness as rb
from tests.conftest import OPTIMA

SMALL = rb.StudyOptions(mode="tracking", hops=3, chunk_runs=2, threads=1)


@pytest.mark.parametrize("name", ["frictionless-sea-el", "ballscrew-sea-therm", "knee-pea-mech"])
def test_nominal_tracking_keeps_hopping_at_the_apex(name):
    sol = load(OPTIMA / f"{name}.json")
    runs = rb.simulate(sol, rb.errors_matrix([{}]), rb.StudyOptions(mode="tracking", hops=20))
    assert runs.hops[0] == 20
    assert np.max(np.abs(runs.apex[0] - 1.3)) / 1.3 < 0.01
    assert rb.summary(runs, sol, 20)["on_target"] == 1.0


def test_the_apex_pump_holds_a_pea_oscillation_optimum_that_the_feed_forward_loses():
    """frictionless-pea-therm at dt 1e-3: the feed-forward alone drifts > 5 % below the apex within 30 hops
    (the time step's error acts as a model error); the default PEA tracking (stance pump, integral action on
    the apex's energy) holds every apex within 1 %."""
    sol = load(OPTIMA / "frictionless-pea-therm.json")
    nominal = rb.errors_matrix([{}])
    plain = rb.simulate(sol, nominal, rb.StudyOptions(hops=30, gains=control.TrackingGains(apex_gain=0.0)))
    pumped = rb.simulate(sol, nominal, rb.StudyOptions(hops=30))
    assert np.nanmax(np.abs(plain.apex[0] - 1.3)) / 1.3 > 0.05
    assert pumped.hops[0] == 30 and np.max(np.abs(pumped.apex[0] - 1.3)) / 1.3 < 0.01


def test_a_hopper_without_spring_stiffness_is_seen_to_fail():
    """k x 0.2: the spring cannot carry the hop; the study reports fewer hops instead of garbage."""
    sol = load(OPTIMA / "frictionless-sea-el.json")
    runs = rb.simulate(sol, rb.errors_matrix([{"k": -0.8}]), rb.StudyOptions(mode="open-loop", hops=5))
    assert runs.hops[0] < 5
    assert np.isnan(runs.apex[0, runs.hops[0] :]).all()


def _errors():
    return np.vstack(
        [rb.one_at_a_time({"k": np.array([-0.1, 0.1])}), rb.monte_carlo(3, seed=7, spread=rb.DEFAULT_SPREAD)]
    )


def test_study_resumes_without_recomputing_finished_chunks(tmp_path):
    path = OPTIMA / "frictionless-pea-el.json"
    first = rb.run_study(path, _errors(), SMALL, tmp_path)
    chunks = sorted(tmp_path.glob("chunk-*.npz"))
    assert len(chunks) == 3
    kept = chunks[0].stat().st_mtime_ns
    chunks[1].unlink()
    again = rb.run_study(path, _errors(), SMALL, tmp_path)
    assert chunks[0].stat().st_mtime_ns == kept
    np.testing.assert_array_equal(first.apex, again.apex)
    np.testing.assert_array_equal(first.costs, again.costs)


def test_a_reused_folder_recomputes_for_another_solution_or_other_hops(tmp_path):
    """A saved chunk is reused only for the study it came from: the same errors with another solution or
    another number of hops are simulated again, and give what a fresh folder gives."""

    errors = _errors()[:2]
    pea, sea = OPTIMA / "frictionless-pea-el.json", OPTIMA / "frictionless-sea-el.json"
    rb.run_study(pea, errors, SMALL, tmp_path)
    other = rb.run_study(sea, errors, SMALL, tmp_path)
    fresh = rb.run_study(sea, errors, SMALL, tmp_path / "fresh")
    np.testing.assert_array_equal(other.costs, fresh.costs)
    longer = rb.run_study(sea, errors, replace(SMALL, hops=4), tmp_path)
    assert longer.apex.shape == (2, 4) and np.all(longer.hops == 4)
    np.testing.assert_array_equal(longer.apex[:, :3], fresh.apex)  # the same first hops, from scratch


def test_dask_local_cluster_gives_the_local_result_exactly():
    distributed = pytest.importorskip("dask.distributed")
    path = OPTIMA / "frictionless-pea-el.json"
    local = rb.run_study(path, _errors(), SMALL)
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False)
    with cluster, distributed.Client(cluster) as client:
        remote = rb.run_study(path, _errors(), SMALL, executor="dask", address=client)
    for field in ("errors", "hops", "apex", "costs", "saturated"):
        np.testing.assert_array_equal(getattr(local, field), getattr(remote, field))


def test_monte_carlo_is_seeded_and_bad_input_is_refused():
    a = rb.monte_carlo(5, 1, rb.DEFAULT_SPREAD)
    np.testing.assert_array_equal(a, rb.monte_carlo(5, 1, rb.DEFAULT_SPREAD))
    assert not np.array_equal(a, rb.monte_carlo(5, 2, rb.DEFAULT_SPREAD))
    with pytest.raises(ValueError, match="unknown parameter 'stiffness'"):
        rb.errors_matrix([{"stiffness": 0.1}])
    with pytest.raises(ValueError, match="NAME=FROM:TO:COUNT"):
        rb.parse_grid("k=0.1")
    with pytest.raises(ValueError, match="above -1"):
        rb.errors_matrix([{"k": -1.5}])
    with pytest.raises(ValueError, match="control_steps = 0"):
        rb.StudyOptions(control_steps=0)


def test_a_saved_chunk_records_the_controllers_update_period():
    """Runs made with another update period are other runs: the chunk fingerprint changes with it."""

    sol = load(OPTIMA / "frictionless-sea-el.json")
    assert rb.study_fingerprint(sol, SMALL) != rb.study_fingerprint(sol, replace(SMALL, control_steps=2))


@pytest.mark.parametrize("name", ["frictionless-pea-el", "frictionless-pea-therm"])
def test_return_map_multiplier_predicts_open_loop_error_growth(name):
    """|lambda_max| < 1: a perturbed apex state returns to the orbit; > 1: it leaves it (hops 5 to 10)."""
    sol = load(OPTIMA / f"{name}.json")
    from mjhop.studies.stability import closed_loop_map

    lam = closed_loop_map(sol, rb.StudyOptions(mode="open-loop")).largest
    opts = rb.StudyOptions(mode="open-loop", hops=10)
    nominal = rb.simulate(sol, rb.errors_matrix([{}]), opts)
    offset = np.zeros((1, 4))
    offset[0, 0] = 1e-3
    shifted = rb.simulate(sol, rb.errors_matrix([{}]), opts, offset)
    deviation = np.linalg.norm(shifted.apex_state[0] - nominal.apex_state[0], axis=1)
    assert (lam > 1) == (deviation[9] > deviation[4]), (lam, deviation)


def test_the_motor_constant_changes_only_the_thermal_cost():
    """K enters only the copper loss T_m^2 / K: at K x 1.05 the same hop's C_therm is exactly 1 / 1.05 of
    what it was and C_mech does not change."""
    sol = load(OPTIMA / "knee-sea-el.json")
    effect = rb.motor_constant_effect(sol, 0.05)
    assert effect["therm"] == pytest.approx(1 / 1.05 - 1, abs=1e-12)
    assert abs(effect["mech"]) < 1e-12 and effect["therm"] < effect["el"] < 0


def test_a_controllers_fingerprint_follows_its_code_not_its_formatting():
    """A published result records the fingerprint of its controller's code: reformatting, a comment or a
    docstring leave it, a changed constant or expression changes it, and each mode has its own."""
    base = 'def gain(x):\n    """Doc."""\n    return 2 * x  # twice\n'
    same = 'def gain(x):\n    """Another doc."""\n\n    return 2*x\n'
    other = 'def gain(x):\n    """Doc."""\n    return 3 * x\n'
    assert rb.code_fingerprint(base) == rb.code_fingerprint(same)
    assert rb.code_fingerprint(base) != rb.code_fingerprint(other)
    assert len({rb.controller_fingerprint(mode) for mode in rb.MODES}) == len(rb.MODES)


def test_a_mujoco_release_changes_every_fingerprint(monkeypatch):
    """MuJoCo's version counts as code: a release can move the runs with no code of ours changed, so each
    controller's fingerprint and the multipliers' measurement fingerprint change with it."""
    import mujoco

    before = {mode: rb.controller_fingerprint(mode) for mode in rb.MODES}
    measure = rb.measurement_fingerprint()
    monkeypatch.setattr(mujoco, "__version__", mujoco.__version__ + ".post1")
    assert all(rb.controller_fingerprint(mode) != before[mode] for mode in rb.MODES)
    assert rb.measurement_fingerprint() != measure


def test_every_module_the_simulation_runs_on_is_in_each_fingerprint():
    """A published row goes stale when the code that measured it changes: every `mjhop.sim` module that
    `mjhop.sim.batch` imports, directly or through another, is in SIMULATION_MODULES (in every mode's
    fingerprint) or is a controller's own module (in that controller's)."""
    import ast
    import importlib
    import inspect

    def sim_imports(name):
        tree = ast.parse(inspect.getsource(importlib.import_module(f"mjhop.{name}")))
        found = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("mjhop.sim"):
                mods = [node.module] if node.module != "mjhop.sim" else [f"mjhop.sim.{a.name}" for a in node.names]
                found |= {m.removeprefix("mjhop.") for m in mods}
        return found

    seen, todo = set(), ["sim.batch"]
    while todo:
        name = todo.pop()
        if name not in seen:
            seen.add(name)
            todo.extend(sim_imports(name))
    controllers = {m for mods in rb.CONTROLLER_MODULES.values() for m in mods}
    assert seen - set(rb.SIMULATION_MODULES) - controllers == set()
    assert set(rb.SIMULATION_MODULES) <= seen


def test_the_summary_tells_a_low_miss_from_a_high_one():
    """A run that survives with its steady apexes above the fall-height band counts as missed high, one below
    as missed low, one within the band as on target, and a run that falls as neither."""
    sol = load(OPTIMA / "frictionless-sea-el.json")
    fall = 1.3 - float(sol.trajectory.phases[0].x[-1, 0])
    apex = np.full((4, 5), 1.3)
    apex[1, 3] += 2 * rb.ON_TARGET * fall  # high
    apex[2, 4] -= 2 * rb.ON_TARGET * fall  # low
    apex[3, 2:] = np.nan  # fell
    n = len(apex)
    runs = rb.Runs(np.zeros((n, 10)), np.array([5, 5, 5, 2]), apex, np.zeros((n, 5, 3)), np.zeros(n), 1, 1.0)
    s = rb.summary(runs, sol, 5)
    assert (s["on_target_fall_steady"], s["missed_high_steady"], s["missed_low_steady"]) == (0.25, 0.25, 0.25)


def test_the_apex_band_counts_hops_three_on_apart_from_all_hops():
    """on_target_steady counts only hops STEADY_FROM + 1 on, on_target every hop, both against the apex
    height's band: a first hop 10 % high (before any hop-to-hop correction can act) leaves the run on target
    over hops 3-H and off it over all hops; a fourth hop 10 % high, off both."""
    sol = load(OPTIMA / "frictionless-sea-el.json")
    apex = np.full((3, 6), 1.3)
    apex[1, 0] *= 1.10
    apex[2, 3] *= 1.10
    n = len(apex)
    runs = rb.Runs(np.zeros((n, 10)), np.full(n, 6), apex, np.zeros((n, 6, 3)), np.zeros(n), 1, 1.0)
    s = rb.summary(runs, sol, 6)
    assert s["on_target_steady"] == pytest.approx(2 / 3)
    assert s["on_target"] == pytest.approx(1 / 3)


def test_the_summary_fingerprint_follows_the_summary_code(monkeypatch):
    """A published row records the fingerprint of the code that summarised its runs: a changed band or a
    changed first steady hop changes it (so the rows are summarised again), the fingerprints of the
    controllers' code do not move with it."""
    before, controllers = rb.summary_fingerprint(), rb.controller_fingerprint("lqr")
    monkeypatch.setattr(rb, "ON_TARGET", rb.ON_TARGET * 2)
    assert rb.summary_fingerprint() != before
    monkeypatch.undo()
    monkeypatch.setattr(rb, "STEADY_FROM", rb.STEADY_FROM + 1)
    assert rb.summary_fingerprint() != before
    monkeypatch.undo()
    assert rb.summary_fingerprint() == before and rb.controller_fingerprint("lqr") == controllers


def test_the_steady_p95_by_side_leaves_the_other_sides_hops_on_the_apex():
    """`steady_p95_by_side`: with every hop of one side put on the apex, the steady p95 is that of the other
    side's errors alone, so 10 % of the steady hops 5 % too low and none too high give a low-side p95 of 5 %
    and a high-side p95 of 0, while `summary`'s p95 of both sides together is the larger of the two; a run
    that fell counts only its hops made."""
    sol = load(OPTIMA / "frictionless-sea-el.json")
    apex = np.full((10, 12), 1.3)  # 10 runs, hops 3-12 steady: 100 steady hops
    apex[:, 2] = 1.3 * 0.95  # every run's first steady hop 5 % too low: 10 of 100
    apex[0, 3] = 1.3 * 1.01  # one hop 1 % too high
    apex[9, 11] = np.nan  # a run that fell in its last hop
    n = len(apex)
    runs = rb.Runs(np.zeros((n, 10)), np.full(n, 12), apex, np.zeros((n, 12, 3)), np.zeros(n), 1, 1.0)
    sides = rb.steady_p95_by_side(runs, sol)
    assert sides["low"] == pytest.approx(0.05)
    assert sides["high"] == pytest.approx(0.0)
    assert rb.summary(runs, sol, 12)["apex_error_p95_steady"] == pytest.approx(max(sides.values()))


def _nominal_with_step_error(coefficient: float, falls: tuple[float, ...] = ()):
    """A stand-in for `robustness.nominal` whose cost ratio at step dt is 1 + coefficient dt^2 (a second-order
    step error), falling one hop short at the steps in `falls`; it records the steps it ran."""
    made = []

    def nominal(solution, options):
        made.append(options.timestep)
        return {
            "hops": options.hops - (options.timestep in falls),
            "apex_error_max": 0.0,
            "cost_ratio": 1.0 + coefficient * options.timestep**2,
            "timestep": options.timestep,
        }

    return nominal, made


@pytest.mark.parametrize(
    ("coefficient", "step", "resolved", "runs"),
    [
        (4e5, 1.25e-4, True, 3),  # 1.025, 1.0063, 1.0016: halving 1.25e-4 moves the cost 0.47 %
        (1e6, 6.25e-5, True, 4),  # 1.0625, 1.0156, 1.0039, 1.0010: 4.6 %, 1.2 %, then 0.29 %
        (1e8, 1.5625e-5, False, 5),  # every halving moves it by more than 1 %: the finest run, unresolved
    ],
)
def test_the_nominal_check_runs_at_the_coarsest_step_whose_halving_moves_its_cost_under_the_resolution(
    monkeypatch, coefficient, step, resolved, runs
):
    """`resolved_nominal` halves the step from options.timestep until halving moves the nominal cost ratio
    (over RESOLUTION_HOPS hops) by less than RESOLUTION (1 %) and makes the check, of options.hops hops, at the
    coarser step of that pair; where MAX_HALVINGS (4) halvings do not get there, at the finest, marked
    unresolved. Its ladder lists the short runs, coarsest first."""
    fake, made = _nominal_with_step_error(coefficient)
    monkeypatch.setattr(rb, "nominal", fake)
    out = rb.resolved_nominal(None, rb.StudyOptions(mode="lqr", hops=100, timestep=2.5e-4))
    assert (out["timestep"], out["resolved"], out["hops"]) == (step, resolved, 100)
    assert out["cost_ratio"] == 1.0 + coefficient * step**2
    ladder = [2.5e-4 / 2**j for j in range(runs)]
    assert [r["timestep"] for r in out["ladder"]] == ladder and {r["hops"] for r in out["ladder"]} == {20}
    assert made == [*ladder, step]


def test_a_check_as_short_as_the_ladders_runs_is_the_ladders_run(monkeypatch):
    """A check of RESOLUTION_HOPS hops is the ladder's run at the step chosen, not a run made again."""
    fake, made = _nominal_with_step_error(4e5)
    monkeypatch.setattr(rb, "nominal", fake)
    out = rb.resolved_nominal(None, rb.StudyOptions(mode="lqr", hops=rb.RESOLUTION_HOPS, timestep=2.5e-4))
    assert made == [2.5e-4 / 2**j for j in range(3)] and out["timestep"] == 1.25e-4
    assert out["cost_ratio"] == 1.0 + 4e5 * 1.25e-4**2 and out["hops"] == rb.RESOLUTION_HOPS


def test_the_nominal_ladder_reuses_earlier_runs_and_a_fall_is_never_resolved(monkeypatch):
    """An earlier result with the same options is not made again, nor an earlier check at the step chosen (a
    row's nominal run from before the ladder); a pair of runs one of which falls short of its hops does not
    resolve the step, whatever their costs."""
    fake, made = _nominal_with_step_error(4e5)
    monkeypatch.setattr(rb, "nominal", fake)
    options = rb.StudyOptions(mode="lqr", hops=100, timestep=2.5e-4)
    first = rb.resolved_nominal(None, options)
    made.clear()
    assert rb.resolved_nominal(None, options, first) == first and made == []
    fake, made = _nominal_with_step_error(0.0, falls=(6.25e-5,))
    monkeypatch.setattr(rb, "nominal", fake)
    check = fake(None, options)
    made.clear()
    out = rb.resolved_nominal(None, options, check)
    assert made == [2.5e-4, 1.25e-4] and (out["timestep"], out["resolved"]) == (2.5e-4, True)
    out = rb.resolved_nominal(None, replace(options, timestep=1.25e-4))
    assert (out["timestep"], out["resolved"]) == (3.125e-5, True)  # 1.25e-4 and 6.25e-5 do not agree: it fell


@pytest.mark.parametrize(
    ("coefficient", "falls", "step"),
    [
        (1e4, (), 1e-3),  # 1.010 at 1e-3 against 1.0006 at the check's 2.5e-4: within 2 %
        (4e5, (), 2.5e-4),  # 1.4 at 1e-3, 1.025 at 2.5e-4 against the check's 1.0063 at 1.25e-4: 1.9 %
        (1e6, (), 1.25e-4),  # 2.0, 1.0625 (5.8 % over the check's 1.0039 at 6.25e-5), then 1.0156: 1.2 %
        (1e4, (1e-3,), 2.5e-4),  # within 2 % at 1e-3, but the hopper falls there
    ],
)
def test_the_monte_carlo_runs_at_the_coarsest_step_whose_nominal_cost_is_within_the_checks_margin(
    monkeypatch, coefficient, falls, step
):
    """`monte_carlo_step` keeps MONTE_CARLO_TIMESTEP (1e-3) where the nominal hop there makes every hop and costs
    within MONTE_CARLO_RESOLUTION (2 %, the nominal check's margin) of its cost at the nominal check's step, and
    otherwise takes the coarsest step of the check's ladder that does, so the step's error in the Monte Carlo's
    runs is no larger than the nominal check allows."""
    fake, made = _nominal_with_step_error(coefficient, falls=falls)
    monkeypatch.setattr(rb, "nominal", fake)
    options = rb.StudyOptions(mode="lqr", hops=100, timestep=2.5e-4)
    resolved = rb.resolved_nominal(None, options)
    made.clear()
    out = rb.monte_carlo_step(None, options, resolved)
    assert out["timestep"] == step and out["rule"] == rb.MONTE_CARLO_STEP_RULE
    assert made == [rb.MONTE_CARLO_TIMESTEP] and out["coarse"]["hops"] == rb.RESOLUTION_HOPS - bool(falls)
    made.clear()
    assert rb.monte_carlo_step(None, options, resolved, out) == out and made == []  # its coarse run reused


def test_a_study_at_the_monte_carlo_step_runs_at_the_step_its_ladder_gives(monkeypatch):
    """`at_monte_carlo_step` returns the options at `monte_carlo_step`'s step on the nominal ladder from
    NOMINAL_TIMESTEP, everything else as given."""
    fake, made = _nominal_with_step_error(4e5)
    monkeypatch.setattr(rb, "nominal", fake)
    options = rb.StudyOptions(mode="lqr", hops=7, timestep=1e-3, control_steps=5)
    out = rb.at_monte_carlo_step(None, options)
    assert out == replace(options, timestep=2.5e-4)  # as in the parametrised case above
    assert made[0] == rb.NOMINAL_TIMESTEP and rb.MONTE_CARLO_TIMESTEP in made


def test_the_recorded_step_is_the_rules_on_the_records_alone(monkeypatch):
    """`recorded_monte_carlo_step` gives `monte_carlo_step`'s step from a row's records without a run; records
    of another rule, or a ladder without its check's run, give None (the row is stale)."""
    fake, made = _nominal_with_step_error(4e5)
    monkeypatch.setattr(rb, "nominal", fake)
    options = rb.StudyOptions(mode="lqr", hops=100, timestep=2.5e-4)
    resolved = rb.resolved_nominal(None, options)
    step = rb.monte_carlo_step(None, options, resolved)
    made.clear()
    assert rb.recorded_monte_carlo_step(resolved, step) == step["timestep"] == 2.5e-4 and made == []
    assert rb.recorded_monte_carlo_step(resolved, step | {"rule": "another"}) is None
    assert rb.recorded_monte_carlo_step(resolved | {"ladder": resolved["ladder"][:1]}, step) is None
