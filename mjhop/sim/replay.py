"""Open-loop replay of an optimum in MuJoCo, hop by hop, next to the optimiser's numbers.

The run starts from the optimum's apex state at t = 0 and applies its T_m(t) exactly as optimised (piecewise
linear, evaluated at each step's midpoint), repeated with the optimised period for N hops: on the clock,
never re-indexed at simulated events, so timing errors show up. The time step is the requested one, or less
where the actuation needs it (`mjhop.sim.actuation.stable_timestep`), shortened further so a hop is a whole
number of steps.

Hop h is the clock window [h T, (h + 1) T]. Per hop: touchdown and lift-off (the foot point crossing the
floor), touchdown foot velocity d/dt (y - l), the apex after lift-off (the body's upward velocity crossing
zero; it may fall just after the window), the exact C_mech, C_therm, C_el of the window from the simulated
T_m and omega_m, the energy books, and the state's distance from the optimum's apex state at the window's
end (`clock_error`; its ratio from hop to hop is the open-loop growth). Times are from the hop's start.

MuJoCo's contact is soft: under the stance load the foot sinks about 4e-4 l0 and the contact gives back
about a tenth of the touchdown loss as the load falls. So the books split the contact's work into the
touchdown loss (touchdown until the foot has stopped: the optimiser's impact 0.5 m_eff v^2) and the
stance contact work (the rest); `impact` in the books is their sum.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import mujoco
import numpy as np

from mjhop.fileio import jsonable
from mjhop.model.costs import EnergyBooks
from mjhop.model.dynamics import PAPER_ALPHA
from mjhop.model.params import ParameterError
from mjhop.sim import actuation
from mjhop.sim.energy import books, books_against_optimiser, costs
from mjhop.sim.mjcf import SimOptions, set_state
from mjhop.sim.steplimits import check_step
from mjhop.sim.trace import Trace, record
from mjhop.solution import Solution

APEX_MARGIN = 0.25  # extra simulated time after the last hop [periods], to find a late apex


@dataclass(frozen=True)
class ReplayOptions:
    """hops to replay; actuation form ("callback" or "native"); simulation options; friction sharpness."""

    hops: int = 1
    form: str = "callback"
    sim: SimOptions = field(default_factory=SimOptions)
    alpha: float = PAPER_ALPHA

    def __post_init__(self) -> None:
        if self.hops < 1:
            raise ParameterError(f"ReplayOptions.hops = {self.hops}: replay at least 1 hop")
        if self.form not in actuation.FORMS:
            raise ParameterError(f"ReplayOptions.form {self.form!r}: use one of {', '.join(actuation.FORMS)}")


@dataclass(frozen=True)
class HopReport:
    """One simulated hop (times from the hop's start on the clock, energies in m0 g l0)."""

    index: int
    apex_height: float
    period: float  # time from the previous apex (the initial state for hop 0)
    touchdown_time: float
    liftoff_time: float
    touchdown_foot_velocity: float
    costs: dict[str, float]
    books: EnergyBooks
    clock_error: float  # inf-norm distance of the state at (h + 1) T from the optimum's apex state
    max_height_error: float  # max |y_sim - y_opt| over the window [l0]
    touchdown_loss: float  # contact loss from touchdown until the foot has stopped (the optimiser's impact)
    stance_contact_work: float  # the soft contact's net work over the rest of the hop (it returns energy)


@dataclass(frozen=True)
class OptimiserValues:
    """The optimiser's values the replay is compared with."""

    apex_height: float
    period: float
    touchdown_time: float
    liftoff_time: float
    touchdown_foot_velocity: float
    costs: dict[str, float]  # exact (unsmoothed) costs of the optimised trajectory


@dataclass(frozen=True)
class ReplayResult:
    name: str
    cost_fn: str
    form: str
    timestep: float
    optimiser: OptimiserValues
    hops: tuple[HopReport, ...]
    failure: str  # "" when every requested hop completed
    warnings: tuple[str, ...]
    steps: int
    wall_s: float
    opt_books: EnergyBooks
    trace: Trace = field(repr=False, compare=False)

    @property
    def ok(self) -> bool:
        return not self.failure

    @property
    def growth_per_hop(self) -> float:
        """Geometric mean of clock_error(h+1) / clock_error(h); nan for fewer than 2 hops."""
        if len(self.hops) < 2 or self.hops[0].clock_error <= 0:
            return float("nan")
        return (self.hops[-1].clock_error / self.hops[0].clock_error) ** (1.0 / (len(self.hops) - 1))

    def summary(self) -> dict[str, Any]:
        """JSON-ready: the first hop's numbers at the top level, every hop under "hops"."""
        ref = self.optimiser
        first = self.hops[0] if self.hops else None
        cost_opt = ref.costs[self.cost_fn]
        out: dict[str, Any] = {
            "name": self.name,
            "actuation": self.form,
            "timestep": self.timestep,
            "ok": self.ok,
            "failure": self.failure,
            "warnings": list(self.warnings),
            "hops_completed": len(self.hops),
            "steps": self.steps,
            "wall_s": self.wall_s,
            "steps_per_s": self.steps / max(self.wall_s, 1e-12),
            "cost_opt": cost_opt,
            "apex_height_opt": ref.apex_height,
            "period_opt": ref.period,
            "touchdown_foot_velocity_opt": ref.touchdown_foot_velocity,
            "growth_per_hop": self.growth_per_hop,
        }
        if first is not None:
            out.update(
                apex_height=first.apex_height,
                apex_error=(first.apex_height - ref.apex_height) / ref.apex_height,
                period=first.period,
                touchdown_time=first.touchdown_time,
                liftoff_time=first.liftoff_time,
                touchdown_foot_velocity=first.touchdown_foot_velocity,
                cost_sim=first.costs[self.cost_fn],
                cost_rel_error=(first.costs[self.cost_fn] - cost_opt) / cost_opt,
                costs_sim=first.costs,
                costs_opt=ref.costs,
                energy_residual=first.books.residual_rel,
                books=first.books.to_dict(),
                books_vs_optimiser=books_against_optimiser(first.books, self.opt_books),
                touchdown_loss=first.touchdown_loss,
                touchdown_loss_opt=self.opt_books.impact,
                stance_contact_work=first.stance_contact_work,
            )
        out["hops"] = [_hop_dict(h, ref) for h in self.hops]
        return jsonable(out)


def optimiser_values(solution: Solution) -> OptimiserValues:
    bounds = solution.phase_bounds()
    x_td = solution.trajectory.phases[0].x[-1]
    nq = len(x_td) // 2
    return OptimiserValues(
        solution.problem.params.apex_height,
        solution.period,
        float(bounds[1]),
        float(bounds[2]),
        float(x_td[nq] - x_td[nq + 1]),
        dict(solution.costs_exact),
    )


def replay_sim(solution: Solution, options: ReplayOptions) -> tuple[SimOptions, int]:
    """(the simulation options a replay runs with, its steps per hop): the step that `options.form`'s actuation
    allows (`actuation.stable_timestep`), shortened so a hop is a whole number of steps. Raises ParameterError
    where that step is above the design's `steplimits.spring_step_limit`, where MuJoCo's step diverges."""
    dt = actuation.stable_timestep(solution.params, options.form, options.sim.timestep, options.alpha)
    per_hop = math.ceil(solution.period / dt - 1e-9)
    sim = replace(options.sim, timestep=solution.period / per_hop)
    check_step(solution.problem.actuator, solution.params, sim.timestep, sim.integrator)
    return sim, per_hop


def replay(solution: Solution, options: ReplayOptions | None = None) -> ReplayResult:
    """Replay `solution` open loop in MuJoCo for options.hops hops (see module doc)."""
    opt = options or ReplayOptions()
    actuator, params = solution.problem.actuator, solution.params
    period = solution.period
    sim, per_hop = replay_sim(solution, opt)
    model = actuation.stable_model(actuator, params, opt.form, sim, opt.alpha)
    data = mujoco.MjData(model)
    x_apex = solution.trajectory.phases[0].x[0]
    set_state(model, data, actuator, x_apex)
    steps = opt.hops * per_hop + math.ceil(APEX_MARGIN * per_hop)
    t_mid = (np.arange(steps) + 0.5) * sim.timestep
    schedule = solution.torque(np.mod(t_mid, period))
    t0 = time.perf_counter()
    with actuation.installed(params, opt.form, opt.alpha):
        trace = record(model, data, actuator, steps, lambda i, d: schedule[i])
    wall = time.perf_counter() - t0
    hops, failure = _analyse(trace, solution, per_hop, opt.hops, x_apex)
    return ReplayResult(
        solution.name,
        solution.problem.cost_fn,
        opt.form,
        sim.timestep,
        optimiser_values(solution),
        tuple(hops),
        failure or trace.failure,
        trace.warnings,
        trace.steps,
        wall,
        solution.breakdown,
        trace,
    )


def _analyse(trace: Trace, solution: Solution, per_hop: int, n_hops: int, x_apex: np.ndarray):
    K = solution.problem.params.K
    fh, fv = trace.foot_height(), trace.foot_velocity()
    yd = trace.qvel[:, 0]
    period = solution.period
    unified = solution.unified()
    hops: list[HopReport] = []
    last_apex = 0.0
    for h in range(n_hops):
        a, b = h * per_hop, (h + 1) * per_hop
        if b > trace.steps:
            return hops, trace.failure or f"hop {h}: the run stopped at t = {trace.t[-1]:.4f}"
        td = _crossing(fh, a + 1, b + 1, downward=True)
        if td is None:
            return hops, f"hop {h}: no touchdown within the hop"
        lo = _crossing(fh, int(td) + 1, b + 1, downward=False)
        if lo is None:
            return hops, f"hop {h}: no lift-off within the hop (the hopper stays on the ground)"
        ap = _crossing(yd, int(lo) + 1, len(yd), downward=True)
        if ap is None:
            return hops, f"hop {h}: no apex after lift-off"
        j = int(ap)
        apex_t = trace.t[j - 1] + (ap - (j - 1)) * trace.timestep
        apex_y = trace.qpos[j - 1, 0] + 0.5 * yd[j - 1] * (ap - (j - 1)) * trace.timestep
        i_td = int(td)
        settle = _settled(fv, i_td, b)
        contact_loss = books(trace, K, i_td - 1, settle).impact
        hop_books = books(trace, K, a, b)
        state_end = np.concatenate([trace.qpos[b], trace.qvel[b]])
        y_opt = np.interp(trace.t[a : b + 1] - h * period, unified["t"], unified["x"][:, 0])
        hops.append(
            HopReport(
                h,
                float(apex_y),
                float(apex_t - last_apex),
                _time(trace, td) - h * period,
                _time(trace, lo) - h * period,
                float(fv[i_td - 1]),
                costs(trace, K, a, b),
                hop_books,
                float(np.max(np.abs(state_end - x_apex))),
                float(np.max(np.abs(trace.qpos[a : b + 1, 0] - y_opt))),
                contact_loss,
                contact_loss - hop_books.impact,
            )
        )
        last_apex = apex_t
    return hops, ""


def _settled(foot_velocity: np.ndarray, touchdown: int, stop: int) -> int:
    """First state after `touchdown` where the foot moves at under 2 % of its touchdown speed."""
    slow = np.flatnonzero(np.abs(foot_velocity[touchdown:stop]) < 0.02 * abs(foot_velocity[touchdown - 1]))
    return touchdown + (int(slow[0]) if len(slow) else stop - touchdown) + 1


def _crossing(signal: np.ndarray, start: int, stop: int, *, downward: bool) -> float | None:
    """Fractional index in [start - 1, stop) where `signal` first crosses 0 (down: from > 0 to <= 0)."""
    s = signal[start - 1 : stop]
    hits = np.flatnonzero((s[:-1] > 0) & (s[1:] <= 0)) if downward else np.flatnonzero((s[:-1] <= 0) & (s[1:] > 0))
    if len(hits) == 0:
        return None
    k = int(hits[0])
    frac = s[k] / (s[k] - s[k + 1]) if s[k] != s[k + 1] else 0.0
    return start - 1 + k + frac if frac < 1.0 else float(start + k)


def _time(trace: Trace, index: float) -> float:
    return float(trace.t[0] + index * trace.timestep)


def _hop_dict(hop: HopReport, ref: OptimiserValues) -> dict[str, Any]:
    d = asdict(hop)
    d["apex_error"] = (hop.apex_height - ref.apex_height) / ref.apex_height
    d["cost_rel_errors"] = {k: (hop.costs[k] - v) / v if v else float("nan") for k, v in ref.costs.items()}
    return d
