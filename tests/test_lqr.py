"""The periodic hybrid LQR: its design on the optimiser's model, and the law in MuJoCo."""

from __future__ import annotations

import numpy as np
import pytest

from mjhop.sim import batch, lqr
from mjhop.solution import load
from mjhop.studies import robustness as rb
from tests.conftest import OPTIMA


@pytest.mark.parametrize("name", ["frictionless-pea-el", "knee-sea-el"])
def test_the_design_stabilises_its_own_linear_model(name):
    """Along the optimum, with the re-indexed jumps, the closed-loop linear apex-to-apex map contracts: every
    multiplier well inside the unit circle (the open loop's largest: 0.73 and 1.29), at soft and stiff
    weights alike."""
    from mjhop.studies.stability import variational_map

    sol = load(OPTIMA / f"{name}.json")
    open_loop = variational_map(sol).largest
    for scale in (0.1, 10.0):
        design = lqr.design(sol, lqr.Weights(scale=scale))
        assert design.largest_multiplier < min(0.5, open_loop)
    for table in design.phases:
        assert np.all(np.isfinite(table.K)) and table.K.shape == table.x.shape


def test_the_state_weight_leaves_the_flow_unweighted_but_for_the_pea_legs_factor():
    """Q f = 0 for the flow direction f at the full leg weight (the gains do not fight timing); a PEA flight
    phase's leg rows and columns (l, ld) are then scaled by pea_leg_flight, the body's left as they are; the
    SEA's and the stance phases' weights do not depend on it."""
    from mjhop.model.params import ParameterError

    rng = np.random.default_rng(0)
    full, light = lqr.Weights(pea_leg_flight=1.0), lqr.Weights(pea_leg_flight=0.3)
    for actuator, phase, n in (("pea", "flight", 4), ("pea", "stance", 2), ("sea", "flight", 6), ("sea", "stance", 4)):
        f = rng.normal(size=n)
        q_full, q_light = (lqr._state_weight(actuator, phase, f, w) for w in (full, light))
        np.testing.assert_allclose(q_full @ f, 0.0, atol=1e-9 * np.abs(q_full).max())
        if actuator == "pea" and phase == "flight":
            d = np.sqrt([1.0, 0.3, 1.0, 0.3])  # (y, l, yd, ld)
            np.testing.assert_allclose(q_light, d[:, None] * q_full * d[None, :])
            assert np.linalg.norm(q_light @ f) > 0  # part of the scaled weight lies on the flow
        else:
            np.testing.assert_array_equal(q_light, q_full)
    with pytest.raises(ParameterError, match="pea_leg_flight"):
        lqr.Weights(pea_leg_flight=-0.3)


def test_the_jump_at_touchdown_absorbs_a_timing_error():
    """A deviation along the flow just before touchdown is only a timing error: the re-indexed reference
    restarts at the actual touchdown, so the deviation after the jump is zero (J f- = 0)."""
    from mjhop.model.dynamics import HybridModel, dense, linearisation, param_vector

    sol = load(OPTIMA / "frictionless-sea-el.json")
    model, fns = HybridModel("sea"), linearisation("sea")
    pv = param_vector(sol.params, sol.alpha)
    events = sol.phase_bounds()
    grids = [np.linspace(events[p], events[p + 1], 20) for p in range(3)]
    refs = [lqr._reference(sol, p, grids[p]) for p in range(3)]
    J_td = lqr._jumps(sol, refs, grids, fns, pv, model)[0]
    f = dense(fns["flight"](refs[0][-1], sol.torque(events[1]), pv)[0])[0][:, 0]
    assert np.abs(J_td @ f).max() < 1e-9 * np.abs(J_td).max() * np.abs(f).max()


@pytest.mark.parametrize("name", ["frictionless-pea-el", "frictionless-sea-el"])
def test_nominal_lqr_holds_the_optimum_in_mujoco(name):
    """No parameter error: 30 hops, every apex of hops 3-30 within 0.5 % of 1.3, the mean per-hop cost at most
    1.02x the optimiser's (dt 1e-3, native gear friction; the soft floor gives back some of the touchdown
    loss, so a tracked hop may cost a little less)."""
    sol = load(OPTIMA / f"{name}.json")
    runs = rb.simulate(sol, rb.errors_matrix([{}]), rb.StudyOptions(mode="lqr", hops=30))
    c = ("mech", "therm", "el").index(sol.problem.cost_fn)
    assert runs.hops[0] == 30
    assert np.max(np.abs(runs.apex[0, 2:] - 1.3)) / 1.3 < 5e-3
    assert 0.95 < np.mean(runs.costs[0, :, c]) / sol.costs_exact[sol.problem.cost_fn] <= 1.02


def test_a_stance_past_its_end_above_the_liftoff_height_runs_on_the_flight_up_law():
    """The stance clock runs on past the stance reference's end; there, with the body at or above its lift-off
    height, the law is the flight-up law at that time (the stance is over but for the soft floor's late
    word); below it, still rising, the stance law held at its end state."""
    sol = load(OPTIMA / "ballscrew-pea-mech.json")
    law = lqr.BatchLaw(lqr.design(sol), sol)
    ev = law.events
    tau = law.clock(np.array([1]), np.array([[0.3, 0.31]]) + ev[2] - ev[1], np.zeros(1), np.zeros((1, 4)))
    assert tau[0, 0] > ev[2] and tau[0, 1] > tau[0, 0]
    lift_off = law.X[1][-1]
    step = np.array([0.01, 0.01, 0.0, 0.0])
    above, below = lift_off + step, lift_off - step
    c0 = np.zeros(1)

    def ctrl(phase, x, at=tau):
        return law.control(np.array([phase]), at, x[None], c0)[0]

    assert np.array_equal(ctrl(1, above), ctrl(2, above))
    assert np.array_equal(ctrl(1, below), ctrl(1, below, np.full_like(tau, ev[2])))
    assert not np.allclose(ctrl(1, below), ctrl(2, below))


def test_the_nominal_hop_is_not_held_on_the_floor_past_lift_off():
    """ballscrew-pea-mech, whose soft-floor lift-off comes late: with the stance law held at its end state
    there, the nominal hop cost 1.62x the optimiser's at dt 5e-4 (the leg pushed against the floor); with the
    flight-up law past the stance's end, 30 hops at the nominal check's step cost at most 1.02x, every apex of
    hops 3-30 within 0.5 % of 1.3."""
    sol = load(OPTIMA / "ballscrew-pea-mech.json")
    run = rb.nominal(sol, rb.StudyOptions(mode="lqr", hops=30, timestep=rb.NOMINAL_TIMESTEP))
    assert run["hops"] == 30 and run["apex_error_max"] < 5e-3
    assert 0.95 < run["cost_ratio"] <= 1.02
    assert run["timestep"] == rb.NOMINAL_TIMESTEP


def test_the_correction_is_bounded_and_does_not_wind_up():
    """The per-hop correction moves against the apex error (up after a low apex, down after a high one),
    stays within MAX_CORRECTION, and does not grow in a direction while the stance torque sits at its limit
    that way (raising: pushing along the motor's motion; lowering: braking), but grows the other way."""
    sol = load(OPTIMA / "frictionless-sea-el.json")
    law = lqr.BatchLaw(lqr.design(sol), sol, apex_gain=1.0)
    low, high = np.array([1.2, 1.2]), np.array([1.4, 1.4])
    free = np.zeros((2, 2), bool)
    up = law.correction_step(low, np.zeros(2), free)
    down = law.correction_step(high, np.zeros(2), free)
    assert np.all(up > 0) and np.all(down < 0)
    assert np.all(np.abs(up) <= lqr.MAX_CORRECTION) and np.all(np.abs(down) <= lqr.MAX_CORRECTION)
    pushing = np.array([[True, False], [False, False]])
    held = law.correction_step(low, up, pushing)
    assert held[0] == up[0] and held[1] >= up[1]
    lowered = law.correction_step(high, np.zeros(2), pushing)
    np.testing.assert_array_equal(lowered, down)
    braking = np.array([[False, True], [False, False]])
    assert law.correction_step(high, down, braking)[0] == down[0]


def test_a_direction_the_torque_limit_closes_is_not_used():
    """knee-sea-el's stance feed-forward sits at T_mmax wherever more torque along the motor's motion would
    raise the hop: raising it is out of the correction's reach (rise x MAX_CORRECTION < REACH), lowering is
    not, so a low apex leaves c at 0 and a high one lowers it."""
    sol = load(OPTIMA / "knee-sea-el.json")
    design = lqr.design(sol)
    assert design.raise_.rise * lqr.MAX_CORRECTION < lqr.REACH <= design.lower.rise * lqr.MAX_CORRECTION
    law = lqr.BatchLaw(design, sol, apex_gain=1.0)
    c = law.correction_step(np.array([1.2, 1.4]), np.zeros(2), np.zeros((2, 2), bool))
    assert c[0] == 0.0 and c[1] < 0


def test_mujoco_carries_the_correction_out_as_the_design_model_predicts():
    """The correction moves the reference by the state its torque produces in the design model, so the LQR
    carries it out instead of cancelling it: the apex rise per unit c that MuJoCo measures (one nominal hop
    at c = +-PROBE, `batch.lqr_law`) is the design model's open-loop rise within 20 %, in both
    directions (a correction that the LQR fought would rise by a few per cent of it)."""
    sol = load(OPTIMA / "ballscrew-sea-therm.json")
    design = lqr.design(sol)
    law = batch.lqr_law(sol, rb.StudyOptions(mode="lqr"))
    for measured, predicted in zip(law.rise, (design.raise_.rise, design.lower.rise), strict=True):
        assert predicted > 0.05 and abs(measured / predicted - 1) < 0.2


def test_a_study_designs_the_law_once_per_optimum_weight_and_step():
    """The batch law depends on the optimum, the weights, the time step and the update period only: asked
    again with the same four (another chunk, another hop count) it is the same law; another weight or update
    period gets its own (the rise it measures is the plant's under that period)."""
    from dataclasses import replace

    sol = load(OPTIMA / "frictionless-sea-el.json")
    opts = rb.StudyOptions(mode="lqr", hops=3, threads=1)
    law = batch.lqr_law(sol, opts)
    assert batch.lqr_law(sol, replace(opts, hops=20, chunk_runs=7)) is law
    stiffer = batch.lqr_law(sol, replace(opts, weights=lqr.Weights(scale=1.0)))
    assert stiffer is not law and not np.allclose(stiffer.K[1], law.K[1])
    assert batch.lqr_law(sol, replace(opts, control_steps=2)) is not law


@pytest.mark.parametrize("name", ["frictionless-pea-therm", "ballscrew-pea-therm", "knee-pea-mech"])
def test_the_touchdown_loses_the_foot_speeds_kinetic_energy_in_its_effective_mass(name):
    """Inelastic touchdown (law of the plastic impact): the foot stops, and the loss is 1/2 m_eff v_foot^2 with
    m_eff = 1 / (J M^-1 J^T) the foot's effective mass (J = d(y - l)/d(y, l), M the PEA's flight mass matrix
    [[m1 + m2, -m2], [-m2, m2 + j_o]], the rotor on the leg). So the foot speed `touchdown_foot_speed`
    reports is the one the optimiser's impact loss was paid on, down to a grazing touchdown's
    (frictionless-pea-therm: 0.3 % of the body's speed)."""
    sol = load(OPTIMA / f"{name}.json")
    p = sol.params
    yd = sol.trajectory.phases[0].x[-1, 2]
    v_foot = lqr.touchdown_foot_speed(sol) * abs(yd)
    M = np.array([[p.m1 + p.m2, -p.m2], [-p.m2, p.m2 + p.j_o]])
    J = np.array([1.0, -1.0])
    m_eff = 1.0 / (J @ np.linalg.solve(M, J))
    assert sol.breakdown.impact == pytest.approx(0.5 * m_eff * v_foot**2, rel=1e-6)


def test_the_per_hop_correction_is_off_where_the_touchdown_grazes():
    """The law's default apex gain: off on an optimum whose foot lands at under GRAZING of the body's speed
    (frictionless-pea-therm, 0.3 %), on elsewhere (frictionless-pea-mech, 43 %)."""
    grazing = load(OPTIMA / "frictionless-pea-therm.json")
    landing = load(OPTIMA / "frictionless-pea-mech.json")
    assert lqr.touchdown_foot_speed(grazing) < lqr.GRAZING <= lqr.touchdown_foot_speed(landing)
    assert lqr.BatchLaw(lqr.design(grazing), grazing).apex_gain == 0.0
    assert lqr.BatchLaw(lqr.design(landing), landing).apex_gain == lqr.DEFAULT_APEX_GAIN["pea"] > 0
