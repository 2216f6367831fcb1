"""Physical laws of the hybrid model, each named."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from mjhop.model.costs import softplus
from mjhop.model.dynamics import HybridModel, param_vector, smooth_max0, smooth_sign
from mjhop.model.params import HopperParams, transmission

KNEE = HopperParams(k=30.0, n_r=120.0, transmission=transmission("knee"))


def num(fn, *args):
    return HybridModel.numeric(fn, *args)


def test_mass_matrices_are_the_spec():
    p = KNEE
    pea = num(HybridModel("pea").mass_matrix, param_vector(p))
    sea = num(HybridModel("sea").mass_matrix, param_vector(p))
    np.testing.assert_allclose(pea, [[p.m1 + p.m2, -p.m2], [-p.m2, p.m2 + p.j_o]], rtol=1e-14)
    np.testing.assert_allclose(sea, [[p.m1 + p.m2, -p.m2, 0], [-p.m2, p.m2, 0], [0, 0, p.j_o]], rtol=1e-14)


@pytest.mark.parametrize("actuator", ["pea", "sea"])
def test_impact_loss_is_half_meff_vfoot_squared(actuator):
    """Perfectly inelastic touchdown: loss = 0.5 m_eff v_foot^2, foot at rest afterwards."""
    p = KNEE
    m = HybridModel(actuator)
    x = np.array([1.0, 1.0, -0.7, 0.2]) if actuator == "pea" else np.array([1.0, 1.0, 0.03, -0.7, 0.2, 0.4])
    v_foot = float(num(m.foot_velocity, x))
    x_st, loss = num(m.touchdown, x, param_vector(p))
    m_eff = p.m2 + p.m1 * p.j_o / (p.m1 + p.j_o) if actuator == "pea" else p.m2
    assert loss == pytest.approx(0.5 * m_eff * v_foot**2, rel=1e-12)
    x_flight = num(m.liftoff, x_st)
    assert float(num(m.foot_velocity, x_flight)) == pytest.approx(0.0, abs=1e-14)
    if actuator == "sea":  # the spring transmits no impulse: body and motor keep their speeds
        assert x_st[2] == pytest.approx(x[3]) and x_st[3] == pytest.approx(x[5])


@pytest.mark.parametrize("actuator", ["pea", "sea"])
def test_ground_force_vanishes_at_liftoff_acceleration(actuator):
    """lambda = m1 ydd + (m1 + m2) g: zero exactly when the body falls at g (m1+m2)/m1."""
    p = KNEE
    m = HybridModel(actuator)
    pv = param_vector(p)
    x = np.array([1.02, 0.3]) if actuator == "pea" else np.array([1.02, 0.01, 0.3, 0.2])
    xd = num(m.stance_rhs, x, 0.004, pv)
    lam = float(num(m.grf, x, 0.004, pv))
    ydd = xd[1] if actuator == "pea" else xd[2]
    assert lam == pytest.approx(p.m1 * ydd + (p.m1 + p.m2) * p.g, rel=1e-12)


def _energy_drift(actuator, phase, x0, t_end):
    p = HopperParams(k=40.0, n_r=60.0, zeta=0.0)  # undamped, frictionless, motor off
    m = HybridModel(actuator)
    pv = param_vector(p)
    rhs = m.flight_rhs if phase == "flight" else m.stance_rhs
    energy = m.energy_flight if phase == "flight" else m.energy_stance
    sol = solve_ivp(lambda t, x: num(rhs, x, 0.0, pv), (0, t_end), x0, method="DOP853", rtol=1e-11, atol=1e-12)
    E = np.array([float(num(energy, x, pv)) for x in sol.y.T])
    return np.max(np.abs(E - E[0])) / abs(E[0])


@pytest.mark.parametrize("actuator", ["pea", "sea"])
def test_passive_undamped_hop_conserves_energy(actuator):
    """With zeta = 0, T_m = 0 and no friction, flight and stance conserve kinetic + potential energy."""
    xf = np.array([1.3, 1.05, 0.0, 0.5]) if actuator == "pea" else np.array([1.3, 1.05, 0.02, 0.0, 0.5, 0.3])
    xs = np.array([1.0, -0.7]) if actuator == "pea" else np.array([1.0, 0.02, -0.7, 0.1])
    assert _energy_drift(actuator, "flight", xf, 0.6) < 1e-9
    assert _energy_drift(actuator, "stance", xs, 0.3) < 1e-9


def test_flying_pea_leg_oscillates_at_its_natural_frequency():
    """Flight, PEA: the leg is a spring on the reduced mass mu = m1 m2/(m1+m2) plus j_o, so it swings at
    sqrt(k/(mu + j_o)); the paper's eq. 2, sqrt(k/(m2 + j_o)), is its m1 >> m2 limit (here within 2 %)."""
    p = HopperParams(k=25.0, n_r=100.0, zeta=0.0)
    m = HybridModel("pea")
    pv = param_vector(p)
    x0 = np.array([1.3, 1.05, 0.0, 0.0])
    t = np.linspace(0, 3.0, 6001)
    sol = solve_ivp(lambda _, x: num(m.flight_rhs, x, 0.0, pv), (0, 3.0), x0, t_eval=t, rtol=1e-11, atol=1e-12)
    dev = sol.y[1] - p.l0
    crossings = t[1:][np.diff(np.sign(dev)) != 0]
    measured = np.pi / np.mean(np.diff(crossings))
    mu = p.m1 * p.m2 / (p.m1 + p.m2)
    assert measured == pytest.approx(np.sqrt(p.k / (mu + p.j_o)), rel=1e-3)
    assert measured == pytest.approx(np.sqrt(p.k / (p.m2 + p.j_o)), rel=0.02)


def test_smoothing_converges_to_max_and_sign():
    x = np.linspace(-1, 1, 201)
    errs = [np.max(np.abs(softplus(x, s) - np.maximum(x, 0))) for s in (1e-1, 1e-2, 1e-3)]
    assert errs[0] > errs[1] > errs[2] and errs[2] <= 1e-3 * np.log(2) + 1e-15
    w = np.array([-1.0, -0.1, 0.1, 1.0])
    assert np.allclose(np.asarray(smooth_sign(w, 1e4)).ravel(), np.sign(w))
    assert float(smooth_max0(50.0, 1e-3)) == pytest.approx(50.0)  # no overflow far from the kink
    assert float(smooth_sign(1e3, 100.0)) == pytest.approx(1.0)


def test_paper_sign_form_equals_tanh_form():
    w = np.linspace(-0.1, 0.1, 51)
    paper = 2 / (1 + np.exp(-100 * w)) - 1
    np.testing.assert_allclose(np.asarray(smooth_sign(w, 100.0)).ravel(), paper, atol=1e-12)
