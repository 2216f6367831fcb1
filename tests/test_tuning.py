"""The LQR's weight tuning: the rule that picks a scale, and what a row records of it."""

from __future__ import annotations

import pytest

from mjhop.model.params import ParameterError
from mjhop.solution import load
from mjhop.studies import robustness as rb
from mjhop.studies.tuning import WeightTuning, tune_weights
from tests.conftest import OPTIMA


def test_the_weight_tuning_keeps_the_default_unless_another_scale_does_clearly_better():
    """The rule of `WeightTuning`: the chosen scale is the default, or one whose nominal hop stays within the
    cost limit and whose share on target beats the default's by at least the margin; the row records the
    settings it was tuned with."""
    sol = load(OPTIMA / "frictionless-sea-el.json")
    tuning = WeightTuning(scales=(0.1, 10.0), samples=4, hops=3)
    tuned = tune_weights(sol, tuning, rb.StudyOptions(threads=1))
    shares = tuned["on_target"]
    assert tuned["scale"] in tuning.scales and tuned.items() >= tuning.record().items()
    ratios = tuned["nominal_cost_ratio"]
    allowed = [s for s in shares if s == "0.1" or ratios[s] <= tuning.cost_limit]
    if tuned["scale"] != 0.1:
        chosen = f"{tuned['scale']:g}"
        assert chosen in allowed and shares[chosen] >= shares["0.1"] + tuning.margin
    else:
        assert shares["0.1"] >= rb.ON_TARGET_GOAL or max(shares[s] for s in allowed) < shares["0.1"] + tuning.margin


@pytest.mark.parametrize(
    "bad", [{"scales": ()}, {"scales": (0.1, -1.0)}, {"samples": 0}, {"hops": 2}, {"margin": -0.1}]
)
def test_tuning_settings_that_cannot_tune_are_refused(bad):
    with pytest.raises(ParameterError, match="WeightTuning"):
        WeightTuning(**bad)
