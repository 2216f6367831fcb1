"""Optimal-hop solutions: the value object, and its files (.npz arrays + .json metadata, no pickle).

Files, for a problem named <transmission>-<actuator>-<cost>:

    <name>.npz   arrays (allow_pickle is never used):
                 tau_0, tau_1, tau_2   normalised phase times of the state columns (flight down, stance, flight up)
                 x_0, x_1, x_2         states at those times (flight layout for phases 0 and 2, stance for 1)
                 control_t, control_T  T_m [m0 g l0 / rad] at the control nodes [time from apex]
                 t, x, T_m             the whole hop on one time axis, states in flight layout
                                       (l = y and ld = yd in stance; the touchdown time appears twice)
                 phase_bounds          [0, t_touchdown, t_liftoff, period]
    <name>.json  metadata, SCHEMA "mjhop.solution/1": actuator, cost_fn, transmission, cost (smoothed
                 objective), cost_exact (unsmoothed integrand on the same trajectory), costs_smoothed and
                 costs_exact (all three cost functions), k, n_r, n, period, phase_durations, breakdown,
                 converged, status (IPOPT's, last continuation stage), starts (per start: label, status,
                 cost, iterations, wall_s, converged), solve_s, grid, sigma, alpha, params, fix_k, fix_nr,
                 versions; label (where the trajectory came from: the start it was polished from, or
                 "feasible[<other problem>]", see `Solution.feasible`) and max_violation (the largest
                 constraint violation of the trajectory on its grid; absent from older files).

The .json is written last, so a solution is complete exactly when its .json loads.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from mjhop.errors import UserInputError
from mjhop.fileio import atomic_write, jsonable
from mjhop.model.costs import Breakdown
from mjhop.model.dynamics import LAYOUTS
from mjhop.model.params import ACTUATORS, COST_FUNCTIONS, HopperParams, ParameterError
from mjhop.model.problem import Problem
from mjhop.model.trajectory import Grid, PhaseArrays, Trajectory

SCHEMA = "mjhop.solution/2"
SCHEMAS = (SCHEMA, "mjhop.solution/1")
"""Schemas read: /2 records `content_sha256`, which `load` checks; /1 files (without it) are checked field by field."""
FEASIBILITY_TOL = 1e-6
"""Largest constraint violation of a feasible trajectory (converged optima reach 1e-8, IPOPT's bound relaxation)."""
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


@dataclass(frozen=True)
class StartRecord:
    """One start of a multi-start: its initial guess, IPOPT's final status, cost and effort."""

    label: str
    status: str
    converged: bool
    cost: float
    iterations: int
    wall_s: float
    grid: tuple[int, int, int]

    def to_dict(self) -> dict[str, Any]:
        return {
            "label": self.label,
            "status": self.status,
            "converged": self.converged,
            "cost": self.cost if math.isfinite(self.cost) else None,
            "iterations": self.iterations,
            "wall_s": self.wall_s,
            "grid": list(self.grid),
        }


@dataclass(frozen=True)
class Solution:
    """An optimised hop with its books. `converged` False means: not an optimum, only the best attempt."""

    problem: Problem
    trajectory: Trajectory
    grid: Grid
    costs_smoothed: dict[str, float]
    costs_exact: dict[str, float]
    breakdown: Breakdown
    converged: bool
    status: str
    sigma: float
    alpha: float
    starts: tuple[StartRecord, ...] = ()
    solve_s: float = 0.0
    versions: dict[str, str] = field(default_factory=dict)
    max_violation: float = float("nan")

    @property
    def name(self) -> str:
        return self.problem.name

    @property
    def feasible(self) -> bool:
        """Whether the trajectory satisfies every constraint of its problem (to FEASIBILITY_TOL). A feasible
        unconverged solution is a design that hops as required, not an optimum: its cost is an upper bound
        on the optimum's."""
        return bool(self.max_violation <= FEASIBILITY_TOL)

    @property
    def cost(self) -> float:
        """The smoothed objective that was minimised [m0 g l0]."""
        return self.costs_smoothed[self.problem.cost_fn]

    @property
    def cost_exact(self) -> float:
        """The unsmoothed cost of the same trajectory [m0 g l0]."""
        return self.costs_exact[self.problem.cost_fn]

    @property
    def k(self) -> float:
        return self.trajectory.k

    @property
    def n_r(self) -> float:
        return self.trajectory.n_r

    @property
    def n(self) -> float:
        return self.trajectory.n_r * self.problem.params.transmission.n_l

    @property
    def period(self) -> float:
        return float(sum(self.trajectory.durations))

    @property
    def params(self) -> HopperParams:
        """The problem's parameters with this solution's k and n_r."""
        return self.problem.params.with_design(self.k, self.n_r)

    def phase_bounds(self) -> np.ndarray:
        return np.concatenate([[0.0], np.cumsum(self.trajectory.durations)])

    def torque(self, t: np.ndarray) -> np.ndarray:
        """T_m(t) [m0 g l0 / rad], piecewise linear as optimised, t in time from apex (one hop)."""
        return np.interp(t, self.trajectory.control_t, self.trajectory.control_T)

    def unified(self) -> dict[str, np.ndarray]:
        """The whole hop on one time axis in flight layout (see module docstring)."""
        from mjhop.model.dynamics import HybridModel

        model = HybridModel(self.problem.actuator)
        bounds = self.phase_bounds()
        ts, xs = [], []
        for ph, arr in enumerate(self.trajectory.phases):
            x = arr.x if ph != 1 else np.asarray(model.liftoff.map(len(arr.tau))(arr.x.T)).T
            ts.append(bounds[ph] + arr.tau * self.trajectory.durations[ph])
            xs.append(x)
        t = np.concatenate(ts)
        return {"t": t, "x": np.vstack(xs), "T_m": self.torque(t), "phase_bounds": bounds}

    def content_sha256(self) -> str:
        """A hash of everything that makes this solution what it is: the problem (actuator, cost function,
        parameters, held design), the trajectory (k, n_r, phase durations, states, controls), the smoothing,
        and the solver's verdict. Run times, versions and start records are left out: they say how it was
        found, not what it is. Caches of results computed from a solution key on it, and `load` checks it."""
        p, traj = self.problem, self.trajectory
        head = {
            "actuator": p.actuator,
            "cost_fn": p.cost_fn,
            "params": p.params.to_dict(),
            "fix_k": p.fix_k,
            "fix_nr": p.fix_nr,
            "k": traj.k,
            "n_r": traj.n_r,
            "durations": list(traj.durations),
            "sigma": self.sigma,
            "alpha": self.alpha,
            "converged": self.converged,
            "status": self.status,
        }
        digest = hashlib.sha256(json.dumps(jsonable(head), sort_keys=True).encode())
        arrays = [a for ph in traj.phases for a in (ph.tau, ph.x)] + [traj.control_t, traj.control_T]
        for a in arrays:
            a = np.ascontiguousarray(a, dtype=np.float64)
            digest.update(repr(a.shape).encode())
            digest.update(a.tobytes())
        return digest.hexdigest()

    # --- files --------------------------------------------------------------------------------------
    def metadata(self) -> dict[str, Any]:
        p = self.problem
        return {
            "schema": SCHEMA,
            "actuator": p.actuator,
            "cost_fn": p.cost_fn,
            "transmission": p.transmission,
            "cost": self.cost,
            "cost_exact": self.cost_exact,
            "costs_smoothed": self.costs_smoothed,
            "costs_exact": self.costs_exact,
            "k": self.k,
            "n_r": self.n_r,
            "n": self.n,
            "period": self.period,
            "phase_durations": list(self.trajectory.durations),
            "breakdown": self.breakdown.to_dict(),
            "loss_shares": self.breakdown.losses(),
            "converged": self.converged,
            "status": self.status,
            "starts": [s.to_dict() for s in self.starts],
            "solve_s": self.solve_s,
            "grid": {"intervals": list(self.grid.intervals), "degree": self.grid.degree},
            "sigma": self.sigma,
            "alpha": self.alpha,
            "fix_k": p.fix_k,
            "fix_nr": p.fix_nr,
            "params": p.params.to_dict(),
            "versions": self.versions,
            "label": self.trajectory.label,
            "max_violation": self.max_violation,
            "content_sha256": self.content_sha256(),
        }

    def save(self, directory: str | Path) -> Path:
        """Write <name>.npz then <name>.json atomically into `directory`; returns the .json path."""
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        arrays: dict[str, np.ndarray] = {}
        for ph, arr in enumerate(self.trajectory.phases):
            arrays[f"tau_{ph}"] = arr.tau
            arrays[f"x_{ph}"] = arr.x
        arrays["control_t"] = self.trajectory.control_t
        arrays["control_T"] = self.trajectory.control_T
        arrays.update(self.unified())
        atomic_write(directory / f"{self.name}.npz", lambda f: np.savez(f, **arrays))
        meta = json.dumps(jsonable(self.metadata()), indent=1, allow_nan=False)
        path = directory / f"{self.name}.json"
        atomic_write(path, lambda f: f.write(meta.encode()))
        return path


def cheaper(pea: Solution | None, sea: Solution | None) -> tuple[str | None, str | None]:
    """Which actuator is cheaper, as far as the two solutions prove it: (winner "PEA" | "SEA" | None, basis).

    Two converged optima decide by cost (basis "optima"). With one side unconverged, a feasible design of
    that side decides only if it is cheaper than the other side's optimum, since its own optimum costs at
    most as much (basis "feasible design"); otherwise, or with no feasible design, nothing is decided."""
    if not (pea and sea):
        return None, None
    if pea.converged and sea.converged:
        return ("PEA" if pea.cost < sea.cost else "SEA"), "optima"
    for side, bound, other in (("PEA", pea, sea), ("SEA", sea, pea)):
        if not bound.converged and bound.feasible and other.converged and bound.cost < other.cost:
            return side, "feasible design"
    return None, None


def solution_path(directory: str | Path, problem: Problem) -> Path:
    return Path(directory) / f"{problem.name}.json"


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
    recorded = meta.get("content_sha256")
    if recorded is not None and recorded != sol.content_sha256():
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
    return Grid(tuple(intervals), degree)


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
    traj = Trajectory(k, n_r, durations, phases, control_t, control_T.astype(float), label=str(meta.get("label", "")))
    return Solution(
        problem,
        traj,
        grid,
        costs_smoothed,
        costs_exact,
        _breakdown(meta),
        _typed(meta, "converged", bool, "true or false"),
        _typed(meta, "status", str, "IPOPT's status"),
        _number(meta, "sigma", positive=True),
        _number(meta, "alpha", positive=True),
        _starts(meta),
        _number(meta, "solve_s"),
        dict(_typed(meta, "versions", dict, "{package: version}")),
        float("nan") if meta.get("max_violation") is None else _number(meta, "max_violation"),
    )


def _breakdown(meta: dict[str, Any]) -> Breakdown:
    b = _typed(meta, "breakdown", dict, "the energy books")
    names = [f.name for f in fields(Breakdown)]
    if set(b) != set(names):
        raise _FieldError(f"breakdown has keys {sorted(b)}, expected {names}")
    values = {}
    for key in names:
        v = b[key]
        if v is not None and (isinstance(v, bool) or not isinstance(v, int | float)):
            raise _FieldError(f"breakdown.{key} = {v!r}, expected a number")
        values[key] = float("nan") if v is None else float(v)
    return Breakdown(**values)


def _starts(meta: dict[str, Any]) -> tuple[StartRecord, ...]:
    records = _typed(meta, "starts", list, "a list of start records")
    out = []
    for i, s in enumerate(records):
        try:
            out.append(
                StartRecord(
                    str(s["label"]),
                    str(s["status"]),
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
    """All solutions in a directory by name (files that are not mjhop solutions are skipped)."""
    out = {}
    for path in sorted(Path(directory).glob("*.json")):
        try:
            out[path.stem] = load(path)
        except SolutionFileError:
            continue
    return out
