"""The installed `mjhop` command's verdicts and error path, run as a user runs it: in a subprocess.

Exit codes: 0 only when every check passed, 1 when a check failed, 2 for a user error (one line, no
traceback). Files given to a command are never changed by it.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mjhop.solution import Status, load
from tests.conftest import OPTIMA

MJHOP = Path(sys.executable).with_name("mjhop")
CHEAP = "frictionless-pea-therm"  # the quickest optimum to re-integrate and replay


def run(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    if not MJHOP.exists():
        pytest.skip(f"the console script is not installed beside {sys.executable}")
    return subprocess.run([str(MJHOP), *args], capture_output=True, text=True, timeout=timeout)


def one_line_error(res: subprocess.CompletedProcess) -> bool:
    lines = res.stderr.strip().splitlines()
    return (
        res.returncode == 2
        and len(lines) == 1
        and lines[0].startswith("mjhop: error: ")
        and ("Traceback" not in res.stderr + res.stdout)
    )


def digest(folder: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir()) if p.is_file()}


def copy_optimum(name: str, folder: Path) -> Path:
    for suffix in (".npz", ".json"):
        shutil.copyfile(OPTIMA / f"{name}{suffix}", folder / f"{name}{suffix}")
    return folder / f"{name}.json"


def perturbed(name: str, folder: Path, scale: float = 1.1) -> Path:
    """A copy of an optimum with its torque scaled: a well-formed solution that is no longer an optimum."""
    sol = load(OPTIMA / f"{name}.json")
    traj = replace(sol.trajectory, control_T=sol.trajectory.control_T * scale)
    return replace(sol, trajectory=traj).save(folder)


def test_every_shipped_optimum_passes_check_and_validate():
    """The 18 optima of models/optima meet both requirements (re-integration, one MuJoCo hop): exit 0."""
    files = sorted(str(p) for p in OPTIMA.glob("*.json"))
    assert len(files) == 18
    before = digest(OPTIMA)
    for command in ("check", "validate"):
        res = run(command, *files, "--json")
        assert res.returncode == 0, res.stdout + res.stderr
        records = [json.loads(line) for line in res.stdout.splitlines()]
        assert len(records) == 18 and all(r["passes"] and r["converged"] for r in records)
        assert all(set(r["bounds"]) >= {"apex", "cost"} for r in records)
    assert digest(OPTIMA) == before


@pytest.mark.parametrize("command", ["check", "validate"])
def test_a_perturbed_optimum_fails_with_exit_1(command, tmp_path):
    """T_m scaled by 1.1: the hop misses the apex and the cost; the verdict says so and the exit code is 1."""
    path = perturbed(CHEAP, tmp_path)
    res = run(command, str(path), "--json")
    assert res.returncode == 1, res.stdout + res.stderr
    record = json.loads(res.stdout)
    assert record["passes"] is False and record["misses"] and "Traceback" not in res.stderr
    text = run(command, str(path))
    assert text.returncode == 1 and "FAIL" in text.stdout


def test_an_unconverged_solution_never_passes(tmp_path):
    """The numbers of a shipped optimum, marked unconverged: every output says so, and it does not pass."""
    sol = load(OPTIMA / f"{CHEAP}.json")
    path = replace(sol, converged=False, status=Status.MAX_CPU_TIME).save(tmp_path)
    for command in ("check", "validate"):
        res = run(command, str(path))
        assert res.returncode == 1 and "NOT CONVERGED" in res.stdout and "not an optimum" in res.stdout


def test_compare_passes_the_reference_against_itself_and_fails_a_dearer_or_missing_optimum(tmp_path):
    """`mjhop compare`: models/optima against itself exits 0 (every difference 0); a study whose optimum of one
    problem is 1 % dearer than the reference's, or that lacks a problem, exits 1 and names it. Where the two
    differ it re-integrates both: the dearer one here is the reference's trajectory with its recorded cost
    raised, so re-integrated the two cost the same."""
    same = run("compare", str(OPTIMA), str(OPTIMA))
    assert same.returncode == 0 and "18 equal to 1e-6" in same.stdout, same.stdout + same.stderr
    ref = tmp_path / "ref"
    study = tmp_path / "study"
    ref.mkdir()
    study.mkdir()
    for name in (CHEAP, "knee-pea-mech"):
        copy_optimum(name, ref)
    sol = load(OPTIMA / f"{CHEAP}.json")

    def with_cost(factor: float):
        costs = {**sol.costs_smoothed, sol.problem.cost_fn: sol.cost * factor}
        return replace(sol, costs_smoothed=costs)

    with_cost(1.01).save(study)
    res = run("compare", str(study), str(ref))
    assert res.returncode == 1, res.stdout + res.stderr
    lines = {line.split(":")[0]: line for line in res.stdout.splitlines()}
    assert "FAIL" in lines[CHEAP] and "+1.00e-02" in lines[CHEAP]
    assert "re-integrated" not in same.stdout
    assert "(+0.00e+00)" in lines["  re-integrated"], res.stdout
    assert "FAIL" in lines["knee-pea-mech"] and "no knee-pea-mech.json" in lines["knee-pea-mech"]
    cheaper = tmp_path / "cheaper"
    cheaper.mkdir()
    with_cost(0.99).save(cheaper)
    assert run("compare", str(cheaper), str(ref)).returncode == 1  # the reference's knee-pea-mech is missing
    (ref / "knee-pea-mech.json").unlink()
    assert run("compare", str(cheaper), str(ref)).returncode == 0


@pytest.mark.parametrize(
    "args",
    [
        ["compare", "{tmp}/nowhere"],
        ["compare", "{tmp}", "{tmp}/locked"],
        ["check", "nowhere.json"],
        ["check", "{tmp}/X.json"],  # a folder named like a file
        ["validate", "{optimum}", "--timestep", "0.5"],
        ["validate", "{optimum}", "--hops", "0"],
        ["model", "--actuator", "pea", "--k", "-5", "--n-r", "3"],
        ["model", "--actuator", "pea", "--k", "5", "--n-r", "0"],
        ["model", "--actuator", "sea", "--k", "30", "--n-r", "1", "--out", "{tmp}/m.xml"],  # dt above its limit
        ["sweep", "apex", "--from", "0.5", "--to", "2", "--out", "{tmp}/sweep"],
        ["robustness", "{optimum}", "--executor", "dask", "--address", "notaurl"],
        ["robustness", "{optimum}", "--param", "apex=-0.5:0:2"],
        ["robustness", "{optimum}", "--param", "timestep=5:5:1"],
        ["robustness", "{optimum}", "--param", "k=0:0.1:2", "--param", "k=0.2:0.3:2"],
        ["robustness", "{optimum}", "--param", "k=nan:0:2"],
        ["robustness", "{optimum}", "--samples", "100000000"],
        ["video", "{optimum}", "--out", "{tmp}/locked/hop.mp4"],
        ["replay", "{optimum}", "--rerun", "{tmp}/locked/hop.rrd"],
        ["robustness", "{optimum}", "--out", "{tmp}/locked/study"],
        ["model", "{optimum}", "--out", "{tmp}/locked/m.xml"],
    ],
)
def test_user_errors_end_in_one_line_and_exit_2(args, tmp_path):
    (tmp_path / "X.json").mkdir()
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    if os.access(locked, os.W_OK):  # root may write anywhere: make it a file, which no one can write into
        locked.chmod(0o700)
        locked.rmdir()
        locked.write_text("not a folder")
    filled = [a.format(tmp=tmp_path, optimum=OPTIMA / f"{CHEAP}.json") for a in args]
    res = run(*filled)
    assert one_line_error(res), (res.returncode, res.stdout, res.stderr)


def test_version_and_short_help():
    assert run("--version").stdout.startswith("mjhop ")
    res = run("-h")
    assert res.returncode == 0 and "validate" in res.stdout


def test_a_pea_json_beside_a_sea_npz_is_refused_before_any_simulation(tmp_path):
    """A PEA optimum's metadata beside a SEA optimum's arrays, the metadata's mesh set to the arrays' so that
    every length agrees, is refused on load (the one-line error of a file that does not load, not a replay's
    verdict) by the state count of the arrays (x_0)."""
    path = copy_optimum("frictionless-pea-el", tmp_path)
    meta = json.loads(path.read_text())
    meta["grid"] = json.loads((OPTIMA / "frictionless-sea-el.json").read_text())["grid"]
    path.write_text(json.dumps(meta))
    shutil.copyfile(OPTIMA / "frictionless-sea-el.npz", tmp_path / "frictionless-pea-el.npz")
    res = run("validate", str(path))
    assert one_line_error(res) and "x_0" in res.stderr, res.stderr


# --- corrupted solution files ---------------------------------------------------------------------------------
def _corrupt_json(meta: dict, how: str, key: str, data) -> dict:
    meta = dict(meta)
    if how == "drop":
        del meta[key]
    elif how == "type":
        wrong = [v for v in ("text", [1, 2], {"a": 1}, None, True) if type(v) is not type(meta[key])]
        meta[key] = data.draw(st.sampled_from(wrong))
    elif how == "nan":
        meta[key] = float("nan")
    elif how == "swap":
        meta[key] = _swapped(key, meta[key])
    return meta


def _swapped(key: str, value):
    """A plausible value of the right type that is not the file's: another actuator, transmission or cost
    function; a number, every number of a list, or a dict's first numeric member doubled; a flag flipped."""
    other = {
        "actuator": {"pea": "sea", "sea": "pea"},
        "transmission": {"frictionless": "knee"},
        "cost_fn": {"therm": "mech"},
    }
    if isinstance(value, str):
        return other.get(key, {}).get(value, "x")
    if isinstance(value, bool):
        return not value
    if isinstance(value, int | float):
        return value * 2 if value else 1.0
    if isinstance(value, list):
        return [_swapped(key, v) for v in value]
    if isinstance(value, dict):
        first = next(
            k for k in sorted(value) if isinstance(value[k], int | float | list) and not isinstance(value[k], bool)
        )
        return {**value, first: _swapped(first, value[first])}
    return "x"


def _corrupt_npz(arrays: dict, how: str, key: str, data) -> dict:
    arrays = dict(arrays)
    a = arrays[key]
    if how == "drop":
        del arrays[key]
    elif how == "reverse":
        arrays[key] = a[::-1].copy()
    elif how == "short":
        arrays[key] = a[: max(0, len(a) - data.draw(st.integers(1, len(a))))].copy()
    elif how == "shuffle":
        order = data.draw(st.permutations(range(len(a))))
        arrays[key] = a[list(order)].copy()
        if np.array_equal(arrays[key], a):
            arrays[key] = a[::-1].copy()
    elif how == "nan":
        b = a.astype(float).copy()
        b.flat[data.draw(st.integers(0, b.size - 1))] = np.nan
        arrays[key] = b
    elif how == "text":
        arrays[key] = np.array(["x"] * len(a))
    elif how == "empty":
        arrays[key] = np.zeros((0, *a.shape[1:]))
    return arrays


JSON_KEYS = [
    "schema",
    "actuator",
    "cost_fn",
    "transmission",
    "cost",
    "k",
    "n_r",
    "n",
    "period",
    "phase_durations",
    "converged",
    "params",
    "grid",
    "sigma",
    "alpha",
    "content_sha256",
]
NPZ_KEYS = ["tau_0", "x_0", "tau_1", "x_1", "x_2", "control_t", "control_T"]


@st.composite
def corruption(draw):
    data = draw(st.data())
    if draw(st.booleans()):
        return "json", draw(st.sampled_from(["drop", "type", "nan", "swap"])), draw(st.sampled_from(JSON_KEYS)), data
    if draw(st.booleans()):
        return "truncate", "truncate", draw(st.sampled_from([".json", ".npz"])), data
    how = draw(st.sampled_from(["drop", "reverse", "short", "shuffle", "nan", "text", "empty"]))
    return "npz", how, draw(st.sampled_from(NPZ_KEYS)), data


def _write_corrupted(folder: Path, kind: str, how: str, key: str, data) -> Path:
    path = copy_optimum(CHEAP, folder)
    npz = path.with_suffix(".npz")
    if kind == "json":
        text = json.dumps(_corrupt_json(json.loads(path.read_text()), how, key, data))  # NaN written as JSON's NaN
        path.write_text(text)
    elif kind == "truncate":
        target = path if key == ".json" else npz
        raw = target.read_bytes()
        target.write_bytes(raw[: data.draw(st.integers(0, len(raw) - 1))])
    else:
        with np.load(npz, allow_pickle=False) as z:
            arrays = _corrupt_npz({k: z[k] for k in z.files}, how, key, data)
        with open(npz, "wb") as f:
            np.savez(f, **arrays)
    return path


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(corruption())
def test_a_corrupted_solution_file_never_passes(tmp_path_factory, corrupted):
    """Dropped keys, wrong types, truncation, shuffled, reversed or short arrays, NaN, a swapped actuator or
    transmission: `mjhop check` and `mjhop validate` exit 1 or 2 (never 0), in one line when 2, never with a
    traceback, and leave the file as it was."""
    folder = tmp_path_factory.mktemp("corrupt")
    path = _write_corrupted(folder, *corrupted)
    before = digest(folder)
    for command in ("check", "validate"):
        res = run(command, str(path))
        assert res.returncode in (1, 2), (corrupted[:3], res.stdout, res.stderr)
        assert "Traceback" not in res.stdout + res.stderr
        if res.returncode == 2:
            assert one_line_error(res), res.stderr
    assert digest(folder) == before


# --- interrupted outputs --------------------------------------------------------------------------------------
def _interrupt_when_writing(args: list[str], folder: Path, pattern: str) -> subprocess.Popen:
    """Start the command, wait until its temporary output file appears, then send SIGTERM."""
    proc = subprocess.Popen([str(MJHOP), *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None and not list(folder.glob(pattern)):
        time.sleep(0.01)
    assert proc.poll() is None, f"finished before it could be interrupted: {proc.communicate()}"
    proc.send_signal(signal.SIGTERM)
    proc.communicate(timeout=60)
    return proc


@pytest.mark.parametrize(
    ("command", "name", "pattern"),
    [("replay", "old.rrd", ".old.*.partial.rrd"), ("video", "old.mp4", ".old.*.partial.mp4")],
)
def test_an_interrupted_output_leaves_the_previous_file(command, name, pattern, tmp_path):
    if not MJHOP.exists():
        pytest.skip("the console script is not installed")
    target = tmp_path / name
    target.write_bytes(b"the previous output")
    option = "--rerun" if command == "replay" else "--out"
    args = [command, str(OPTIMA / f"{CHEAP}.json"), option, str(target), "--hops", "3"]
    proc = _interrupt_when_writing(args, tmp_path, pattern)
    assert proc.returncode != 0
    assert target.read_bytes() == b"the previous output"
    assert sorted(p.name for p in tmp_path.iterdir()) == [name]
