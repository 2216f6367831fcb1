"""Energy books of MuJoCo runs close, and their terms obey the closed-form laws they stand for."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from mjhop.model.params import HopperParams, transmission
from mjhop.sim import actuation
from mjhop.sim.energy import books, costs
from mjhop.sim.mjcf import SimOptions, set_state
from mjhop.sim.trace import record

KNEE = HopperParams(k=30.0, n_r=20.0, transmission=transmission("knee"))


def _run(actuator, params, form, x0, seconds, torque=lambda t: 0.0, dt=1e-4):
    m = actuation.stable_model(actuator, params, form, SimOptions(timestep=dt))
    d = mujoco.MjData(m)
    set_state(m, d, actuator, np.asarray(x0, dtype=float))
    step = m.opt.timestep
    with actuation.installed(params, form):
        return record(m, d, actuator, int(seconds / step), lambda i, _: torque((i + 0.5) * step))


def _drop_state(actuator, y=1.3, ld=0.0):
    return [y, 1.0, ld, 0.0] if actuator == "pea" else [y, 1.0, 0.0, 0.0, ld, 0.0]


@pytest.mark.parametrize("actuator", ["pea", "sea"])
def test_lossless_flight_conserves_energy(actuator):
    """zeta = 0, no friction, no motor, no contact: kinetic + potential energy is constant, up to the
    integrator's first-order error (halving dt halves it; it stays below omega dt / 2)."""
    p = KNEE.replace(zeta=0.0, transmission=transmission("frictionless"))
    x0 = [2.0, 0.9, 0.0, 0.3] if actuator == "pea" else [2.0, 1.0, 0.0, 0.0, 0.1, 0.0]
    drift = {}
    for dt in (1e-4, 5e-5):
        trace = _run(actuator, p, "callback", x0, 1.0, dt=dt)
        b = books(trace, p.K)
        assert b.damping == b.friction == b.impact == b.positive_work == b.limit_work == 0.0
        energy = trace.energy.sum(axis=1)
        drift[dt] = np.max(np.abs(energy - energy[0])) / abs(energy[0])
    omega_max = math.sqrt(p.k * (1 / p.m2 + 1 / p.j_o))  # above every mode of the flying leg
    assert drift[1e-4] < omega_max * 1e-4 / 2  # semi-implicit Euler: energy error ~ omega dt / 2
    assert 0.35 < drift[5e-5] / drift[1e-4] < 0.65


@pytest.mark.parametrize("actuator", ["pea", "sea"])
@pytest.mark.parametrize("form", ["callback", "native"])
def test_books_close_with_motor_contact_damping_and_friction(actuator, form):
    """Motor work = damping + friction + contact loss + change of stored energy, to 1e-3 of the energy
    dissipated, with an O(dt) error (halving dt halves the residual)."""
    amp = 0.6 * KNEE.T_mmax
    residual = {}
    for dt in (1e-4, 5e-5):
        trace = _run(actuator, KNEE, form, _drop_state(actuator), 1.5, lambda t: amp * math.sin(9.0 * t), dt=dt)
        assert not trace.failure
        b = books(trace, KNEE.K)
        assert min(b.damping, b.friction, b.impact, b.positive_work) > 0
        residual[dt] = b.residual / (b.damping + b.friction + b.impact)
    assert abs(residual[1e-4]) < 1e-3
    if form == "native":  # the callback form runs at its own (smaller) stable step either way
        assert 0.35 < residual[5e-5] / residual[1e-4] < 0.65


@pytest.mark.parametrize("actuator", ["pea", "sea"])
def test_impact_loss_of_a_drop_is_half_meff_v_squared(actuator):
    """Plastic touchdown (MODEL.md section 2): loss = 0.5 m_eff v_foot^2 (spring undamped, motor off)."""
    p = KNEE.replace(zeta=0.0, transmission=transmission("frictionless"))
    trace = _run(actuator, p, "native", _drop_state(actuator, y=1.2), 1.0)
    touch = int(np.flatnonzero(trace.foot_height() <= 0)[0])
    v = trace.foot_velocity()[touch - 1]
    m_eff = p.m2 + p.m1 * p.j_o / (p.m1 + p.j_o) if actuator == "pea" else p.m2
    settled = touch + int(0.02 / trace.timestep)  # the contact's transient is over; stance goes on
    assert books(trace, p.K, touch - 1, settled).impact == pytest.approx(0.5 * m_eff * v**2, rel=1e-2)


def test_damping_loss_is_b_times_spring_rate_squared():
    """The damper's dissipation is int b (d/dt spring length)^2 dt."""
    trace = _run("sea", KNEE, "callback", _drop_state("sea"), 1.0)
    v = trace.mid_velocity()
    rate = v[:, 1] - v[:, 2]
    expected = float(np.sum(KNEE.b * rate**2) * trace.timestep)
    assert books(trace, KNEE.K).damping == pytest.approx(expected, rel=2e-3)


def test_costs_follow_their_definitions():
    """C_therm = int T^2/K; C_el <= C_mech + C_therm, with equality when nothing regenerates."""
    amp = 0.5 * KNEE.T_mmax
    trace = _run("pea", KNEE, "callback", _drop_state("pea"), 1.0, lambda t: amp * math.sin(7.0 * t))
    c = costs(trace, KNEE.K)
    assert c["therm"] == pytest.approx(float(np.sum(trace.ctrl**2) / KNEE.K * trace.timestep), rel=1e-12)
    assert c["el"] <= c["mech"] + c["therm"] + 1e-12
    assert c["el"] >= max(c["mech"], 0.0) - 1e-12 or c["el"] >= 0
