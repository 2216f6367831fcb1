"""Open-loop replays of the optima in MuJoCo agree with the optimiser (`mjhop.verify.verdicts.REPLAY`).

The optima come from models/optima (written by tools/make_models.py from a `mjhop reproduce` run). The
default run replays one optimum per transmission and actuator; `pytest -m slow` replays all 18.
"""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from mjhop.sim.mjcf import CONTACT_SOLREF, SimOptions
from mjhop.sim.replay import ReplayOptions, replay
from mjhop.solution import load
from mjhop.verify.integrate import reintegrate
from tests.conftest import OPTIMA

ALL = sorted(p.stem for p in OPTIMA.glob("*.json"))
FAST = [
    "frictionless-pea-el",
    "frictionless-sea-el",
    "ballscrew-pea-mech",
    "ballscrew-sea-therm",
    "knee-pea-mech",
    "knee-sea-therm",
]
SLOW = [pytest.param(n, marks=pytest.mark.slow) for n in ALL if n not in FAST]


def _one_hop_agrees(name: str) -> None:
    sol = load(OPTIMA / f"{name}.json")
    result = replay(sol, ReplayOptions(hops=1, form="callback"))
    assert result.ok, result.failure
    s = result.summary()
    # An unconverged attempt need not be periodic: MuJoCo must then reach the apex that an independent
    # adaptive integration of the same schedule reaches, not the optimiser's target.
    apex = sol.params.apex_height if sol.converged else reintegrate(sol).apex_height
    assert abs(s["apex_height"] - apex) / apex < 5e-3, (s["apex_height"], apex)
    assert abs(s["energy_residual"]) < 1e-3
    # Plastic touchdown: the loss until the foot stops is 0.5 m_eff v^2 of the simulated touchdown speed.
    # The law is for an impulsive impact, so it is checked with a contact 4x shorter than the replay's
    # (time constant 2.5e-4 at a step of 2.5e-5): through the contact's transient the spring keeps pushing
    # on the foot, which adds to the loss in proportion to the contact's duration (knee-sea-therm, k 431:
    # +2.0 % at the default 1e-3, +0.96 % at 5e-4, +0.46 % at 2.5e-4). A PEA with gear friction keeps the
    # Coulomb force on the impacting leg through the transient as well (2 % on knee-pea-mech): left out.
    p = sol.params
    impulsive = sol.problem.actuator == "sea" or p.T_f == 0.0
    short = SimOptions(timestep=2.5e-5, solref=(2.5e-4, CONTACT_SOLREF[1]))
    s_short = replay(sol, ReplayOptions(hops=1, form="callback", sim=short)).summary() if impulsive else s
    v = s_short["touchdown_foot_velocity"]
    if impulsive and abs(v) > 0.05:  # below 0.05, the loss is too small to resolve
        assert s_short["touchdown_loss"] == pytest.approx(
            0.5 * p.m2 * v**2 if sol.problem.actuator == "sea" else 0.5 * (p.m2 + p.m1 * p.j_o / (p.m1 + p.j_o)) * v**2,
            rel=0.02,
        )
    errors = s["hops"][0]["cost_rel_errors"]
    if sol.converged:
        assert max(abs(e) for e in errors.values()) < 0.02, errors
    else:
        # Not an optimum (its discretisation error is not controlled): MuJoCo must still agree with an
        # independent adaptive integration of the same schedule.
        ref = reintegrate(sol).costs_exact
        sim = s["costs_sim"]
        assert all(abs(sim[k] - ref[k]) / ref[k] < 0.01 for k in ref), (sim, ref)


@pytest.mark.parametrize("name", FAST + SLOW)
def test_one_hop_replay_matches_the_optimiser(name):
    _one_hop_agrees(name)


def test_all_eighteen_optima_are_in_models():
    assert len(ALL) == 18


def test_summary_has_the_documented_keys(coarse_solution):
    s = replay(coarse_solution, ReplayOptions(hops=2, form="native")).summary()
    for key in (
        "apex_height",
        "apex_error",
        "period",
        "cost_sim",
        "cost_opt",
        "cost_rel_error",
        "energy_residual",
        "touchdown_foot_velocity",
        "warnings",
        "growth_per_hop",
    ):
        assert key in s
    assert len(s["hops"]) == 2
    assert s["period"] == pytest.approx(coarse_solution.period, rel=1e-2)
    json.dumps(s, allow_nan=False)


def test_replay_is_on_the_clock_and_repeats_the_schedule(coarse_solution):
    """The applied torque at clock time t is T_m(t mod period), hop after hop."""
    result = replay(coarse_solution, ReplayOptions(hops=2))
    trace = result.trace
    t_mid = (np.arange(trace.steps) + 0.5) * trace.timestep
    expected = np.clip(
        coarse_solution.torque(np.mod(t_mid, coarse_solution.period)),
        -coarse_solution.params.T_mmax,
        coarse_solution.params.T_mmax,
    )
    np.testing.assert_allclose(trace.ctrl, expected, rtol=0, atol=1e-15)


def test_a_hopper_without_torque_is_reported_as_failing(coarse_solution):
    """With the motor off the damped hopper cannot reach its apex again: reported, not hidden."""
    traj = coarse_solution.trajectory
    dead = replace(coarse_solution, trajectory=replace(traj, control_T=np.zeros_like(traj.control_T)))
    result = replay(dead, ReplayOptions(hops=3))
    assert not result.ok
    assert "hop" in result.failure
    assert len(result.hops) < 3


def test_a_replay_checks_the_step_it_runs_with_against_the_spring_limit(monkeypatch):
    """The replay refuses (ParameterError, before simulating) a step its design's SEA spring cannot take, judged
    on the step it runs with (`replay_sim`: at most the one asked for): knee-sea-therm's is accepted at its own
    limit (0.017) and refused once the limit is put just under it."""
    from mjhop.model.params import ParameterError
    from mjhop.sim import steplimits
    from mjhop.sim.replay import replay_sim

    sol = load(OPTIMA / "knee-sea-therm.json")
    options = ReplayOptions(sim=SimOptions(timestep=1e-4))
    sim, _ = replay_sim(sol, options)
    assert sim.timestep <= 1e-4
    monkeypatch.setattr(steplimits, "spring_step_limit", lambda actuator, params: 0.99 * sim.timestep)
    with pytest.raises(ParameterError, match="SEA spring"):
        replay(sol, options)
