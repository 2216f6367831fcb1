"""Sweeps: continuation along n_l on a coarse grid, resumable, and the crossover search."""

from __future__ import annotations

import math

import pytest

from mjhop import sweep
from tests.conftest import COARSE


def test_points_and_parameters():
    pts = sweep.log_points(1.0, 1000.0, 4)
    assert pts[0] == pytest.approx(1.0) and pts[-1] == pytest.approx(1000.0)
    assert pts[1] / pts[0] == pytest.approx(10.0)
    assert sweep.params_at("n_l", 20.0).transmission.n_l == 20.0
    assert sweep.params_at("n_l", 20.0).transmission.friction
    assert sweep.params_at("apex", 1.4).apex_height == 1.4
    with pytest.raises(ValueError, match="sweep quantity"):
        sweep.SweepOptions("height", (1.0, 2.0))
    with pytest.raises(ValueError, match="0 < from < to"):
        sweep.log_points(10.0, 1.0, 5)


def test_coarse_sweep_resumes_and_reports_the_crossover(tmp_path):
    """Two points of C_therm along n_l, coarse; a second run loads every optimum instead of solving."""
    opts = sweep.SweepOptions("n_l", (150.0, 250.0), cost_fns=("therm",), solver=COARSE, recheck_every=1)
    points = sweep.run(tmp_path, opts)
    assert [p.value for p in points] == [150.0, 250.0]
    assert all(set(p.solutions) == {"pea-therm", "sea-therm"} for p in points)
    files = sorted(tmp_path.rglob("*.json"))
    stamps = [f.stat().st_mtime_ns for f in files]
    again = sweep.run(tmp_path, opts)
    assert [f.stat().st_mtime_ns for f in files] == stamps
    assert [p.cost("pea", "therm") for p in again] == [p.cost("pea", "therm") for p in points]
    (cross,) = sweep.crossovers(tmp_path, opts, points, max_bisections=0)
    pea, sea = points[0].cost("pea", "therm"), points[0].cost("sea", "therm")
    if cross.value is None:
        assert "no sign change" in cross.note
    else:
        assert 150.0 <= cross.value <= 250.0
    assert math.isfinite(pea) and math.isfinite(sea)
