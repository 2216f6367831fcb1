"""Sweeps of the optimal costs of PEA and SEA along one design quantity, and the PEA/SEA crossover.

Quantities (QUANTITIES): n_l (the rotary-to-linear ratio [rad / l0], gearbox friction on), apex (the apex
height [l0]) and motor_mass (the motor's mass [kg], sized by the paper's regressions, `params.motor_params`).
Each point solves PEA and SEA for each cost function; a point is warm-started from the optima of the point
before it (continuation), and every `recheck_every`-th point (and the first) also runs the fresh cold
multistart, to catch a switch to another branch; then each optimum solved there is solved once more from
the point's other optima of its actuator (`fallbacks.chain_many`), as `mjhop reproduce` does. Results are
solution files under DIR/<quantity>=<value>/, written as they are solved: a sweep resumes where it stopped.

The crossover of a cost function is where the cheaper actuator changes between two points where it is
decided (`solution.cheaper`: two converged optima, or one side's feasible design below the other side's
optimum); it is refined by bisection in log(value) until the bracket is within `crossover_rtol`, and
interpolated where both ends are decided by optima.
"""

from __future__ import annotations

import concurrent.futures as cf
import itertools
import math
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from mjhop.executor import dask_client
from mjhop.model.params import (
    ACTUATORS,
    COST_FUNCTIONS,
    TRANSMISSIONS,
    HopperParams,
    ParameterError,
    motor_params,
    transmission,
)
from mjhop.model.problem import Problem
from mjhop.model.trajectory import Origin, Step
from mjhop.ocp.feasible import best_feasible
from mjhop.ocp.options import SolverOptions
from mjhop.ocp.search import adapt
from mjhop.ocp.tasks import open_pool
from mjhop.solution import Solution, SolutionFileError, cheaper, load
from mjhop.studies import pipeline
from mjhop.studies.pipeline import Workers
from mjhop.studies.store import Store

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
    descending: bool = False  # solve from the largest value down (continuation from that end)
    retry_unconverged: bool = False  # solve saved unconverged problems again (their attempt as one more guess)
    refine: bool = False  # re-integrate each point's optima, re-solve those that miss on a finer mesh (accuracy)

    def __post_init__(self) -> None:
        if self.quantity not in QUANTITIES:
            raise ParameterError(f"sweep quantity {self.quantity!r}: use one of {', '.join(QUANTITIES)}")
        if len(self.values) < 2 or any(not (math.isfinite(v) and v > 0) for v in self.values):
            raise ParameterError(f"sweep values {self.values}: need at least 2 positive numbers")
        unknown = set(self.cost_fns) - set(COST_FUNCTIONS)
        if unknown:
            raise ParameterError(f"unknown cost functions {sorted(unknown)}: use {', '.join(COST_FUNCTIONS)}")
        for value in self.values:  # every point's parameters are valid, before any point is solved
            try:
                params_at(self.quantity, value)
            except ParameterError as exc:
                raise ParameterError(f"sweep {self.quantity} = {value:g}: {exc}") from None


def log_points(lo: float, hi: float, count: int) -> tuple[float, ...]:
    """`count` log-spaced values from lo to hi (both included)."""
    if not (0 < lo < hi) or count < 2:
        raise ParameterError(f"sweep from {lo} to {hi} in {count} points: need 0 < from < to and at least 2 points")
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
        """The optimum's cost [m0 g l0]; nan where it did not converge."""
        s = self.solutions.get(f"{actuator}-{cost_fn}")
        return s.cost if s is not None and s.converged else math.nan

    def cheaper(self, cost_fn: str) -> tuple[str | None, str | None]:
        """(the cheaper actuator "PEA" | "SEA" | None, basis) as far as this point's solutions prove it
        (`solution.cheaper`: an unconverged side decides only by a feasible design below the other optimum)."""
        return cheaper(self.solutions.get(f"pea-{cost_fn}"), self.solutions.get(f"sea-{cost_fn}"))


def run(
    out: str | Path,
    options: SweepOptions,
    *,
    jobs: int = 1,
    executor: str = "local",
    address=None,
    progress: Callable[[str, int, int], None] | None = None,
) -> list[Point]:
    """Solve every point (resuming from `out`); returns the points in order of value.

    executor "local": `jobs` worker processes on this machine; "dask": the starts run on the Dask cluster at
    `address` ("tcp://host:8786", or a `dask.distributed.Client`).
    """
    out = Path(out)
    points: list[Point] = []
    previous: dict[str, Solution] = {}
    values = sorted(options.values, reverse=options.descending)
    cases = case_values(options.quantity).values()
    with starts_pool(executor, address, jobs) as pool:
        for i, value in enumerate(values):
            fresh = i % options.recheck_every == 0 or i == len(values) - 1 or any(math.isclose(value, c) for c in cases)
            point = solve_point(out, options, value, previous, fresh=fresh, pool=pool)
            points.append(point)
            previous = {k: s for k, s in point.solutions.items() if s.converged} or previous
            if progress:
                progress(f"{options.quantity} sweep", i + 1, len(values))
    return sorted(points, key=lambda p: p.value)


def case_values(quantity: str) -> dict[str, float]:
    """The paper's cases that lie on the swept line, {transmission case: value}: the geared transmissions on
    n_l, the paper's apex height (on the default transmission) on apex."""
    if quantity == "n_l":
        return {name: t.n_l for name, t in TRANSMISSIONS.items() if t.friction}
    if quantity == "apex":
        base = HopperParams()
        return {base.transmission.name: base.apex_height}
    return {}


def with_cases(values: tuple[float, ...], quantity: str) -> tuple[float, ...]:
    """`values` with the paper's cases on this line added, so the sweep passes through them."""
    extra = [v for v in case_values(quantity).values() if not any(math.isclose(v, w, rel_tol=1e-9) for w in values)]
    return tuple(sorted((*values, *extra)))


def case_agreement(points: list[Point], quantity: str, reference: str | Path) -> list[dict]:
    """The sweep against `mjhop reproduce`'s solutions in `reference` at the paper's cases on the line:
    one row per (case, actuator, cost function) found in both, with the relative cost difference."""
    rows = []
    for case, value in case_values(quantity).items():
        point = next((p for p in points if math.isclose(p.value, value, rel_tol=1e-9)), None)
        for key, mine in sorted((point.solutions if point else {}).items()):
            theirs = _load(Path(reference) / f"{case}-{key}.json")
            if theirs is None:
                continue
            both = mine.converged and theirs.converged
            rows.append(
                {
                    "case": case,
                    "value": value,
                    "problem": key,
                    "sweep": mine.cost,
                    "reproduce": theirs.cost,
                    "relative": mine.cost / theirs.cost - 1,
                    "converged": both,
                }
            )
    return rows


def load_points(out: str | Path, options: SweepOptions) -> list[Point]:
    """The points saved so far under `out`: the sweep's values (a point not yet solved has no solutions) and
    every other saved point of the quantity, such as a bisection's. Nothing is solved."""
    extra = [
        v
        for v in saved_values(out, options.quantity)
        if not any(math.isclose(v, w, rel_tol=1e-5) for w in options.values)
    ]
    points = []
    for value in sorted((*options.values, *extra)):
        saved = _saved(Path(out), options, value, options.cost_fns)[1]
        points.append(Point(value, {k: s for k, s in saved.items() if s is not None}))
    return points


def saved_values(out: str | Path, quantity: str) -> list[float]:
    """The values of the point folders <quantity>=<value> under `out`, in order."""
    return sorted(float(f.name.split("=", 1)[1]) for f in Path(out).glob(f"{quantity}=*") if f.is_dir())


def _saved(out: Path, options: SweepOptions, value: float, cost_fns: tuple[str, ...]):
    """(problems, saved solutions or None) of one point, keyed "<actuator>-<cost>". A saved unconverged
    solution comes as the cheapest feasible design among it and the point's saved optima
    (`feasible.best_feasible`; files from before that rule hold the attempt, which may not be a hop)."""
    params = params_at(options.quantity, value)
    problems = {f"{a}-{c}": Problem(a, c, params) for a in ACTUATORS for c in cost_fns}
    store = Store(_folder(out, options.quantity, value))
    saved = {key: store.load(p) for key, p in problems.items()}
    siblings = [s for s in saved.values() if s is not None and s.converged]
    return problems, {key: s if s is None else best_feasible(s, siblings) for key, s in saved.items()}


def _folder(out: Path, quantity: str, value: float) -> Path:
    return out / f"{quantity}={value:.6g}"


@contextmanager
def starts_pool(executor: str, address=None, jobs: int = 1) -> Iterator[cf.Executor | None]:
    """The executor the optimiser's starts run on, open for a whole sweep (None: in this process)."""
    if executor == "local":
        with open_pool(jobs) as pool:
            yield pool
        return
    if executor != "dask":
        raise ParameterError(f"executor {executor!r}: use local or dask")
    if address is None:
        raise ParameterError("executor dask needs an address (tcp://host:8786) or a dask.distributed.Client")
    client = dask_client(address)
    try:
        yield client.get_executor(pure=False)  # pure=True would merge tasks that dask tokenizes alike
    finally:
        if isinstance(address, str):
            client.close()


def solve_point(
    out: Path,
    options: SweepOptions,
    value: float,
    neighbours: dict[str, Solution],
    *,
    fresh: bool,
    pool: cf.Executor | None = None,
    cost_fns: tuple[str, ...] | None = None,
) -> Point:
    """PEA and SEA optima at one value, warm-started from `neighbours` (keyed "<actuator>-<cost>").

    cost_fns: the cost functions to solve here (default: the sweep's); a bisection needs only one.
    """
    store = Store(_folder(out, options.quantity, value))
    workers = Workers(pool)
    problems, saved = _saved(out, options, value, cost_fns or options.cost_fns)
    redo = {key for key, s in saved.items() if s is not None and not s.converged and options.retry_unconverged}
    todo = {key: p for key, p in problems.items() if saved[key] is None or key in redo}
    solutions = {k: s for k, s in saved.items() if s is not None}
    if todo:
        warm = {
            p.name: [
                adapt(n.trajectory, n.problem.params.transmission.n_l, p, Origin(Step.CONTINUATION, nk))
                for nk, n in neighbours.items()
                if nk.split("-")[0] == p.actuator
            ]
            for p in todo.values()
        }
        for key in redo:
            previous = saved[key].trajectory
            warm[problems[key].name].append(replace(previous, origin=previous.origin.then(Step.RETRY)))
        solver = options.solver if fresh else replace(options.solver, starts=options.warm_starts_only)
        solutions = pipeline.solve(store, todo, solutions, solver, workers, warm=warm)
        solutions = pipeline.chain(store, solutions, [key for key in todo if key in solutions], options.solver, workers)
    if options.refine:
        solutions, _ = pipeline.accurate(store, solutions, options.solver, Workers())
    return Point(value, solutions)


def chain_point(out: Path, options: SweepOptions, value: float, *, pool: cf.Executor | None = None) -> Point:
    """The chain pass (`fallbacks.chain_many`) over every converged optimum saved at one point, the cheaper
    optima saved in place: for points saved before `solve_point` chained what it solved (a resumed sweep
    loads those as they are). Nothing else is solved."""
    store = Store(_folder(out, options.quantity, value))
    saved = {k: s for k, s in _saved(out, options, value, options.cost_fns)[1].items() if s is not None}
    return Point(value, pipeline.chain(store, saved, list(saved), options.solver, Workers(pool)))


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
    bracket: tuple[float, float] | None  # refined by bisection
    pea: dict[str, float] | None  # k, n, cost of both sides at the refined bracket's ends
    sea: dict[str, float] | None
    note: str
    grid_bracket: tuple[float, float] | None = None  # the sweep's own points on either side
    basis: str = "optima"  # or "feasible design": an end's order rests on a bound, value is the bracket's middle


def crossovers(
    out: str | Path,
    options: SweepOptions,
    points: list[Point],
    *,
    jobs: int = 1,
    executor: str = "local",
    address=None,
    max_bisections: int = 6,
) -> list[Crossover]:
    """The PEA/SEA crossover of each cost function (bisection in log(value) between sign changes)."""
    with starts_pool(executor, address, jobs) as pool:
        return [_crossover(Path(out), options, points, c, pool, max_bisections) for c in options.cost_fns]


def _crossover(out: Path, options: SweepOptions, points: list[Point], c: str, pool, max_bisections: int) -> Crossover:
    decided = [(p, side) for p in points if (side := p.cheaper(c)[0]) is not None]
    bracket = next(((a, b) for (a, sa), (b, sb) in itertools.pairwise(decided) if sa != sb), None)
    if bracket is None:
        side = f"{decided[0][1]} cheaper there" if decided else "none decided"
        note = (
            f"no sign change over the {len(decided)} points where the cheaper actuator is decided ({side}); "
            f"{len(points) - len(decided)} points left out (an optimum unconverged or missing, and no feasible "
            "design that decides)"
        )
        return Crossover(c, None, None, None, None, note)
    lo, hi = bracket
    grid_bracket = (lo.value, hi.value)
    for _ in range(max_bisections):
        if hi.value / lo.value < 1 + options.crossover_rtol:
            break
        mid = solve_point(
            out, options, math.sqrt(lo.value * hi.value), {**lo.solutions}, fresh=False, pool=pool, cost_fns=(c,)
        )
        side = mid.cheaper(c)[0]
        if side is None:
            break
        lo, hi = (mid, hi) if side == lo.cheaper(c)[0] else (lo, mid)
    basis = "optima" if lo.cheaper(c)[1] == hi.cheaper(c)[1] == "optima" else "feasible design"
    if basis == "optima":
        dl, dh = lo.cost("pea", c) - lo.cost("sea", c), hi.cost("pea", c) - hi.cost("sea", c)
        t = dl / (dl - dh)
        value = math.exp(math.log(lo.value) + t * (math.log(hi.value) - math.log(lo.value)))
        note = "interpolated in log(value) between the refined bracket's ends"
    else:
        value = math.sqrt(lo.value * hi.value)
        note = "bracketed only: the order at an end rests on a feasible design (an upper bound on that side's optimum)"
    return Crossover(
        c, value, (lo.value, hi.value), _design(lo, hi, "pea", c), _design(lo, hi, "sea", c), note, grid_bracket, basis
    )


def _design(lo: Point, hi: Point, actuator: str, cost_fn: str) -> dict[str, float]:
    a, b = lo.solutions[f"{actuator}-{cost_fn}"], hi.solutions[f"{actuator}-{cost_fn}"]
    return {"k_lo": a.k, "n_lo": a.n, "cost_lo": a.cost, "k_hi": b.k, "n_hi": b.n, "cost_hi": b.cost}
