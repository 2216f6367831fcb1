"""What a MuJoCo run records: forces split by origin that add up to what MuJoCo applied, and a ground force
that carries the hopper's weight once it stands still."""

from __future__ import annotations

import mujoco
import numpy as np

from mjhop.model.params import HopperParams
from mjhop.sim import mjcf
from mjhop.sim.trace import record


def _standing_run(steps: int = 200_000):
    """4 time units from a drop of 0.05, at a step under this lightly geared SEA's
    `steplimits.spring_step_limit` (4e-5: its motor side has only the rotor's inertia, so it follows the spring
    at once)."""
    params = HopperParams(k=30.0, n_r=1.0, zeta=0.3)
    model = mjcf.build_model("sea", params, mjcf.SimOptions(timestep=2e-5))
    data = mujoco.MjData(model)
    mjcf.set_state(model, data, "sea", np.array([1.05, 1.0, 0.0, 0.0, 0.0, 0.0]))
    return params, model, record(model, data, "sea", steps, lambda i, d: 0.0)


def test_a_hopper_at_rest_on_the_floor_stands_on_its_weight():
    """Statics: once the drop has died out (spring damping), the ground's normal force is (m1 + m2) g and
    the body no longer moves."""
    params, _, trace = _standing_run()
    assert not trace.failure
    assert np.isclose(np.mean(trace.grf[-1000:]), (params.m1 + params.m2) * params.g, rtol=1e-3)
    assert np.abs(trace.qvel[-1000:, 0]).max() < 1e-3


def test_the_recorded_forces_are_what_mujoco_applied():
    """The forces recorded for a step are MuJoCo's at that step's start: replaying the recorded state through
    mj_forward gives the same actuator and damper forces, and the contact, limit and friction rows add up to
    its whole constraint force."""
    _, model, trace = _standing_run(20_000)  # past touchdown (t = 0.32): the contact row carries force
    data = mujoco.MjData(model)
    i = trace.steps - 1
    data.qpos[:], data.qvel[:], data.ctrl[0] = trace.qpos[i], trace.qvel[i], trace.ctrl[i]
    mujoco.mj_forward(model, data)
    constraint = trace.forces["contact"][i] + trace.forces["limit"][i] + trace.forces["friction"][i]
    assert np.allclose(constraint, data.qfrc_constraint, atol=1e-9)
    assert np.allclose(trace.forces["damper"][i], data.qfrc_damper, atol=1e-12)
    assert np.allclose(trace.forces["actuator"][i], data.qfrc_actuator, atol=1e-12)
