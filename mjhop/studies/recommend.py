"""Your own hopper end to end: a `Design` (SI units) solved for PEA and SEA with the study pipeline (multistart,
chain, accuracy check and refinement, MuJoCo validation), and the answer in SI units (`DesignAnswer`): per cost
function the cheaper actuator and by what margin, each optimum's spring stiffness [N/m], gear ratio, energy per
hop [J] and mean power [W], its loss breakdown [J], and its peak motor torque and speed against the datasheet's
limits; the MJCF model of every optimum.

Layout under OUT (resumable: a problem whose saved solution solves the same problem is not solved again):
    design.toml                          the design as read (the motor by K = k_T^2 / R and its speed in rad/s)
    <name>-<actuator>-<cost>.npz/.json   the optima (normalised units, `mjhop.solution`)
    checks.json, validation.json         their re-integration and one-hop MuJoCo replay (`studies.pipeline`)
    models/<name>-<actuator>-<cost>.xml  the MJCF of each optimum
    design.json, design.md               the answer in SI units
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from mjhop.fileio import atomic_write_text, dumps
from mjhop.model.design import Design, design_to_toml
from mjhop.model.dynamics import HybridModel, param_vector
from mjhop.model.params import ACTUATORS, Units
from mjhop.model.problem import Problem
from mjhop.ocp.options import SolverOptions
from mjhop.ocp.search import warm_guesses
from mjhop.ocp.tasks import Progress, open_pool
from mjhop.solution import Solution, cheaper
from mjhop.studies import pipeline
from mjhop.studies.pipeline import Workers
from mjhop.studies.store import Store
from mjhop.verify import accuracy, verdicts

COST_NAMES = {"mech": "positive motor work", "therm": "copper loss", "el": "positive electrical energy"}


@dataclass(frozen=True)
class OptimumSI:
    """One optimum in SI units. energy_per_hop_j: the cost function's value over one hop [J]; mean_power_w: that
    energy over the hop's period [W]; losses_j: where the motor's net work went over one hop (damping, gear
    friction, touchdown impact) and the copper loss [J]; peak_*: the largest |T_m| [N m] and |omega_m| [rad/s]
    of the hop, with the datasheet's limits beside them; at_bound: which of k and the gear ratio sit at an end of
    the design file's range (the range, not the physics, chose them: widen it to see the optimum)."""

    problem: str
    actuator: str
    cost_fn: str
    converged: bool
    accurate: bool
    mujoco_apex_error: float
    energy_per_hop_j: float
    mean_power_w: float
    period_s: float
    k_n_per_m: float
    gear_ratio: float
    overall_ratio_rad_per_m: float
    at_bound: tuple[str, ...]
    losses_j: dict[str, float]
    peak_torque_nm: float
    torque_limit_nm: float
    peak_speed_rad_s: float
    speed_limit_rad_s: float


@dataclass(frozen=True)
class Recommendation:
    """The cheaper actuator for one cost function: `actuator` None where the solutions do not decide it; margin:
    the dearer optimum's energy over the cheaper one's, minus 1; basis: 'optima' or 'feasible design' (an
    unconverged side's feasible design, an upper bound on its optimum, below the other side's optimum)."""

    cost_fn: str
    actuator: str | None
    margin: float
    basis: str | None


@dataclass(frozen=True)
class DesignAnswer:
    design: Design
    optima: dict[str, OptimumSI]
    recommendations: tuple[Recommendation, ...]

    @property
    def complete(self) -> bool:
        """Every optimum converged, accurate (its re-integration) and confirmed by MuJoCo (one open-loop hop's apex
        within `verdicts.REPLAY`), and every recommendation decided."""
        confirmed = all(abs(o.mujoco_apex_error) <= verdicts.REPLAY["apex"] for o in self.optima.values())
        settled = all(o.converged and o.accurate for o in self.optima.values())
        return confirmed and settled and all(r.actuator is not None for r in self.recommendations)


def problems_of(design: Design) -> dict[str, Problem]:
    """{"<actuator>-<cost>": Problem} of the design: PEA and SEA for each cost function it asks for."""
    params = design.params()
    return {f"{a}-{c}": Problem(a, c, params) for a in ACTUATORS for c in design.cost_functions}


def run(
    design: Design,
    out: Path,
    *,
    options: SolverOptions | None = None,
    jobs: int = 1,
    progress: Progress | None = None,
    force: bool = False,
) -> DesignAnswer:
    """Solve (or resume) the design's problems in OUT, validate them and write the answer (module docstring)."""
    options = options or SolverOptions()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "design.toml", design_to_toml(design, "the design as mjhop read it (SI units)"))
    store = Store(out)
    problems = problems_of(design)
    with open_pool(jobs) as pool:
        workers = Workers(pool, progress)
        existing = {} if force else store.load_all(problems)
        todo = {key: p for key, p in problems.items() if key not in existing}
        warm = {p.name: warm_guesses(p, existing, related_only=True) for p in todo.values()}
        solutions = pipeline.solve(store, todo, existing, options, workers, warm=warm)
        solutions = pipeline.chain(store, solutions, [k for k in todo if k in solutions], options, workers)
        solutions = pipeline.feasible(store, solutions, solutions.values())
        solutions, checks = pipeline.accurate(store, solutions, options, workers, force=force)
        validation = pipeline.validate(store, solutions, workers, force=force)
    answer = answer_of(design, solutions, checks, validation)
    _write_models(out / "models", solutions)
    atomic_write_text(out / "design.json", dumps(_jsonable(answer), indent=1))
    atomic_write_text(out / "design.md", markdown(answer))
    return answer


def answer_of(
    design: Design, solutions: dict[str, Solution], checks: dict[str, dict], validation: dict[str, dict]
) -> DesignAnswer:
    """The SI answer from the solved problems (by "<actuator>-<cost>"), their checks and MuJoCo replays."""
    u = design.units
    optima = {}
    for key, sol in solutions.items():
        apex = validation.get(key, {}).get("native", {}).get("apex_error", math.nan)
        optima[key] = optimum_si(sol, u, accurate=accuracy.miss(checks.get(key, {})) < 1, mujoco_apex_error=apex)
    recs = []
    for c in design.cost_functions:
        pea, sea = solutions.get(f"pea-{c}"), solutions.get(f"sea-{c}")
        side, basis = cheaper(pea, sea)
        margin = math.nan
        if side is not None:
            lo, hi = (pea, sea) if side == "PEA" else (sea, pea)
            margin = hi.cost / lo.cost - 1
        recs.append(Recommendation(c, side, margin, basis))
    return DesignAnswer(design, optima, tuple(recs))


def optimum_si(sol: Solution, units: Units, *, accurate: bool, mujoco_apex_error: float) -> OptimumSI:
    """One solution's numbers in SI units (`units`: the design's scale)."""
    u, p = units, sol.params
    period_s = sol.period * u.time_s
    energy = sol.cost * u.energy_j
    books = sol.breakdown
    return OptimumSI(
        problem=sol.name,
        actuator=sol.problem.actuator,
        cost_fn=sol.problem.cost_fn,
        converged=sol.converged,
        accurate=accurate,
        mujoco_apex_error=mujoco_apex_error,
        energy_per_hop_j=energy,
        mean_power_w=energy / period_s,
        period_s=period_s,
        k_n_per_m=sol.k * u.stiffness_n_per_m,
        gear_ratio=sol.n_r,
        overall_ratio_rad_per_m=sol.n / u.l0,
        at_bound=_at_bound(sol),
        losses_j={name: getattr(books, name) * u.energy_j for name in ("damping", "friction", "impact", "thermal")},
        peak_torque_nm=float(np.max(np.abs(sol.trajectory.control_T))) * u.energy_j,
        torque_limit_nm=p.T_mmax * u.energy_j,
        peak_speed_rad_s=peak_motor_speed(sol) * u.angular_speed_rad_s,
        speed_limit_rad_s=p.omega_mmax * u.angular_speed_rad_s,
    )


def _at_bound(sol: Solution, rtol: float = 1e-6) -> tuple[str, ...]:
    bd = sol.problem.params.bounds
    out = []
    for name, value, (lo, hi) in (("k", sol.k, bd.k), ("gear ratio", sol.n_r, bd.n_r)):
        if value <= lo * (1 + rtol) or value >= hi * (1 - rtol):
            out.append(name)
    return tuple(out)


def peak_motor_speed(sol: Solution) -> float:
    """The largest |omega_m| over the hop's collocation states [rad / time] (the model's own motor speed)."""
    model = HybridModel(sol.problem.actuator)
    p = param_vector(sol.params)
    peak = 0.0
    for ph, arr in enumerate(sol.trajectory.phases):
        omega = model.omega_stance if ph == 1 else model.omega_flight
        speeds = omega.map(len(arr.tau))(arr.x.T, 0.0, p)
        peak = max(peak, float(np.max(np.abs(np.asarray(speeds)))))
    return peak


def markdown(answer: DesignAnswer) -> str:
    """design.md: the recommendation, then each optimum's numbers, in SI units."""
    d = answer.design
    lines = [
        f"# PEA or SEA for {d.name}",
        "",
        f"{d.body_mass_kg:g} kg body, {d.foot_mass_kg:g} kg foot, leg {d.leg_length_m:g} m, apex {d.apex_height_m:g} m;"
        f" motor K = {d.motor_constant_nm2_per_w:.4g} N^2 m^2/W, peak torque {d.peak_torque_nm:g} N m, speed limit "
        f"{d.max_speed_rad_s:.4g} rad/s ({d.motor_source or 'no source given'}); leg ratio "
        f"{d.leg_ratio_rad_per_m:g} rad/m, gear ratios {d.gear_ratio_range[0]:g}-{d.gear_ratio_range[1]:g}, "
        f"friction: {d.friction}.",
        "",
        "## Recommendation",
        "",
        "| cost function | cheaper | margin | on the basis of |",
        "|---|---|---|---|",
    ]
    for r in answer.recommendations:
        side = r.actuator or "undecided"
        margin = f"{r.margin:+.1%}" if math.isfinite(r.margin) else "-"
        lines.append(f"| {r.cost_fn} ({COST_NAMES[r.cost_fn]}) | {side} | {margin} | {r.basis or '-'} |")
    lines += [
        "",
        "Margin: the other actuator's optimal energy per hop over the cheaper one's, minus 1.",
        "",
        "## The optima",
        "",
        "| optimum | converged | accurate | MuJoCo apex err | energy/hop [J] | mean power [W] | period [s] | k [N/m] "
        "| gear ratio | n [rad/m] | peak torque / limit [N m] | peak speed / limit [rad/s] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for o in answer.optima.values():
        lines.append(
            f"| {o.problem} | {'yes' if o.converged else '**no**'} | {'yes' if o.accurate else '**no**'} | "
            f"{o.mujoco_apex_error:+.2%} | {o.energy_per_hop_j:.4g} | {o.mean_power_w:.4g} | {o.period_s:.3f} | "
            f"{o.k_n_per_m:.4g}{_bound_mark(o, 'k')} | {o.gear_ratio:.4g}{_bound_mark(o, 'gear ratio')} | "
            f"{o.overall_ratio_rad_per_m:.4g} | "
            f"{o.peak_torque_nm:.3g} / {o.torque_limit_nm:.3g} | {o.peak_speed_rad_s:.4g} / {o.speed_limit_rad_s:.4g} |"
        )
    lines += [
        "",
        "## Where the energy goes (per hop) [J]",
        "",
        "| optimum | damping | gear friction | impact | copper loss |",
    ]
    lines.append("|---|---|---|---|---|")
    for o in answer.optima.values():
        lj = o.losses_j
        lines.append(
            f"| {o.problem} | {lj['damping']:.4g} | {lj['friction']:.4g} | {lj['impact']:.4g} | {lj['thermal']:.4g} |"
        )
    limit = verdicts.REINTEGRATION
    lines += [
        "",
        f"Accurate: the optimum's re-integration meets apex {limit['apex']:.0e} and cost {limit['cost']:.0e} "
        "(`mjhop.verify.verdicts.REINTEGRATION`). MuJoCo apex err: one open-loop hop of the MJCF model "
        "(models/) against the optimum's apex. An optimum that did not converge is never an optimum: its row is "
        "the best design found, and a recommendation resting on it says so. (bound): the value sits at an end of "
        "the design file's range, which then chose it; widen the range to see the optimum.",
        "",
    ]
    return "\n".join(lines)


def _bound_mark(o: OptimumSI, name: str) -> str:
    return " (bound)" if name in o.at_bound else ""


def _write_models(folder: Path, solutions: dict[str, Solution]) -> None:
    from mjhop.sim.mjcf import build_spec

    folder.mkdir(parents=True, exist_ok=True)
    for sol in solutions.values():
        atomic_write_text(folder / f"{sol.name}.xml", build_spec(sol.problem.actuator, sol.params).to_xml())


def _jsonable(answer: DesignAnswer) -> dict:
    from mjhop.model.design import design_to_dict

    return {
        "design": design_to_dict(answer.design),
        "optima": {k: asdict(o) for k, o in answer.optima.items()},
        "recommendations": [asdict(r) for r in answer.recommendations],
        "complete": answer.complete,
    }
