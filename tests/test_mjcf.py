"""The MuJoCo model equals the spec's model: mass matrix, spring and gravity forces, plastic touchdown."""

import mujoco
import numpy as np
import pytest

from mjhop.model.params import HopperParams, transmission
from mjhop.sim.mjcf import MOTOR_BODY_MASS, SimOptions, build_model, build_spec, get_state, set_state

P = HopperParams(k=30.0, n_r=100.0, transmission=transmission("knee"))
STATES = {"pea": np.array([1.2, 1.05, 0.0, 0.3]), "sea": np.array([1.2, 1.05, 0.03, 0.0, 0.3, 0.1])}


def _model(actuator, params=P, **opt):
    m = build_model(actuator, params, SimOptions(**opt), friction="none")
    return m, mujoco.MjData(m)


@pytest.mark.parametrize("actuator", ["pea", "sea"])
def test_compiled_mass_matrix_is_the_spec(actuator):
    m, d = _model(actuator)
    set_state(m, d, actuator, STATES[actuator])
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    p = P
    if actuator == "pea":
        expected = [[p.m1 + p.m2, -p.m2], [-p.m2, p.m2 + p.j_o]]
    else:
        expected = [[p.m1 + p.m2, -p.m2, 0], [-p.m2, p.m2, 0], [0, 0, p.j_o]]
    np.testing.assert_allclose(M, expected, atol=MOTOR_BODY_MASS * 1.01)


@pytest.mark.parametrize("actuator", ["pea", "sea"])
def test_spring_damper_and_gravity_forces_are_the_spec(actuator):
    m, d = _model(actuator)
    x = STATES[actuator]
    set_state(m, d, actuator, x)
    p = P
    if actuator == "pea":
        F = p.k * (p.l0 - x[1]) - p.b * x[3]
        np.testing.assert_allclose(d.qfrc_passive, [0, F], rtol=1e-12)
        np.testing.assert_allclose(-d.qfrc_bias, [-(p.m1 + p.m2) * p.g, p.m2 * p.g], rtol=1e-12)
    else:
        F = p.k * (x[2] + p.l0 - x[1]) + p.b * (x[5] - x[4])
        np.testing.assert_allclose(d.qfrc_passive, [0, F, -F], rtol=1e-12)
        np.testing.assert_allclose(-d.qfrc_bias, [-(p.m1 + p.m2) * p.g, p.m2 * p.g, 0], atol=MOTOR_BODY_MASS)
    np.testing.assert_allclose(get_state(d, actuator), x)


@pytest.mark.parametrize("actuator", ["pea", "sea"])
@pytest.mark.parametrize("dt", [1e-4, 5e-4])
def test_drop_touchdown_loss_is_half_meff_v_squared(actuator, dt):
    """Plastic impact: the energy lost at touchdown is 0.5 m_eff v_foot^2 (undamped spring, motor off)."""
    p = P.replace(zeta=0.0)
    m, d = _model(actuator, p, timestep=dt)
    x = STATES[actuator].copy()
    x[1] = p.l0  # spring unloaded: the leg keeps its length in free fall
    if actuator == "sea":
        x[2] = 0.0
    x[len(x) // 2 :] = 0.0
    set_state(m, d, actuator, x)
    energy = lambda: d.energy[0] + d.energy[1]  # noqa: E731
    v_foot = 0.0
    while d.ncon == 0:  # fall until the foot touches
        v_foot = d.qvel[0] - d.qvel[1]
        e_before = energy()
        mujoco.mj_step(m, d)
    for _ in range(int(0.02 / dt)):  # let the contact settle
        mujoco.mj_step(m, d)
    loss = e_before - energy()
    m_eff = p.m2 + p.m1 * p.j_o / (p.m1 + p.j_o) if actuator == "pea" else p.m2
    assert v_foot == pytest.approx(-np.sqrt(2 * p.g * (x[0] - p.l0)), rel=5e-3)
    assert loss == pytest.approx(0.5 * m_eff * v_foot**2, rel=0.01)
    assert abs(d.qvel[0] - d.qvel[1]) < 1e-2 * abs(v_foot)  # foot at rest: no rebound


def test_model_xml_round_trips():
    xml = build_spec("sea", P).to_xml()
    m = mujoco.MjModel.from_xml_string(xml)
    assert m.nq == 3 and m.nu == 1 and m.ntendon == 1
    assert m.tendon_stiffness[0] == pytest.approx(P.k) and m.actuator_gear[0, 0] == pytest.approx(P.n)


def test_bad_options_are_refused():
    with pytest.raises(ValueError, match="timestep"):
        SimOptions(timestep=-1e-4)
    with pytest.raises(ValueError, match="integrator"):
        SimOptions(integrator="verlet")
