"""The baselines' motor law: a PD whose closed loop on the motor-side inertia has the asked bandwidth, the
affine actuator's ctrl that makes MuJoCo apply PD + feed-forward, and a pump that fights the apex error."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from mjhop.model.params import HopperParams, ParameterError
from mjhop.sim import control
from mjhop.sim.mjcf import SimOptions
from mjhop.solution import load
from tests.conftest import OPTIMA


def test_the_pd_gives_the_asked_bandwidth_and_damping():
    """J x'' + n^2 kd x' + n^2 kp x = 0 has natural frequency w and damping ratio zeta when kp = J w^2 / n^2
    and kd = 2 zeta J w / n^2 (J the motor-side inertia: j_o, plus m2 for a PEA's leg)."""
    params = HopperParams()
    for actuator, inertia in (("sea", params.j_o), ("pea", params.j_o + params.m2)):
        kp, kd = control.TrackingGains(bandwidth=7.0, damping_ratio=0.6).pd(actuator, params)
        w = np.sqrt(params.n**2 * kp / inertia)
        assert np.isclose(w, 7.0) and np.isclose(params.n**2 * kd / (2 * inertia * w), 0.6)
    with pytest.raises(ParameterError):
        control.TrackingGains(bandwidth=-1.0)


def test_the_affine_actuator_applies_feed_forward_plus_pd():
    """With ctrl = composite_ctrl(...), MuJoCo's affine motor force is ff + kp n (q_ref - q) + kd n (qd_ref - qd)
    in T_m units: the actuator's gear is n, its bias -kp n q - kd n qd."""
    sol = load(OPTIMA / "frictionless-sea-el.json")
    params = sol.params
    gains = control.TrackingGains(bandwidth=10.0)
    model = control.batch_model("sea", params, gains, SimOptions(timestep=1e-3))
    data = mujoco.MjData(model)
    kp, kd = gains.pd("sea", params)
    dof = model.jnt_dofadr[model.actuator_trnid[0, 0]]
    data.qpos[dof], data.qvel[dof] = 0.02, -0.3
    ff, q_ref, qd_ref = 0.001, 0.05, 0.1
    data.ctrl[0] = control.composite_ctrl(q_ref, qd_ref, ff, params.n, kp, kd)
    mujoco.mj_forward(model, data)
    expected = ff + kp * params.n * (q_ref - 0.02) + kd * params.n * (qd_ref + 0.3)
    assert np.isclose(data.actuator_force[0], np.clip(expected, -params.T_mmax, params.T_mmax), rtol=1e-9)


def test_the_pump_pushes_against_the_apex_error():
    """A high apex lowers the stance velocity gain, a low one raises it, in proportion to the error."""
    ref = control.reference(load(OPTIMA / "frictionless-pea-mech.json"))
    step = control.pump_step(ref, np.array([ref.apex_height + 0.01, ref.apex_height - 0.02]), 1.0)
    assert step[0] < 0 < step[1] and np.isclose(step[1], -2 * step[0])
