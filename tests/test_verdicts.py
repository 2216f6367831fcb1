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
    assert verdicts.reintegration(5e-4, 4e-3, converged=True).passes
    v = verdicts.reintegration(2e-3, 1e-3, converged=True)
    assert not v.passes and v.misses == ("apex error +2.00e-03 outside +-0.001",)
    assert not verdicts.reintegration(0.0, math.nan, converged=True).passes
    assert verdicts.reintegration_miss(5e-4, 5e-3) == pytest.approx(1.0)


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
