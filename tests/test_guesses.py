"""Initial guesses are kinematic hops: ballistic flight from the apex, continuous at the events, the clamp's
foot landing at rest, the torque within the motor's limit."""

from __future__ import annotations

import numpy as np
import pytest

from mjhop.model.dynamics import LAYOUTS
from mjhop.model.params import HopperParams
from mjhop.ocp import guesses
from mjhop.ocp.guesses import default_specs


@pytest.mark.parametrize("actuator", ["pea", "sea"])
def test_every_default_start_is_a_ballistic_hop_from_the_apex(actuator):
    """Flight down starts at rest at the apex height and falls freely: y(t) = y* - g t^2 / 2 (the law of a
    body under gravity alone), and stance starts where flight down ends."""
    params = HopperParams()
    names = LAYOUTS[actuator].flight
    y, yd = names.index("y"), names.index("yd")
    for spec in guesses.default_specs(actuator, params.transmission.n_l):
        traj = guesses.build(actuator, params, spec)
        down, stance = traj.phases[0], traj.phases[1]
        t = down.tau * traj.durations[0]
        assert min(traj.durations) > 0
        assert np.allclose(down.x[:, y], params.apex_height - 0.5 * params.g * t**2, atol=1e-9)
        assert abs(down.x[0, yd]) < 1e-12 and np.isclose(stance.x[0, 0], down.x[-1, y])
        assert np.all(np.abs(traj.control_T) <= params.T_mmax * (1 + 1e-12))


def test_the_clamp_lands_its_foot_at_rest():
    """Clamping retracts the leg just before touchdown so that the foot's velocity yd - ld is zero there
    (no impact loss: the strategy's point)."""
    params = HopperParams()
    spec = next(s for s in guesses.default_specs("pea", params.transmission.n_l) if s.strategy == "clamp")
    down = guesses.build("pea", params, spec).phases[0]
    names = LAYOUTS["pea"].flight
    foot_velocity = down.x[-1, names.index("yd")] - down.x[-1, names.index("ld")]
    assert abs(foot_velocity) < 1e-6 * abs(down.x[-1, names.index("yd")])


def test_an_unknown_strategy_is_refused():
    with pytest.raises(ValueError, match="unknown strategy"):
        guesses.build("pea", HopperParams(), guesses.GuessSpec("jump", 10.0, 1.0))


def test_guesses_cover_the_paper_strategies():
    assert {s.strategy for s in default_specs("pea", 1.0, 8)} == {"clamp", "passive", "oscillate"}
    assert {s.strategy for s in default_specs("sea", 1.0, 8)} == {"clamp", "passive"}
    specs = default_specs("pea", 200.0, 12)
    assert len(set(specs)) == 12 and all(s.n_r >= 1.0 for s in specs)
