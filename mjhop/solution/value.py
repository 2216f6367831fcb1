"""The value object of a solved hop (`Solution`, with its starts' records) and how it writes its files (the format:
`mjhop.solution`)."""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mjhop.fileio import atomic_write, jsonable
from mjhop.model.costs import EnergyBooks
from mjhop.model.params import HopperParams
from mjhop.model.problem import Problem
from mjhop.model.trajectory import Grid, Origin, Trajectory
from mjhop.solution.status import Status

SCHEMA = "mjhop.solution/2"
SCHEMAS = (SCHEMA, "mjhop.solution/1")
"""Schemas read: /2 records `content_sha256`, which `load` checks; /1 files (without it) are checked field by field."""
FEASIBILITY_TOL = 1e-6
"""Largest constraint violation of a feasible trajectory (converged optima reach 1e-8, IPOPT's bound relaxation)."""


@dataclass(frozen=True)
class StartRecord:
    """One start of a multi-start: where its initial guess came from, IPOPT's final status, cost and effort."""

    origin: Origin
    status: Status
    converged: bool
    cost: float
    iterations: int
    wall_s: float
    grid: tuple[int, int, int]

    @property
    def label(self) -> str:
        return str(self.origin)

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
    breakdown: EnergyBooks
    converged: bool
    status: Status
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
            "grid": _grid_dict(self.grid),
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


def _grid_dict(grid: Grid) -> dict:
    """The grid as the solution file holds it; a uniform mesh has no widths entry."""
    out: dict = {"intervals": list(grid.intervals), "degree": grid.degree}
    if grid.widths is not None:
        out["widths"] = [list(w) for w in grid.widths]
    return out
