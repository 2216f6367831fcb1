"""The longest stable MuJoCo time step of a design, against MuJoCo's own step."""

import math

import mujoco
import numpy as np
import pytest

from mjhop.model.params import HopperParams, ParameterError
from mjhop.sim import mjcf, steplimits

LIGHT = HopperParams(k=30.0, n_r=1.0, zeta=0.3)  # n = 1: the motor side has the rotor's inertia only


@pytest.mark.parametrize(("share", "stable"), [(0.99, True), (1.01, False)])
def test_the_sea_spring_step_limit_is_where_mujoco_s_step_diverges(share, stable, tmp_path, monkeypatch):
    """Semi-implicit Euler on the flight's damped l - u oscillator (MuJoCo integrates the cross-branch tendon's
    damping explicitly) is stable while omega dt < 2 (sqrt(1 + z^2) - z): a free flight of an SEA geared n = 1
    with its spring stretched stays bounded at 0.99x `spring_step_limit` and blows up at 1.01x."""
    monkeypatch.chdir(tmp_path)  # MuJoCo writes its instability warning to MUJOCO_LOG.TXT here
    limit = steplimits.spring_step_limit("sea", LIGHT)
    model = mjcf.build_model("sea", LIGHT, mjcf.SimOptions(timestep=limit / 2))
    model.opt.timestep = share * limit
    data = mujoco.MjData(model)
    mjcf.set_state(model, data, "sea", np.array([3.0, 1.0, 0.01, 0.0, 0.0, 0.0]))
    peak = 0.0
    for _ in range(3000):
        mujoco.mj_step(model, data)
        peak = max(peak, float(np.abs(data.qvel).max()))
    assert (peak < 1.0) is stable, peak


def test_a_time_step_above_the_limit_is_refused_with_the_limit():
    limit = steplimits.spring_step_limit("sea", LIGHT)
    with pytest.raises(ParameterError, match=f"below {limit:.3g}"):
        steplimits.check_step("sea", LIGHT, 1e-4)
    steplimits.check_step("sea", LIGHT, 1e-4, "rk4")
    steplimits.check_step("sea", LIGHT, 0.9 * limit)
    assert steplimits.spring_step_limit("pea", LIGHT) == math.inf


def test_the_model_builder_refuses_a_step_above_the_limit():
    """Every MuJoCo model of the package comes from `mjcf.build_spec`, so none is built with a time step its SEA
    spring would diverge at; rk4 is not checked, and PEA has no such limit."""
    with pytest.raises(ParameterError, match="SEA spring"):
        mjcf.build_model("sea", LIGHT, mjcf.SimOptions(timestep=1e-4))
    mjcf.build_model("sea", LIGHT, mjcf.SimOptions(timestep=1e-4, integrator="rk4"))
    mjcf.build_model("pea", LIGHT, mjcf.SimOptions(timestep=1e-3))
