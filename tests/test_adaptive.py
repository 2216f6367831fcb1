"""Identify, then re-plan (`mjhop.studies.adaptive`)."""

from __future__ import annotations

import numpy as np
import pytest

from mjhop.model.params import ParameterError
from mjhop.sim import batch, identify
from mjhop.solution import load
from mjhop.studies import adaptive, floor
from tests.conftest import OPTIMA


def test_a_heavier_hopper_identified_pays_what_it_pays_known():
    """A body 10 % heavier, identified from its first hops and re-planned, is the known hopper once the
    identification is exact: the LQR along its own optimum pays what it pays with the hopper known (within the
    nominal check's 2 %), on target, every hop made."""
    sol = load(OPTIMA / "frictionless-pea-mech.json")
    study = batch.StudyOptions(mode="lqr", hops=5)
    heavier = batch.errors_matrix([{"m1": 0.1}])[0]
    learned = adaptive.identified_hopper(sol, heavier, study)
    known = floor.known_hopper(sol, heavier, study)
    assert learned.converged and learned.hops == 5 and learned.on_target
    assert learned.identification_error < 1e-6
    assert abs(learned.increase - known.increase) < 0.02


def test_the_adaptive_study_runs_the_lqr_only():
    sol = load(OPTIMA / "frictionless-pea-el.json")
    with pytest.raises(ParameterError, match="mode='lqr'"):
        adaptive.identified_hopper(sol, np.zeros(len(batch.PARAMETERS)), batch.StudyOptions(mode="tracking"))


def test_each_draw_of_the_adaptive_study_reads_its_own_sensor_noise():
    """With a sensor, draw i's identification reads the noise of stream i: the same draw twice in one study
    is identified from two readings (two misses; `Sensor.measure` repeats a stream's noise on a rerun)."""
    sol = load(OPTIMA / "frictionless-pea-el.json")
    study = batch.StudyOptions(mode="lqr", hops=2)
    draw = batch.errors_matrix([{"m1": 0.05}])[0]
    sensor = identify.Sensor(position_sd=1e-6, velocity_sd=1e-3)
    first = adaptive.identified_hoppers(sol, np.stack([draw, draw]), study, sensor=sensor)
    assert all(f.converged for f in first)
    assert first[0].identification_error != first[1].identification_error
