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

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mjhop.collocation import Grid, PhaseArrays, Trajectory
from mjhop.costs import Breakdown
from mjhop.fileio import atomic_write, jsonable
from mjhop.params import ACTUATORS, COST_FUNCTIONS, HopperParams, ParameterError
from mjhop.problem import Problem

SCHEMA = "mjhop.solution/1"
FEASIBILITY_TOL = 1e-6
"""Largest constraint violation of a feasible trajectory (converged optima reach 1e-8, IPOPT's bound relaxation)."""
REQUIRED_KEYS = (
    "schema", "actuator", "cost_fn", "transmission", "cost", "cost_exact", "k", "n_r", "n", "period",
    "phase_durations", "breakdown", "converged", "status", "starts", "solve_s", "versions", "params", "grid",
)  # fmt: skip


class SolutionFileError(ValueError):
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
        from mjhop.dynamics import HybridModel

        model = HybridModel(self.problem.actuator)
        bounds = self.phase_bounds()
        ts, xs = [], []
        for ph, arr in enumerate(self.trajectory.phases):
            x = arr.x if ph != 1 else np.asarray(model.liftoff.map(len(arr.tau))(arr.x.T)).T
            ts.append(bounds[ph] + arr.tau * self.trajectory.durations[ph])
            xs.append(x)
        t = np.concatenate(ts)
        return {"t": t, "x": np.vstack(xs), "T_m": self.torque(t), "phase_bounds": bounds}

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
    """Load a solution from its .json (or .npz) path; raises SolutionFileError with the reason."""
    path = Path(path)
    stem = path.name[: -len(path.suffix)] if path.suffix in (".json", ".npz") else path.name  # names may hold dots
    json_path, npz_path = path.parent / f"{stem}.json", path.parent / f"{stem}.npz"
    meta = _read_json(json_path)
    arrays = _read_npz(npz_path)
    try:
        return _from_files(meta, arrays)
    except (KeyError, TypeError, ValueError, ParameterError) as exc:
        raise SolutionFileError(f"{json_path}: inconsistent solution file ({exc}); re-run the optimiser") from exc


def _read_json(path: Path) -> dict[str, Any]:
    if not path.exists():
        raise SolutionFileError(f"{path}: no such solution file (run `mjhop optimize` or `mjhop reproduce`)")
    try:
        meta = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise SolutionFileError(f"{path}: corrupt JSON ({exc}); delete it and re-run the optimiser") from exc
    if not isinstance(meta, dict) or meta.get("schema") != SCHEMA:
        found = meta.get("schema") if isinstance(meta, dict) else type(meta).__name__
        raise SolutionFileError(f"{path}: not an mjhop solution (schema {found!r}, expected {SCHEMA!r})")
    missing = [k for k in REQUIRED_KEYS if k not in meta]
    if missing:
        raise SolutionFileError(f"{path}: missing keys {missing}; re-run the optimiser")
    if meta["actuator"] not in ACTUATORS or meta["cost_fn"] not in COST_FUNCTIONS:
        raise SolutionFileError(f"{path}: unknown actuator/cost {meta['actuator']!r}/{meta['cost_fn']!r}")
    return meta


def _read_npz(path: Path) -> dict[str, np.ndarray]:
    if not path.exists():
        raise SolutionFileError(f"{path}: the arrays of this solution are missing; re-run the optimiser")
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: np.asarray(data[k]) for k in data.files}
    except Exception as exc:  # zipfile/numpy raise several types for a damaged archive
        raise SolutionFileError(f"{path}: corrupt array file ({exc}); delete it and re-run the optimiser") from exc
    needed = [f"{a}_{i}" for a in ("tau", "x") for i in range(3)] + ["control_t", "control_T"]
    missing = [k for k in needed if k not in arrays]
    if missing:
        raise SolutionFileError(f"{path}: missing arrays {missing}")
    for k in needed:
        if not np.all(np.isfinite(arrays[k])):
            raise SolutionFileError(f"{path}: array {k} holds non-finite values")
    return arrays


def _from_files(meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> Solution:
    params = HopperParams.from_dict(meta["params"])
    problem = Problem(meta["actuator"], meta["cost_fn"], params, meta.get("fix_k"), meta.get("fix_nr"))
    grid = Grid(tuple(meta["grid"]["intervals"]), int(meta["grid"]["degree"]))
    phases = []
    for ph in range(3):
        tau, x = arrays[f"tau_{ph}"], arrays[f"x_{ph}"]
        if x.ndim != 2 or x.shape[0] != tau.shape[0]:
            raise ValueError(f"x_{ph} has shape {x.shape}, tau_{ph} {tau.shape}")
        phases.append(PhaseArrays(tau, x))
    if arrays["control_t"].shape != arrays["control_T"].shape:
        raise ValueError("control_t and control_T differ in length")
    traj = Trajectory(
        float(meta["k"]), float(meta["n_r"]), tuple(meta["phase_durations"]), tuple(phases),
        arrays["control_t"], arrays["control_T"], label=meta.get("label", ""),
    )  # fmt: skip
    b = meta["breakdown"]
    breakdown = Breakdown(**{k: (float("nan") if v is None else float(v)) for k, v in b.items()})
    starts = tuple(
        StartRecord(
            s["label"],
            s["status"],
            bool(s["converged"]),
            float("nan") if s["cost"] is None else float(s["cost"]),
            int(s["iterations"]),
            float(s["wall_s"]),
            tuple(s.get("grid", (0, 0, 0))),
        )
        for s in meta["starts"]
    )
    return Solution(
        problem, traj, grid, dict(meta["costs_smoothed"]), dict(meta["costs_exact"]), breakdown,
        bool(meta["converged"]), str(meta["status"]), float(meta["sigma"]), float(meta["alpha"]),
        starts, float(meta["solve_s"]), dict(meta["versions"]),
        float("nan") if meta.get("max_violation") is None else float(meta["max_violation"]),
    )  # fmt: skip


def load_dir(directory: str | Path) -> dict[str, Solution]:
    """All solutions in a directory by name (files that are not mjhop solutions are skipped)."""
    out = {}
    for path in sorted(Path(directory).glob("*.json")):
        try:
            out[path.stem] = load(path)
        except SolutionFileError:
            continue
    return out
