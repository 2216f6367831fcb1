"""The motor and gear in MuJoCo reproduce T_o = n_l (n_r T_m - s(omega_m) T_f) (MODEL.md section 3)."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from mjhop.model.dynamics import PAPER_ALPHA
from mjhop.model.params import HopperParams, transmission
from mjhop.sim import actuation
from mjhop.sim.mjcf import SimOptions

P = HopperParams(k=30.0, n_r=20.0, transmission=transmission("knee"))


def _output_force(actuator: str, form: str, ld: float, torque: float) -> float:
    """Joint force of the motor and gear on the motor joint, in flight, at motor-joint speed ld."""
    m = actuation.stable_model(actuator, P, form, SimOptions(timestep=1e-5))
    d = mujoco.MjData(m)
    d.qpos[0] = 2.0  # high in the air: no contact
    dof = 1 if actuator == "pea" else 2
    d.qvel[dof] = ld
    d.ctrl[0] = torque
    with actuation.installed(P, form):
        mujoco.mj_forward(m, d)
    friction = sum(
        d.efc_force[r] * d.efc_J[r * m.nv + dof]
        for r in range(d.nefc)
        if d.efc_type[r] == mujoco.mjtConstraint.mjCNSTR_FRICTION_DOF
    )
    return float(d.qfrc_actuator[dof] + friction)


@pytest.mark.parametrize("actuator", ["pea", "sea"])
@pytest.mark.parametrize("ld", [-0.3, -1e-4, 0.0, 2e-4, 0.5])
def test_callback_force_is_the_smoothed_gear_model(actuator, ld):
    torque = 0.4 * P.T_mmax
    omega = P.n * ld
    expected = P.transmission.n_l * (P.n_r * torque - math.tanh(PAPER_ALPHA * omega / 2) * P.T_f)
    assert _output_force(actuator, "callback", ld, torque) == pytest.approx(expected, rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("actuator", ["pea", "sea"])
def test_native_friction_saturates_at_coulomb_force_when_sliding(actuator):
    """Sliding at any speed, MuJoCo's frictionloss opposes the motion with n_l T_f."""
    torque = 0.2 * P.T_mmax
    for ld in (-0.5, 0.5):
        force = _output_force(actuator, "native", ld, torque)
        assert force == pytest.approx(P.n * torque - np.sign(ld) * P.friction_force, rel=1e-3)


def test_callback_is_removed_after_the_block_even_on_error():
    with pytest.raises(RuntimeError, match="boom"), actuation.installed(P, "callback"):
        assert mujoco.get_mjcb_act_bias() is not None
        raise RuntimeError("boom")
    assert mujoco.get_mjcb_act_bias() is None


def test_nested_callbacks_are_refused():
    outer = actuation.installed(P, "callback")
    inner = actuation.installed(P, "callback")
    with outer, pytest.raises(actuation.CallbackInstalledError), inner:
        pass
    assert mujoco.get_mjcb_act_bias() is None


def test_no_callback_without_friction_or_in_native_form():
    frictionless = P.replace(transmission=transmission("frictionless"))
    for params, form in ((frictionless, "callback"), (P, "native")):
        with actuation.installed(params, form):
            assert mujoco.get_mjcb_act_bias() is None


def test_friction_time_constant_is_independent_of_n():
    """j_o / (n_l T_f alpha n / 2) = 2 j_rot eps / (T_mmax (1 - eps) alpha)."""
    for n_r in (2.0, 20.0, 400.0):
        p = P.replace(n_r=n_r)
        eps = p.eps_max
        closed_form = 2 * p.j_rot * eps / (p.T_mmax * (1 - eps) * PAPER_ALPHA)
        assert actuation.friction_time_constant(p) == pytest.approx(closed_form, rel=1e-12)
    assert actuation.stable_timestep(P, "native", 1e-4) == 1e-4
    assert actuation.stable_timestep(P, "callback", 1e-4) == pytest.approx(0.2 * actuation.friction_time_constant(P))


def test_unknown_form_is_refused():
    with pytest.raises(ValueError, match="actuation"):
        actuation.stable_model("pea", P, "magic")
