"""The LQR's weight tuning: the rule that picks a scale, and what a row records of it."""

from __future__ import annotations

import pytest

from mjhop.model.params import ParameterError
from mjhop.solution import load
from mjhop.studies import robustness as rb
from mjhop.studies.tuning import WeightTuning, tune_weights
from tests.conftest import OPTIMA

FAST_MULTIPLIER = 2.5e-4  # the multiplier at a coarser step than the study's: these tests check the rule


def test_the_weight_tuning_picks_the_first_scale_that_meets_the_goals():
    """The rule of `WeightTuning`: the chosen scale is the first that puts enough runs on target, keeps their
    median cost increase and the nominal hop within their limits and the closed loop's largest multiplier
    within its bound; where none
    does, the default or one within the cost limit whose share on target beats the default's by the margin.
    The row records the settings it was tuned with and every measurement the choice rests on."""
    sol = load(OPTIMA / "frictionless-sea-el.json")
    tuning = WeightTuning(scales=(0.1, 10.0), samples=4, hops=3, multiplier_timestep=FAST_MULTIPLIER)
    tuned = tune_weights(sol, tuning, rb.StudyOptions(threads=1))
    assert tuned["scale"] in tuning.scales and tuned.items() >= tuning.record().items()
    shares, ratios, mults = tuned["on_target"], tuned["nominal_cost_ratio"], tuned["multiplier"]
    increases = tuned["cost_increase"]
    assert set(shares) == set(ratios) == set(mults) == set(increases)

    def meets(s: str) -> bool:
        ok = shares[s] >= rb.ON_TARGET_GOAL and ratios[s] <= tuning.cost_limit
        ok = ok and increases[s] <= tuning.cost_increase_for("el")
        return ok and mults[s] is not None and mults[s] <= tuning.max_multiplier

    tried = [f"{s:g}" for s in tuning.scales][: len(shares)]
    chosen = f"{tuned['scale']:g}"
    if any(meets(s) for s in tried):
        assert meets(chosen) and not any(meets(s) for s in tried[: tried.index(chosen)])
        assert chosen == tried[-1], "the tuning stops at the first scale that meets the goals"
    else:
        allowed = [s for s in shares if s == "0.1" or ratios[s] <= tuning.cost_limit]
        assert chosen in allowed
        assert chosen == "0.1" or shares[chosen] >= shares["0.1"] + tuning.margin


def test_a_scale_whose_closed_loop_is_too_slow_is_passed_over():
    """The multiplier goal acts: with a bound no closed loop can meet, no scale meets the goals and the
    multiplier is measured for every scale that met the other two."""
    sol = load(OPTIMA / "frictionless-sea-el.json")
    tuning = WeightTuning(
        scales=(0.1, 10.0), samples=4, hops=3, max_multiplier=1e-9, multiplier_timestep=FAST_MULTIPLIER
    )
    tuned = tune_weights(sol, tuning, rb.StudyOptions(threads=1))
    assert set(tuned["on_target"]) == {"0.1", "10"}
    for s, share in tuned["on_target"].items():
        met_others = share >= rb.ON_TARGET_GOAL and tuned["nominal_cost_ratio"][s] <= tuning.cost_limit
        assert (tuned["multiplier"][s] is not None) == met_others


def test_a_scale_whose_monte_carlo_costs_too_much_is_passed_over():
    """The Monte Carlo's cost goal acts: with a limit no run can meet (the cost per unit of fall energy halved),
    no scale meets the goals, so no multiplier is measured, and the row records each scale's median increase,
    that of a C_el optimum judged by `cost_increase_limit`."""
    sol = load(OPTIMA / "frictionless-sea-el.json")
    assert sol.problem.cost_fn == "el"
    tuning = WeightTuning(scales=(0.1, 10.0), samples=4, hops=3, cost_increase_limit=-0.5)
    tuned = tune_weights(sol, tuning, rb.StudyOptions(threads=1))
    assert set(tuned["cost_increase"]) == {"0.1", "10"}
    assert all(-0.5 < v < 1.0 for v in tuned["cost_increase"].values())
    assert all(m is None for m in tuned["multiplier"].values())
    assert tuning.cost_increase_for("mech") == tuning.cost_increase_limit_mech != tuning.cost_increase_limit


def test_the_nominal_goal_is_judged_at_the_step_that_resolves_the_hop(monkeypatch):
    """A scale's nominal cost ratio is that of the nominal hop at the step that resolves it
    (`robustness.resolved_nominal` from `check_timestep`), as the study checks it, not at the Monte Carlo's
    step nor at check_timestep where that leaves the hop unresolved (a grazing touchdown); the row records the
    rule and the step. The nominal run here has a step error of 1e6 dt^2 (the ladder resolves it at 6.25e-5)."""
    from mjhop.studies import tuning as tn

    def nominal(solution, options):
        made.append(options.timestep)
        ratio = 1.0 + 1e6 * options.timestep**2
        return {"hops": options.hops, "apex_error_max": 0.0, "cost_ratio": ratio, "timestep": options.timestep}

    made: list[float] = []
    monkeypatch.setattr(rb, "nominal", nominal)
    sol = load(OPTIMA / "frictionless-sea-el.json")
    tuning = WeightTuning(scales=(0.1,), samples=2, hops=3, check_timestep=2.5e-4, cost_limit=1.001)
    tuned = tn.tune_weights(sol, tuning, rb.StudyOptions(threads=1))
    assert made[:4] == [2.5e-4, 1.25e-4, 6.25e-5, 3.125e-5]
    assert tuned["nominal_timestep"]["0.1"] == 6.25e-5 == made[-1]
    assert tuned["nominal_cost_ratio"]["0.1"] == 1.0 + 1e6 * 6.25e-5**2
    assert tuned["check_timestep"] == 2.5e-4 and tuned["nominal_check"] == tn.NOMINAL_CHECK


def test_the_multiplier_goal_is_judged_at_its_own_step():
    """A scale's multiplier is that of the closed loop at `multiplier_timestep` (where MuJoCo's hop map is
    smooth over the difference step, `stability.CLOSED_LOOP_TIMESTEP` by default), not at the nominal check's
    step; the row records it."""
    from dataclasses import replace

    from mjhop.sim.lqr import Weights
    from mjhop.studies.stability import CLOSED_LOOP_TIMESTEP
    from mjhop.studies.tuning import largest_multiplier

    assert WeightTuning().multiplier_timestep == CLOSED_LOOP_TIMESTEP
    sol = load(OPTIMA / "frictionless-sea-el.json")
    tuning = WeightTuning(scales=(0.1,), samples=2, hops=3, multiplier_timestep=5e-4, cost_increase_limit=10.0)
    study = rb.StudyOptions(threads=1)
    tuned = tune_weights(sol, tuning, study)
    lqr = replace(study, mode="lqr", hops=3, weights=replace(Weights(), scale=0.1))
    assert tuned["multiplier"]["0.1"] == largest_multiplier(sol, replace(lqr, timestep=5e-4))
    assert tuned["multiplier"]["0.1"] != largest_multiplier(sol, replace(lqr, timestep=tuning.check_timestep))
    assert tuned["multiplier_timestep"] == 5e-4


@pytest.mark.parametrize(
    "bad",
    [
        {"scales": ()},
        {"scales": (0.1, -1.0)},
        {"samples": 0},
        {"hops": 2},
        {"margin": -0.1},
        {"max_multiplier": 0},
        {"check_timestep": 0.0},
        {"multiplier_timestep": -1e-5},
        {"cost_increase_limit": float("nan")},
        {"cost_increase_limit_mech": float("inf")},
    ],
)
def test_tuning_settings_that_cannot_tune_are_refused(bad):
    with pytest.raises(ParameterError, match="WeightTuning"):
        WeightTuning(**bad)
