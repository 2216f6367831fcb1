"""Rerun recordings: the entity paths and values written are those of the replay (read back from the .rrd)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mjhop.present.viz import log_replay
from mjhop.sim.replay import ReplayOptions, replay
from mjhop.solution import load

OPTIMUM = Path(__file__).resolve().parent.parent / "models" / "optima" / "frictionless-sea-el.json"


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    sol = load(OPTIMUM)
    result = replay(sol, ReplayOptions(hops=2, form="native"))
    path = log_replay(result, sol, tmp_path_factory.mktemp("rrd") / "hop.rrd", max_rows=500)
    import rerun.chunk as rc

    chunks = {}
    for chunk in rc.RrdReader(str(path)).stream().to_chunks():
        chunks.setdefault(chunk.entity_path, []).append(chunk)
    return sol, result, chunks


def _column(chunks, entity, component):
    batches = [c.to_record_batch() for c in chunks[entity]]
    values = np.concatenate(
        [np.asarray(b.column(component).to_pylist(), dtype=float).reshape(len(b), -1) for b in batches]
    )
    times = np.concatenate([b.column("sim_time").to_numpy().astype("int64") / 1e9 for b in batches])
    return times, values


def test_entities_cover_scene_series_energy_and_cost(recorded):
    _, _, chunks = recorded
    expected = {
        "/world/ground",
        "/world/ruler",
        "/world/body",
        "/world/foot",
        "/world/motor",
        "/world/spring",
        "/plots/y/sim",
        "/plots/y/opt",
        "/plots/l/sim",
        "/plots/u/sim",
        "/plots/u/opt",
        "/plots/T_m/sim",
        "/plots/T_m/opt",
        "/plots/omega_m/sim",
        "/plots/grf/sim",
        "/energy/motor",
        "/energy/damping",
        "/energy/contact",
        "/energy/thermal",
        "/cost/mech",
        "/cost/therm",
        "/cost/el",
    }
    assert expected <= set(chunks)
    assert all(c.is_static for c in chunks["/world/ground"])


def test_logged_height_is_the_simulated_height(recorded):
    _, result, chunks = recorded
    t, y = _column(chunks, "/plots/y/sim", "Scalars:scalars")
    assert np.all(np.diff(t) > 0) and len(t) <= 2 * 500 + 2
    np.testing.assert_allclose(y[:, 0], np.interp(t, result.trace.t, result.trace.qpos[:, 0]), atol=1e-6)


def test_logged_cost_ends_at_the_replays_cost(recorded):
    """The cumulative C_el at the end of hop 1 is the replay's C_el of hop 1 (same steps summed)."""
    sol, result, chunks = recorded
    t, c = _column(chunks, "/cost/el", "Scalars:scalars")
    at_hop_end = np.interp(sol.period, t, c[:, 0])
    assert at_hop_end == pytest.approx(result.hops[0].costs["el"], rel=2e-3)
