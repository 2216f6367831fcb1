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
    for key in (
        "actuator",
        "cost_fn",
        "transmission",
        "cost",
        "cost_exact",
        "k",
        "n_r",
        "n",
        "period",
        "phase_durations",
        "breakdown",
        "converged",
        "status",
        "starts",
        "solve_s",
        "versions",
    ):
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


def test_a_folder_skips_other_files_and_names_a_broken_solution(coarse_solution, tmp_path):
    """load_dir reads the solutions of a folder and skips the other JSON files beside them (summaries,
    caches), but a solution file that fails its checks stops it with the file named: skipped, the optimum
    would drop out of whatever reads the folder without a word."""
    from mjhop.solution import load_dir

    path = coarse_solution.save(tmp_path)
    (tmp_path / "summary.json").write_text(json.dumps({"hello": 1}))
    (tmp_path / "notes.json").write_text("not json")
    assert list(load_dir(tmp_path)) == [path.stem]
    npz = path.with_suffix(".npz")
    arrays = npz.read_bytes()
    npz.unlink()
    with pytest.raises(SolutionFileError, match=f"{path.stem}.npz: the arrays of this solution are missing"):
        load_dir(tmp_path)
    npz.write_bytes(arrays)
    path.write_text(path.read_text()[:100])
    with pytest.raises(SolutionFileError, match="corrupt JSON"):
        load_dir(tmp_path)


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


def _edited(tmp_path, edit_json=None, edit_arrays=None):
    """A copy of a shipped optimum with its .json and/or .npz edited; returns its path."""
    import shutil

    from tests.conftest import OPTIMA

    name = "knee-sea-el"
    for suffix in (".npz", ".json"):
        shutil.copyfile(OPTIMA / f"{name}{suffix}", tmp_path / f"{name}{suffix}")
    path = tmp_path / f"{name}.json"
    if edit_json:
        meta = json.loads(path.read_text())
        edit_json(meta)
        path.write_text(json.dumps(meta))
    if edit_arrays:
        with np.load(path.with_suffix(".npz")) as z:
            arrays = dict(z)
        edit_arrays(arrays)
        np.savez(path.with_suffix(".npz"), **arrays)
    return path


def _drop_content_hash(meta):
    meta["schema"] = "mjhop.solution/1"  # an older file: checked field by field, without the hash
    del meta["content_sha256"]


@pytest.mark.parametrize(
    ("edit_json", "edit_arrays", "message"),
    [
        (lambda m: m.update(transmission="ballscrew"), None, "transmission = 'ballscrew', but params.transmission"),
        (lambda m: m.update(actuator="pea"), None, "x_0"),
        (lambda m: m.update(k=-5.0), None, "HopperParams.k"),
        (lambda m: m.update(n_r=0.0), None, "HopperParams.n_r"),
        (lambda m: m.update(k="27"), None, "k = '27', expected a finite number"),
        (lambda m: m.update(converged="yes"), None, "converged"),
        (lambda m: m.update(phase_durations=[0.5, -0.1, 0.5]), None, "phase_durations"),
        (lambda m: m.update(period=m["period"] * 1.01), None, "phase_durations sum to"),
        (lambda m: m.update(grid={"intervals": [48, 40], "degree": 3}), None, "grid"),
        (lambda m: m.update(params={**m["params"], "m2": -0.05}), None, "HopperParams.m2"),
        (lambda m: m.update(cost=m["cost"] * 0.5), None, "cost = "),
        (_drop_content_hash, lambda a: a.update(control_t=a["control_t"][::-1].copy()), "control_t is not strictly"),
        (_drop_content_hash, lambda a: a.update(control_t=a["control_t"] * 0.9), "expected 0 to the period"),
        (_drop_content_hash, lambda a: a.update(tau_1=a["tau_1"][:-1]), "tau_1 has shape"),
        (_drop_content_hash, lambda a: a.update(x_1=a["x_1"][:, :3]), "x_1 has shape"),
        (_drop_content_hash, lambda a: a.update(x_0=a["x_0"][0]), "x_0 has shape"),
        (_drop_content_hash, lambda a: a.update(control_T=np.array(["a"] * len(a["control_T"]))), "dtype"),
        (_drop_content_hash, lambda a: a.update(control_T=np.array([])), "control_T has shape"),
        (None, lambda a: a.update(x_1=a["x_1"][::-1].copy()), "content_sha256 does not match"),
        (lambda m: m.update(content_sha256="0" * 64), None, "content_sha256 does not match"),
        (lambda m: m.update(content_sha256=None), None, "content_sha256 does not match"),
        (lambda m: m.pop("content_sha256"), None, "missing keys ['content_sha256']"),
        (lambda m: (_drop_content_hash(m), m.update(status="Done")), None, "status = 'Done' is not a solve status"),
        (lambda m: m["starts"][0].update(status=None), None, "starts[0].status = None is not a solve status"),
    ],
)
def test_a_bad_field_is_named_on_load(tmp_path, edit_json, edit_arrays, message):
    """Every field is checked on load; the one-line error names the file and the field."""
    path = _edited(tmp_path, edit_json, edit_arrays)
    with pytest.raises(SolutionFileError) as info:
        load(path)
    text = str(info.value)
    assert message in text and str(path.with_suffix("")) in text and "\n" not in text, text


def test_an_older_file_without_the_content_hash_still_loads(tmp_path):
    from tests.conftest import OPTIMA

    path = _edited(tmp_path, _drop_content_hash)
    assert load(path).content_sha256() == json.loads((OPTIMA / path.name).read_text())["content_sha256"]


def test_the_content_hash_follows_what_the_solution_is(coarse_solution):
    """Anything that changes the hop changes the hash; how long it took to find it does not."""
    from dataclasses import replace

    base = coarse_solution.content_sha256()
    assert replace(coarse_solution, solve_s=coarse_solution.solve_s + 1).content_sha256() == base
    traj = replace(coarse_solution.trajectory, k=coarse_solution.k * (1 + 1e-12))
    assert replace(coarse_solution, trajectory=traj).content_sha256() != base
    assert replace(coarse_solution, converged=False).content_sha256() != base
