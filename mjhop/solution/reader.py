"""Reading a solution's files, checked whole before anything uses them (the format: `mjhop.solution`)."""

from __future__ import annotations

import json
import math
from dataclasses import fields
from pathlib import Path
from typing import Any

import numpy as np

from mjhop.errors import UserInputError
from mjhop.model.costs import EnergyBooks
from mjhop.model.dynamics import LAYOUTS
from mjhop.model.params import ACTUATORS, COST_FUNCTIONS, HopperParams, ParameterError
from mjhop.model.problem import Problem
from mjhop.model.trajectory import Grid, Origin, PhaseArrays, Trajectory
from mjhop.solution.status import Status
from mjhop.solution.value import SCHEMA, SCHEMAS, Solution, StartRecord

REQUIRED_KEYS = (
    "schema",
    "actuator",
    "cost_fn",
    "transmission",
    "cost",
    "cost_exact",
    "costs_smoothed",
    "costs_exact",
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
    "params",
    "grid",
    "sigma",
    "alpha",
)


class SolutionFileError(UserInputError):
    """A solution file is missing, corrupt, or not an mjhop solution."""


def load(path: str | Path) -> Solution:
    """Load a solution from its .json (or .npz) path, checked whole before anything uses it.

    Raises SolutionFileError with one line naming the file, the field and what was expected: a missing or
    unreadable file, a foreign schema, a missing key, a value of the wrong type, an array of the wrong dtype,
    rank or length, a state width that is not the actuator's, a transmission or actuator that disagrees with
    `params`, control times that do not rise strictly from 0 to the period, phase durations that are not
    three positive numbers summing to the period, a non-finite value, a parameter out of its bounds, or
    content that does not match its recorded `content_sha256` (a file edited, or mixed with another's)."""
    path = Path(path)
    if path.is_dir():
        raise SolutionFileError(f"{path}: is a folder, not a solution file (give DIR/<name>.json)")
    stem = path.name[: -len(path.suffix)] if path.suffix in (".json", ".npz") else path.name  # names may hold dots
    json_path, npz_path = path.parent / f"{stem}.json", path.parent / f"{stem}.npz"
    meta = _read_json(json_path)
    arrays = _read_npz(npz_path)
    try:
        sol = _from_files(meta, arrays)
    except _FieldError as exc:
        where = npz_path if str(exc).startswith("array ") else json_path
        raise SolutionFileError(f"{where}: {exc}; re-run the optimiser") from None
    except KeyError as exc:  # a key inside a nested record (the top level is checked by _read_json)
        raise SolutionFileError(f"{json_path}: missing key {exc}; re-run the optimiser") from None
    except ParameterError as exc:
        raise SolutionFileError(f"{json_path}: {exc}; re-run the optimiser") from None
    recorded = meta.get("content_sha256")  # required of the current schema, so null there is a mismatch too
    if (recorded is not None or meta["schema"] == SCHEMA) and recorded != sol.content_sha256():
        raise SolutionFileError(
            f"{json_path}: content_sha256 does not match the file's content (edited, or its .npz belongs to "
            "another solution); re-run the optimiser"
        )
    return sol


class _FieldError(ValueError):
    """One field of a solution file is wrong: the message names it and says what was expected."""


def _read_json(path: Path) -> dict[str, Any]:
    if path.is_dir():
        raise SolutionFileError(f"{path}: is a folder, not a solution file (give DIR/<name>.json)")
    if not path.exists():
        raise SolutionFileError(f"{path}: no such solution file (run `mjhop optimize` or `mjhop reproduce`)")
    try:
        meta = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise SolutionFileError(f"{path}: corrupt JSON ({exc}); delete it and re-run the optimiser") from None
    except OSError as exc:
        raise SolutionFileError(f"{path}: cannot be read ({exc.strerror})") from None
    if not isinstance(meta, dict) or meta.get("schema") not in SCHEMAS:
        found = meta.get("schema") if isinstance(meta, dict) else type(meta).__name__
        raise SolutionFileError(f"{path}: not an mjhop solution (schema {found!r}, expected {SCHEMA!r})")
    required = REQUIRED_KEYS + (("content_sha256",) if meta["schema"] == SCHEMA else ())
    missing = [k for k in required if k not in meta]
    if missing:
        raise SolutionFileError(f"{path}: missing keys {missing}; re-run the optimiser")
    return meta


def _read_npz(path: Path) -> dict[str, np.ndarray]:
    if path.is_dir() or not path.exists():
        raise SolutionFileError(f"{path}: the arrays of this solution are missing; re-run the optimiser")
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: np.asarray(data[k]) for k in data.files}
    except Exception as exc:  # zipfile/numpy raise several types for a damaged archive
        raise SolutionFileError(f"{path}: corrupt array file ({exc}); delete it and re-run the optimiser") from None
    missing = [k for k in ARRAY_KEYS if k not in arrays]
    if missing:
        raise SolutionFileError(f"{path}: missing arrays {missing}; re-run the optimiser")
    for k in ARRAY_KEYS:
        if not np.issubdtype(arrays[k].dtype, np.floating):
            raise SolutionFileError(f"{path}: array {k} has dtype {arrays[k].dtype}, expected float64")
        if not np.all(np.isfinite(arrays[k])):
            raise SolutionFileError(f"{path}: array {k} holds non-finite values, expected finite numbers")
    return arrays


ARRAY_KEYS = (*(f"{a}_{i}" for a in ("tau", "x") for i in range(3)), "control_t", "control_T")
_REL = 1e-9  # relative agreement of values written together (period = sum of durations, n = n_r n_l)


def _number(meta: dict[str, Any], key: str, *, positive: bool = False) -> float:
    value = meta[key]
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise _FieldError(f"{key} = {value!r}, expected a finite number")
    if positive and not value > 0:
        raise _FieldError(f"{key} = {value!r}, expected a positive number")
    return float(value)


def _typed(meta: dict[str, Any], key: str, kind: type | tuple[type, ...], expected: str):
    value = meta[key]
    if not isinstance(value, kind) or (kind is not bool and isinstance(value, bool)):
        raise _FieldError(f"{key} = {value!r}, expected {expected}")
    return value


def _cost_table(meta: dict[str, Any], key: str) -> dict[str, float]:
    table = _typed(meta, key, dict, "{mech, therm, el: number}")
    if set(table) != set(COST_FUNCTIONS):
        raise _FieldError(f"{key} has keys {sorted(table)}, expected {list(COST_FUNCTIONS)}")
    return {c: _number(table, c) for c in COST_FUNCTIONS}


def _vector(arrays: dict[str, np.ndarray], key: str, length: int | None = None) -> np.ndarray:
    a = arrays[key]
    if a.ndim != 1 or (length is not None and len(a) != length) or len(a) < 2:
        want = f"length {length}" if length is not None else "at least 2 values"
        raise _FieldError(f"array {key} has shape {a.shape}, expected one axis of {want}")
    if not np.all(np.diff(a) > 0):
        raise _FieldError(f"array {key} is not strictly increasing")
    return a.astype(float)


def _phase(arrays: dict[str, np.ndarray], ph: int, intervals: int, degree: int, width: int) -> PhaseArrays:
    tau = _vector(arrays, f"tau_{ph}", intervals * degree + 1)
    if abs(tau[0]) > _REL or abs(tau[-1] - 1.0) > _REL:
        raise _FieldError(f"array tau_{ph} runs from {tau[0]:g} to {tau[-1]:g}, expected 0 to 1")
    x = arrays[f"x_{ph}"]
    if x.shape != (len(tau), width):
        raise _FieldError(f"array x_{ph} has shape {x.shape}, expected ({len(tau)}, {width}) for this actuator")
    return PhaseArrays(tau, x.astype(float))


def _grid(meta: dict[str, Any]) -> Grid:
    g = _typed(meta, "grid", dict, "{intervals: [3 integers], degree: integer}")
    intervals, degree = g.get("intervals"), g.get("degree")
    counts_ok = (
        isinstance(intervals, list)
        and len(intervals) == 3
        and all(isinstance(n, int) and not isinstance(n, bool) and n >= 2 for n in intervals)
    )
    if not (counts_ok and isinstance(degree, int) and not isinstance(degree, bool) and degree >= 1):
        raise _FieldError(f"grid = {g!r}, expected three interval counts of at least 2 and a degree of at least 1")
    widths = g.get("widths")
    if widths is None:
        return Grid(tuple(intervals), degree)
    try:
        fractions = tuple(tuple(float(v) for v in w) for w in widths)
    except (TypeError, ValueError):
        raise _FieldError("grid widths: expected three lists of numbers, one fraction per interval") from None
    try:
        return Grid(tuple(intervals), degree, fractions)  # type: ignore[arg-type]
    except ParameterError as exc:
        raise _FieldError(f"grid widths: {exc}") from None


def _durations(meta: dict[str, Any], period: float) -> tuple[float, float, float]:
    d = _typed(meta, "phase_durations", list, "three positive numbers")
    if len(d) != 3 or any(
        isinstance(v, bool) or not isinstance(v, int | float) or not (v > 0 and math.isfinite(v)) for v in d
    ):
        raise _FieldError(f"phase_durations = {d!r}, expected three positive numbers")
    if abs(sum(d) - period) > _REL * period:
        raise _FieldError(f"phase_durations sum to {sum(d)!r}, expected the period {period!r}")
    return (float(d[0]), float(d[1]), float(d[2]))


def _problem(meta: dict[str, Any]) -> Problem:
    actuator = _typed(meta, "actuator", str, f"one of {', '.join(ACTUATORS)}")
    cost_fn = _typed(meta, "cost_fn", str, f"one of {', '.join(COST_FUNCTIONS)}")
    if actuator not in ACTUATORS or cost_fn not in COST_FUNCTIONS:
        raise _FieldError(f"actuator/cost_fn = {actuator!r}/{cost_fn!r}, expected one of {ACTUATORS}/{COST_FUNCTIONS}")
    try:
        params = HopperParams.from_dict(_typed(meta, "params", dict, "the HopperParams fields"))
    except TypeError as exc:
        raise _FieldError(f"params: {exc}") from None
    name = _typed(meta, "transmission", str, "a transmission name")
    if name != params.transmission.name:
        raise _FieldError(f"transmission = {name!r}, but params.transmission is {params.transmission.name!r}")
    fixed = []
    for key in ("fix_k", "fix_nr"):
        fixed.append(None if meta.get(key) is None else _number(meta, key))
    return Problem(actuator, cost_fn, params, *fixed)


def _from_files(meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> Solution:
    problem = _problem(meta)
    grid = _grid(meta)
    layout = LAYOUTS[problem.actuator]
    widths = (len(layout.flight), len(layout.stance), len(layout.flight))
    phases = tuple(_phase(arrays, ph, grid.intervals[ph], grid.degree, widths[ph]) for ph in range(3))
    period = _number(meta, "period", positive=True)
    durations = _durations(meta, period)
    control_t = _vector(arrays, "control_t")
    if abs(control_t[0]) > _REL * period or abs(control_t[-1] - period) > _REL * period:
        raise _FieldError(
            f"array control_t runs from {control_t[0]!r} to {control_t[-1]!r}, expected 0 to the period {period!r}"
        )
    control_T = arrays["control_T"]
    if control_T.shape != control_t.shape:
        raise _FieldError(f"array control_T has shape {control_T.shape}, expected {control_t.shape} as control_t")
    k, n_r = _number(meta, "k"), _number(meta, "n_r")
    design = problem.params.with_design(k, n_r)  # the bounds of k and n_r
    if abs(_number(meta, "n") - design.n) > _REL * design.n:
        raise _FieldError(f"n = {meta['n']!r}, expected n_r n_l = {design.n!r}")
    costs_smoothed, costs_exact = _cost_table(meta, "costs_smoothed"), _cost_table(meta, "costs_exact")
    if _number(meta, "cost") != costs_smoothed[problem.cost_fn]:
        raise _FieldError(f"cost = {meta['cost']!r}, expected costs_smoothed[{problem.cost_fn!r}]")
    traj = Trajectory(
        k, n_r, durations, phases, control_t, control_T.astype(float), Origin.parse(str(meta.get("label", "")))
    )
    return Solution(
        problem,
        traj,
        grid,
        costs_smoothed,
        costs_exact,
        _breakdown(meta),
        _typed(meta, "converged", bool, "true or false"),
        _status(_typed(meta, "status", str, "IPOPT's status"), "status"),
        _number(meta, "sigma", positive=True),
        _number(meta, "alpha", positive=True),
        _starts(meta),
        _number(meta, "solve_s"),
        dict(_typed(meta, "versions", dict, "{package: version}")),
        float("nan") if meta.get("max_violation") is None else _number(meta, "max_violation"),
    )


MODEL_FREE_TERMS = {"limit_work": 0.0, "delta_energy": 0.0}
"""Book terms a solution's breakdown may leave out: the optimiser's model has no joint limits and its hop is
periodic, so both are 0 there."""


def _breakdown(meta: dict[str, Any]) -> EnergyBooks:
    b = MODEL_FREE_TERMS | _typed(meta, "breakdown", dict, "the energy books")
    names = [f.name for f in fields(EnergyBooks)]
    if set(b) != set(names):
        raise _FieldError(f"breakdown has keys {sorted(b)}, expected {names}")
    values = {}
    for key in names:
        v = b[key]
        if v is not None and (isinstance(v, bool) or not isinstance(v, int | float)):
            raise _FieldError(f"breakdown.{key} = {v!r}, expected a number")
        values[key] = float("nan") if v is None else float(v)
    return EnergyBooks(**values)


def _status(text: object, where: str) -> Status:
    """The Status a file's text names (one that a solve writes); another text is a corrupt or foreign file."""
    if text not in Status._value2member_map_:
        raise _FieldError(f"{where} = {text!r} is not a solve status (one of {', '.join(map(repr, Status))})")
    return Status(text)


def _starts(meta: dict[str, Any]) -> tuple[StartRecord, ...]:
    records = _typed(meta, "starts", list, "a list of start records")
    out = []
    for i, s in enumerate(records):
        try:
            out.append(
                StartRecord(
                    Origin.parse(str(s["label"])),
                    _status(s["status"], f"starts[{i}].status"),
                    bool(s["converged"]),
                    float("nan") if s["cost"] is None else float(s["cost"]),
                    int(s["iterations"]),
                    float(s["wall_s"]),
                    tuple(int(n) for n in s.get("grid", (0, 0, 0))),
                )
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise _FieldError(f"starts[{i}] = {s!r} is not a start record ({exc})") from None
    return tuple(out)


def load_dir(directory: str | Path) -> dict[str, Solution]:
    """All solutions in a directory by name. Files that are not mjhop solutions (another schema, or not JSON
    at all: the summaries and caches beside the solutions) are skipped; a solution file that fails its checks
    (`load`: its arrays missing, a field wrong, its content not its hash) raises SolutionFileError naming it,
    since skipping it would drop an optimum from whatever reads the directory without a word."""
    out = {}
    for path in sorted(Path(directory).glob("*.json")):
        try:
            out[path.stem] = load(path)
        except SolutionFileError:
            if _claims_solution_schema(path):
                raise
    return out


def _claims_solution_schema(path: Path) -> bool:
    """Whether a JSON file is an mjhop solution's: its schema one of SCHEMAS, or its arrays (.npz) beside it
    (a solution whose JSON was cut short)."""
    if (path.parent / f"{path.stem}.npz").exists():
        return True
    try:
        meta = json.loads(path.read_text())
    except (OSError, ValueError):
        return False
    return isinstance(meta, dict) and meta.get("schema") in SCHEMAS
