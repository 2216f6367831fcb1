"""The requirements and their verdicts: a number inside its bound passes, one outside (or not a number)
misses and is named, and an unconverged solution never passes."""

import math

import pytest

from mjhop.verify import verdicts


def _replay_summary(apex=1e-4, cost=1e-3, residual=1e-5, failure=""):
    return {
        "apex_error": apex,
        "energy_residual": residual,
        "failure": failure,
        "costs_opt": {"mech": 1.0, "therm": 2.0, "el": 3.0},
        "costs_sim": {"mech": 1.0 * (1 + cost), "therm": 2.0, "el": 3.0},
    }


def test_reintegration_bounds():
    assert verdicts.reintegration(5e-5, 4e-4, converged=True).passes
    v = verdicts.reintegration(2e-4, 1e-4, converged=True)
    assert not v.passes and v.misses == ("apex error +2.00e-04 outside +-0.0001",)
    assert not verdicts.reintegration(0.0, math.nan, converged=True).passes
    assert verdicts.reintegration_miss(5e-5, 1e-3) == pytest.approx(1.0)
    assert verdicts.reintegration_miss(5e-4, 5e-3, verdicts.REINTEGRATION_UNIFORM) == pytest.approx(1.0)


def test_an_unconverged_solution_never_passes():
    v = verdicts.reintegration(0.0, 0.0, converged=False)
    assert not v.passes and v.misses == () and "not converged" in v.line()
    assert not verdicts.replay(_replay_summary(), converged=False).passes


@pytest.mark.parametrize(
    ("summary", "missed"),
    [
        (_replay_summary(), None),
        (_replay_summary(apex=6e-3), "apex error"),
        (_replay_summary(cost=-0.03), "cost error (C_mech)"),
        (_replay_summary(residual=2e-3), "energy residual"),
        (_replay_summary(failure="hop 2: no touchdown within the hop"), "replay failed: hop 2"),
        ({"failure": "the run stopped", "costs_opt": {}}, "replay failed: the run stopped"),
        (None, "no hop recorded"),
    ],
)
def test_replay_verdict(summary, missed):
    v = verdicts.replay(summary, converged=True)
    assert v.passes == (missed is None)
    if missed:
        assert any(missed in m for m in v.misses), v.misses
    d = v.to_dict()
    assert d["passes"] == v.passes and d["bounds"] == dict(verdicts.REPLAY)


GOOD_NOMINAL = {"hops": 100, "apex_error_max": 0.001, "cost_ratio": 1.01}
GOOD_MC = {
    "survival": 1.0,
    "on_target_fall_steady": 0.97,
    "apex_error_p95_steady": 0.01,
    "cost_per_energy_increase_median": 0.10,
}


@pytest.mark.parametrize(
    ("nominal", "mc", "multiplier", "cost_fn", "missed"),
    [
        ({}, {}, 0.3, "el", []),
        ({}, {"cost_per_energy_increase_median": 0.2}, 0.3, "el", ["median cost increase"]),
        ({}, {"cost_per_energy_increase_median": 0.2}, 0.3, "mech", []),  # C_mech's bound is 30 %
        ({}, {"survival": 0.999}, 0.3, "el", ["survival"]),
        ({"hops": 99, "cost_ratio": 1.03}, {}, 0.3, "therm", ["nominal hops", "nominal cost ratio"]),
        (
            {},
            {"on_target_fall_steady": 0.94, "apex_error_p95_steady": 0.03},
            0.6,
            "el",
            ["on target", "steady p95", "multiplier"],
        ),
        ({}, {}, None, "el", ["multiplier"]),  # not measured: no pass
        ({"resolved": True, "timestep": 1.25e-4}, {}, 0.3, "el", []),
        ({"resolved": False, "timestep": 3.125e-5}, {}, 0.3, "el", ["nominal hop not resolved"]),
    ],
)
def test_robustness_verdict_names_every_bound_it_misses(nominal, mc, multiplier, cost_fn, missed):
    """Each bound of ROBUSTNESS missed is named, one at the edge included (99.9 % survival is not 100 %), and
    neither a multiplier that was not measured nor a nominal run at a step that does not resolve it passes."""
    v = verdicts.robustness(GOOD_NOMINAL | nominal, GOOD_MC | mc, multiplier, cost_fn=cost_fn, converged=True)
    assert v.passes == (not missed)
    assert [m.split(" ")[0] for m in v.misses] == [w.split(" ")[0] for w in missed]
    assert all(any(m.startswith(w) for m in v.misses) for w in missed)


def test_the_steady_p95_bound_is_met_at_it_and_not_above_or_unmeasured():
    """`steady_p95_met`: at most ROBUSTNESS's steady_p95 meets it; above it, None or nan (not measured) do not."""
    bound = verdicts.ROBUSTNESS["steady_p95"]
    assert verdicts.steady_p95_met(bound) and verdicts.steady_p95_met(0.0)
    assert not any(verdicts.steady_p95_met(v) for v in (bound * 1.001, None, float("nan")))


def test_the_failed_keys_are_the_bounds_the_verdict_names_and_a_near_miss_shows_its_decimal():
    """`robustness_failed` gives the ROBUSTNESS keys a verdict misses (a lower bound for hops, survival and on
    target, an upper bound for the rest; nan misses both kinds), and the on-target miss prints a decimal, so
    94.9 % does not read as the 95 % it misses."""
    v = verdicts.robustness(
        GOOD_NOMINAL,
        GOOD_MC | {"on_target_fall_steady": 0.949, "apex_error_p95_steady": float("nan")},
        0.3,
        cost_fn="el",
        converged=True,
    )
    assert verdicts.robustness_failed(v.measured, v.bounds) == ("on_target", "steady_p95")
    assert v.misses[0] == "on target 94.9% (need >= 95.0%)"
