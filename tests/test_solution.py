"""Solution files: round trip, and clear errors on corrupt or foreign files (never pickle)."""

import json
import zipfile

import numpy as np
import pytest

from mjhop.solution import SolutionFileError, load


def test_save_load_round_trip(coarse_solution, tmp_path):
    path = coarse_solution.save(tmp_path)
    assert path.name == "frictionless-pea-el.json" and path.with_suffix(".npz").exists()
    back = load(path)
    assert back.cost == coarse_solution.cost and back.k == coarse_solution.k
    assert back.problem == coarse_solution.problem and back.breakdown == coarse_solution.breakdown
    for a, b in zip(back.trajectory.phases, coarse_solution.trajectory.phases, strict=True):
        np.testing.assert_array_equal(a.x, b.x)
    meta = json.loads(path.read_text())
    for key in ("actuator", "cost_fn", "transmission", "cost", "cost_exact", "k", "n_r", "n", "period",
                "phase_durations", "breakdown", "converged", "status", "starts", "solve_s", "versions"):  # fmt: skip
        assert key in meta
    assert {"label", "status", "cost", "iterations", "wall_s"} <= set(meta["starts"][0])
    assert back.max_violation == coarse_solution.max_violation and back.feasible
    assert back.trajectory.label == coarse_solution.trajectory.label != ""
    with np.load(path.with_suffix(".npz"), allow_pickle=False) as z:
        assert {"t", "x", "T_m", "phase_bounds"} <= set(z.files)


def test_no_temporary_files_left(coarse_solution, tmp_path):
    coarse_solution.save(tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["frictionless-pea-el.json", "frictionless-pea-el.npz"]


def test_saved_files_are_as_readable_as_a_plain_write(coarse_solution, tmp_path):
    """Atomic writes go through a 0600 temporary file; the result must get the usual umask mode."""
    import os

    plain = tmp_path / "plain.txt"
    plain.write_text("x")
    path = coarse_solution.save(tmp_path)
    for f in (path, path.with_suffix(".npz")):
        assert os.stat(f).st_mode & 0o777 == os.stat(plain).st_mode & 0o777


def test_corrupt_json(coarse_solution, tmp_path):
    path = coarse_solution.save(tmp_path)
    path.write_text(path.read_text()[:100])
    with pytest.raises(SolutionFileError, match="corrupt JSON"):
        load(path)


def test_foreign_json(tmp_path):
    (tmp_path / "x.json").write_text(json.dumps({"hello": 1}))
    with pytest.raises(SolutionFileError, match="not an mjhop solution"):
        load(tmp_path / "x.json")


def test_missing_file(tmp_path):
    with pytest.raises(SolutionFileError, match="no such solution file"):
        load(tmp_path / "nothing.json")


def test_corrupt_npz(coarse_solution, tmp_path):
    path = coarse_solution.save(tmp_path)
    npz = path.with_suffix(".npz")
    npz.write_bytes(npz.read_bytes()[:200])
    with pytest.raises(SolutionFileError, match="corrupt array file"):
        load(path)


def test_npz_with_object_array_is_refused(coarse_solution, tmp_path):
    path = coarse_solution.save(tmp_path)
    npz = path.with_suffix(".npz")
    with np.load(npz) as z:
        arrays = dict(z)
    arrays["x_0"] = np.array([{"evil": 1}], dtype=object)
    np.savez(npz, **arrays)
    assert zipfile.is_zipfile(npz)
    with pytest.raises(SolutionFileError):
        load(path)


def test_inconsistent_shapes(coarse_solution, tmp_path):
    path = coarse_solution.save(tmp_path)
    npz = path.with_suffix(".npz")
    with np.load(npz) as z:
        arrays = dict(z)
    arrays["x_1"] = arrays["x_1"][:-2]
    np.savez(npz, **arrays)
    with pytest.raises(SolutionFileError, match="inconsistent"):
        load(path)


def test_a_file_without_max_violation_loads_as_not_known_feasible(coarse_solution, tmp_path):
    """Files written before the field existed still load; feasibility is then unknown, so not claimed."""
    path = coarse_solution.save(tmp_path)
    meta = json.loads(path.read_text())
    del meta["max_violation"]
    path.write_text(json.dumps(meta))
    back = load(path)
    assert np.isnan(back.max_violation) and not back.feasible
