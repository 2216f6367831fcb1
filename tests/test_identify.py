"""Identification of a built hopper from its recorded motion (`mjhop.sim.identify`)."""

from __future__ import annotations

import numpy as np
import pytest

from mjhop.model.params import ParameterError
from mjhop.sim import batch, identify
from mjhop.solution import load
from tests.conftest import OPTIMA

LQR = batch.StudyOptions(mode="lqr", hops=2)
DRAW = {"k": -0.04, "zeta": 0.07, "m1": 0.03, "m2": -0.05, "j_rot": 0.06, "T_f": -0.08}


def test_a_hoppers_own_errors_replay_its_recorded_chunks():
    """MuJoCo is deterministic: from each recorded chunk start, under the recorded input, the hopper with the
    run's own errors ends where the run went (the residual vanishes to round-off), where the design's
    hopper misses."""
    sol = load(OPTIMA / "knee-sea-el.json")
    errors = batch.errors_matrix([DRAW])[0]
    _, recording = identify.record(sol, errors, LQR)
    chunks = identify._Chunks(sol, recording)
    names = identify.IDENTIFIED
    own = chunks.rms(names, errors[[batch.PARAMETERS.index(n) for n in names]])
    assert own < 1e-8 * chunks.rms(names, np.zeros(len(names)))


def test_two_hops_identify_every_error_of_a_geared_hopper():
    """A hopper with gear friction (knee SEA, n_r = 174) moves all six parameters in two hops: the fit
    returns the errors it was built with."""
    sol = load(OPTIMA / "knee-sea-el.json")
    errors = batch.errors_matrix([DRAW])[0]
    _, recording = identify.record(sol, errors, LQR)
    found = identify.identify(sol, recording)
    assert found.identified == identify.IDENTIFIED
    assert np.max(np.abs(found.errors - errors)) < 1e-6
    assert found.residual_rms < 1e-6 * found.nominal_rms


def test_the_gear_friction_of_a_frictionless_gearbox_is_not_identified():
    """The frictionless transmission has T_f = 0: an error on nothing moves nothing, so T_f is left out (0),
    and the other five are found."""
    sol = load(OPTIMA / "frictionless-pea-el.json")
    errors = batch.errors_matrix([DRAW])[0]
    _, recording = identify.record(sol, errors, LQR)
    found = identify.identify(sol, recording)
    assert "T_f" not in found.identified and found.errors[batch.PARAMETERS.index("T_f")] == 0.0
    fitted = [batch.PARAMETERS.index(n) for n in found.identified]
    assert np.max(np.abs(found.errors[fitted] - errors[fitted])) < 1e-6


def test_a_recording_is_of_one_hopper_under_the_lqr():
    sol = load(OPTIMA / "frictionless-pea-el.json")
    with pytest.raises(ParameterError, match="mode='lqr'"):
        identify.record(sol, np.zeros(len(batch.PARAMETERS)), batch.StudyOptions(mode="tracking"))
    with pytest.raises(ParameterError, match="one row"):
        identify.record(sol, np.zeros((2, len(batch.PARAMETERS))), LQR)


def test_a_sensor_adds_its_own_reproducible_noise_to_the_states_only():
    """The noise is on the states the fit reads, drawn from the sensor's stream: the same stream gives the same
    noise, another stream other noise, of about the standard deviation asked on each of position and
    velocity; the controller's input is left as recorded."""
    sol = load(OPTIMA / "frictionless-pea-el.json")
    _, recording = identify.record(sol, np.zeros(len(batch.PARAMETERS)), batch.StudyOptions(mode="lqr", hops=1))
    sensor = identify.Sensor(position_sd=1e-5, velocity_sd=1e-3)
    read = sensor.measure(recording)
    nq = recording.state.shape[1] // 2
    noise = read.state - recording.state
    assert np.std(noise[:, :nq]) == pytest.approx(1e-5, rel=0.1)
    assert np.std(noise[:, nq:]) == pytest.approx(1e-3, rel=0.1)
    assert np.array_equal(sensor.measure(recording).state, read.state)
    other = identify.Sensor(1e-5, 1e-3, stream=1).measure(recording)
    assert not np.allclose(other.state, read.state)
    assert np.array_equal(read.ctrl, recording.ctrl) and np.array_equal(read.biasprm, recording.biasprm)
    with pytest.raises(ParameterError, match=">= 0"):
        identify.Sensor(position_sd=-1e-5, velocity_sd=0.0)


def test_the_fit_degrades_with_the_sensors_noise():
    """Noise on the velocities the chunks end at is noise on the residual: a quiet sensor (1e-5 l0 / time)
    still finds the errors within 1e-3, a noisy one (1e-2) misses some by more than ten times that."""
    sol = load(OPTIMA / "knee-sea-el.json")
    errors = batch.errors_matrix([DRAW])[0]
    _, recording = identify.record(sol, errors, LQR)
    span = recording.ctrl.shape[1] * LQR.timestep
    misses = []
    for velocity_sd in (1e-5, 1e-2):
        sensor = identify.Sensor(position_sd=velocity_sd * span, velocity_sd=velocity_sd)
        found = identify.identify(sol, sensor.measure(recording))
        misses.append(np.max(np.abs(found.errors - errors)))
    assert misses[0] < 1e-3 and misses[1] > 1e-2
