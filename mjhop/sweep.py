"""Sweeps of the optimal costs of PEA and SEA along one design quantity, and the PEA/SEA crossover.

Quantities (QUANTITIES): n_l (the rotary-to-linear ratio [rad / l0], gearbox friction on), apex (the apex
height [l0]) and motor_mass (the motor's mass [kg], sized by the paper's regressions, `params.motor_params`).
Each point solves PEA and SEA for each cost function; a point is warm-started from the optima of the point
before it (continuation), and every `recheck_every`-th point (and the first) also runs the fresh cold
multistart, to catch a switch to another branch. Results are solution files under
DIR/<quantity>=<value>/, written as they are solved: a sweep resumes where it stopped.

The crossover of a cost function is where C_PEA - C_SEA changes sign between two converged points; it is
refined by bisection in log(value) until the bracket is within `crossover_rtol`.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from mjhop.optimize import SolverOptions, adapt, solve_many
from mjhop.params import ACTUATORS, COST_FUNCTIONS, HopperParams, motor_params, transmission
from mjhop.problem import Problem
from mjhop.solution import Solution, SolutionFileError, load

QUANTITIES = ("n_l", "apex", "motor_mass")


@dataclass(frozen=True)
class SweepOptions:
    quantity: str
    values: tuple[float, ...]
    cost_fns: tuple[str, ...] = COST_FUNCTIONS
    recheck_every: int = 4
    warm_starts_only: int = 1  # cold starts at points that are not rechecked
    solver: SolverOptions = SolverOptions()
    crossover_rtol: float = 0.05

    def __post_init__(self) -> None:
        if self.quantity not in QUANTITIES:
            raise ValueError(f"sweep quantity {self.quantity!r}: use one of {', '.join(QUANTITIES)}")
        if len(self.values) < 2 or any(not (math.isfinite(v) and v > 0) for v in self.values):
            raise ValueError(f"sweep values {self.values}: need at least 2 positive numbers")
        unknown = set(self.cost_fns) - set(COST_FUNCTIONS)
        if unknown:
            raise ValueError(f"unknown cost functions {sorted(unknown)}: use {', '.join(COST_FUNCTIONS)}")


def log_points(lo: float, hi: float, count: int) -> tuple[float, ...]:
    """`count` log-spaced values from lo to hi (both included)."""
    if not (0 < lo < hi) or count < 2:
        raise ValueError(f"sweep from {lo} to {hi} in {count} points: need 0 < from < to and at least 2 points")
    return tuple(float(v) for v in np.geomspace(lo, hi, count))


def params_at(quantity: str, value: float, base: HopperParams | None = None) -> HopperParams:
    """The parameters of one sweep point."""
    base = base or HopperParams()
    if quantity == "n_l":
        return base.replace(transmission=transmission(value))
    if quantity == "apex":
        return base.replace(apex_height=value)
    return motor_params(value, base)


@dataclass(frozen=True)
class Point:
    value: float
    solutions: dict[str, Solution]  # by "<actuator>-<cost>"

    def cost(self, actuator: str, cost_fn: str) -> float:
        s = self.solutions.get(f"{actuator}-{cost_fn}")
        return s.cost if s is not None and s.converged else math.nan


def run(out: str | Path, options: SweepOptions, *, jobs: int = 1,
        progress: Callable[[str, int, int], None] | None = None) -> list[Point]:  # fmt: skip
    """Solve every point (resuming from `out`); returns the points in order of value."""
    out = Path(out)
    points: list[Point] = []
    previous: dict[str, Solution] = {}
    for i, value in enumerate(options.values):
        fresh = i % options.recheck_every == 0 or i == len(options.values) - 1
        point = solve_point(out, options, value, previous, fresh=fresh, jobs=jobs)
        points.append(point)
        previous = {k: s for k, s in point.solutions.items() if s.converged} or previous
        if progress:
            progress(f"{options.quantity} sweep", i + 1, len(options.values))
    return points


def solve_point(out: Path, options: SweepOptions, value: float, neighbours: dict[str, Solution], *, fresh: bool,
                jobs: int = 1) -> Point:  # fmt: skip
    """PEA and SEA optima at one value, warm-started from `neighbours` (keyed "<actuator>-<cost>")."""
    folder = out / f"{options.quantity}={value:.6g}"
    params = params_at(options.quantity, value)
    problems = {f"{a}-{c}": Problem(a, c, params) for a in ACTUATORS for c in options.cost_fns}
    saved = {key: _load(folder / f"{p.name}.json") for key, p in problems.items()}
    todo = {key: p for key, p in problems.items() if saved[key] is None}
    solutions = {k: s for k, s in saved.items() if s is not None}
    if todo:
        warm = {p.name: [adapt(n.trajectory, n.problem.params.transmission.n_l, p, f"continuation[{key}]")
                         for nk, n in neighbours.items() if nk.split("-")[0] == p.actuator]
                for key, p in todo.items()}  # fmt: skip
        solver = options.solver if fresh else replace(options.solver, starts=options.warm_starts_only)
        solved = solve_many(list(todo.values()), solver, jobs=jobs, warm=warm)
        for key, p in todo.items():
            if p.name in solved:
                solved[p.name].save(folder)
                solutions[key] = solved[p.name]
    return Point(value, solutions)


def _load(path: Path) -> Solution | None:
    if not path.exists():
        return None
    try:
        return load(path)
    except SolutionFileError:
        return None


@dataclass(frozen=True)
class Crossover:
    cost_fn: str
    value: float | None  # None: no sign change in the range
    bracket: tuple[float, float] | None
    pea: dict[str, float] | None  # k, n, cost of both sides at the refined bracket's ends
    sea: dict[str, float] | None
    note: str


def crossovers(out: str | Path, options: SweepOptions, points: list[Point], *, jobs: int = 1,
               max_bisections: int = 6) -> list[Crossover]:  # fmt: skip
    """The PEA/SEA crossover of each cost function (bisection in log(value) between sign changes)."""
    result = []
    for c in options.cost_fns:
        diff = [(p, p.cost("pea", c) - p.cost("sea", c)) for p in points]
        valid = [(p, d) for p, d in diff if math.isfinite(d)]
        bracket = next(((a, b) for (a, da), (b, db) in itertools.pairwise(valid) if da * db < 0), None)
        if bracket is None:
            sign = "PEA cheaper" if valid and valid[0][1] < 0 else "SEA cheaper"
            note = f"no sign change over {len(valid)} converged points ({sign} throughout)"
            result.append(Crossover(c, None, None, None, None, note))
            continue
        lo, hi = bracket
        for _ in range(max_bisections):
            if hi.value / lo.value < 1 + options.crossover_rtol:
                break
            mid_value = math.sqrt(lo.value * hi.value)
            mid = solve_point(Path(out), options, mid_value, {**lo.solutions}, fresh=False, jobs=jobs)
            d_mid = mid.cost("pea", c) - mid.cost("sea", c)
            if not math.isfinite(d_mid):
                break
            if d_mid * (lo.cost("pea", c) - lo.cost("sea", c)) < 0:
                hi = mid
            else:
                lo = mid
        dl, dh = lo.cost("pea", c) - lo.cost("sea", c), hi.cost("pea", c) - hi.cost("sea", c)
        t = dl / (dl - dh)
        value = math.exp(math.log(lo.value) + t * (math.log(hi.value) - math.log(lo.value)))
        result.append(Crossover(c, value, (lo.value, hi.value), _design(lo, hi, "pea", c), _design(lo, hi, "sea", c),
                                "interpolated in log(value) between the refined bracket's ends"))  # fmt: skip
    return result


def _design(lo: Point, hi: Point, actuator: str, cost_fn: str) -> dict[str, float]:
    a, b = lo.solutions[f"{actuator}-{cost_fn}"], hi.solutions[f"{actuator}-{cost_fn}"]
    return {"k_lo": a.k, "n_lo": a.n, "cost_lo": a.cost, "k_hi": b.k, "n_hi": b.n, "cost_hi": b.cost}
