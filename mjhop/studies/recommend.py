"""Your own hopper end to end: a `Design` (SI units) solved for PEA and SEA with the study pipeline (multistart,
chain, accuracy check and refinement, MuJoCo validation), and the answer in SI units (`DesignAnswer`): per cost
function the cheaper actuator and by what margin, each optimum's spring stiffness [N/m], gear ratio, energy per
hop [J] and mean power [W], its loss breakdown [J], and its peak motor torque and speed against the datasheet's
limits; its robustness under the periodic hybrid LQR (a Monte Carlo of parameter errors); which inputs, if off by
10 %, could flip each recommendation (`recommendation_sensitivity`); the MJCF model of
every optimum.

Layout under OUT (resumable: a problem whose saved solution solves the same problem is not solved again):
    design.toml                          the design as read (the motor by K = k_T^2 / R and its speed in rad/s)
    <name>-<actuator>-<cost>.npz/.json   the optima (normalised units, `mjhop.solution`)
    checks.json, validation.json         their re-integration and one-hop MuJoCo replay (`studies.pipeline`)
    refinements.json                     the accuracy refinements tried, so a resume does not retry them
    models/<name>-<actuator>-<cost>.xml  the MJCF of each optimum
    design.json                          the answer in SI units (`mjhop.present.design_report` writes design.md)
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from mjhop.fileio import atomic_write_text, dumps
from mjhop.model.design import Design, design_to_dict, design_to_toml
from mjhop.model.dynamics import HybridModel, param_vector
from mjhop.model.params import ACTUATORS, ParameterError, Units
from mjhop.model.problem import Problem
from mjhop.model.trajectory import Origin, Step, Trajectory
from mjhop.ocp.options import SolverOptions
from mjhop.ocp.search import adapt, warm_guesses
from mjhop.ocp.sensitivity import NLP_PARAMETERS, SensitivityError, cost_gradient
from mjhop.ocp.solver import transcription
from mjhop.ocp.tasks import Progress, open_pool
from mjhop.sim.batch import StudyOptions
from mjhop.solution import Solution, cheaper, load
from mjhop.studies import pipeline
from mjhop.studies import robustness as rb
from mjhop.studies.pipeline import Workers
from mjhop.studies.store import Store
from mjhop.verify import accuracy, verdicts

ROBUSTNESS_SAMPLES = 100  # Monte Carlo draws per optimum under the LQR
ROBUSTNESS_HOPS = 20
ROBUSTNESS_OPTIONS = StudyOptions(mode="lqr", hops=ROBUSTNESS_HOPS)  # the design's Monte Carlo, before its step
ROBUSTNESS_NUMBERS = ("survival", "on_target_fall_steady", "apex_error_p95_steady", "cost_per_energy_increase_median")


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
    """The answer for a design: its optima in SI (by "<actuator>-<cost>"), the recommendation per cost function,
    the solutions they come from (normalised units), and per cost function which inputs could flip the
    recommendation (`recommendation_sensitivity`; or why that is not known), and each optimum's robustness
    under the LQR (`robustness_of`)."""

    design: Design
    optima: dict[str, OptimumSI]
    recommendations: tuple[Recommendation, ...]
    solutions: dict[str, Solution]
    sensitivity: dict[str, list[InputEffect] | str] = field(default_factory=dict)
    robustness: dict[str, dict] = field(default_factory=dict)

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
    robustness_samples: int = ROBUSTNESS_SAMPLES,
    library: dict[str, Solution] | None = None,
) -> DesignAnswer:
    """Solve (or resume) the design's problems in OUT, validate them, measure their robustness under the LQR
    (`robustness_samples` Monte Carlo draws; 0: none) and write the answer (module docstring).

    library: converged optima of other hoppers (normalised units, e.g. `models/optima`) whose motions start the
    multistart too (`library_guesses`): the basins an expensive study found carry over to another hopper; a
    library optimum of the very problem (`Problem.same_nlp`) is also solved again on its own grid
    (`pipeline.from_library`)."""
    if robustness_samples < 0:
        raise ParameterError(f"robustness_samples = {robustness_samples}: use 0 (none) or more")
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
        warm = {
            p.name: warm_guesses(p, existing, related_only=True) + library_guesses(p, library or {})
            for p in todo.values()
        }
        solutions = pipeline.solve(store, todo, existing, options, workers, warm=warm)
        solutions = pipeline.chain(store, solutions, [k for k in todo if k in solutions], options, workers)
        solutions = pipeline.feasible(store, solutions, solutions.values())
        solutions = pipeline.from_library(store, problems, solutions, library or {}, options, workers)
        solutions, checks = pipeline.accurate(store, solutions, options, workers, force=force)
        validation = pipeline.validate(store, solutions, workers, force=force)
    answer = replace(
        answer_of(design, solutions, checks, validation),
        sensitivity=recommendation_sensitivity(design, solutions),
        robustness=robustness_of(store, solutions, robustness_samples, progress),
    )
    _write_models(out / "models", solutions)
    atomic_write_text(out / "design.json", dumps(_jsonable(answer), indent=1))
    return answer


def library_guesses(problem: Problem, library: dict[str, Solution]) -> list[Trajectory]:
    """The library's converged optima of the problem's actuator and cost function, adapted as its guesses (the
    same overall ratio n where the gear ratio range allows, the motor's output force kept: `search.adapt`)."""
    return [
        adapt(s.trajectory, s.problem.params.transmission.n_l, problem, Origin(Step.WARM, f"library:{name}"))
        for name, s in sorted(library.items())
        if s.converged and s.problem.actuator == problem.actuator and s.problem.cost_fn == problem.cost_fn
    ]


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
    return DesignAnswer(design, optima, tuple(recs), dict(solutions))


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


# --- which input could flip the recommendation ----------------------------------------------------------------
# A local sensitivity from the optimiser's multipliers (`mjhop.ocp.sensitivity`, the envelope theorem), not a
# re-solve per input. For each SI input theta of the design file (masses, leg length, damping ratio, the motor's
# constant, inertia, torque and speed limits, the leg ratio, the friction law's number, the apex height), each
# optimum's energy per hop J = E(theta) J*(p(theta)), E = m0 g l0 the energy unit and p the NLP's normalised
# parameters, changes to first order by dJ/dln(theta) = (dE/dln theta) J* + E grad_p J* . dp/dln(theta)
# (dp/dln theta by central differences of the design's conversion). The gap between the dearer and the cheaper
# optimum closes at the relative error e = -gap / d(gap)/dln(theta): an input with |e| <= FLIP could flip the
# recommendation (to first order: past a few per cent an optimum may move to another basin, which only a re-solve
# shows). The box bounds (the ranges of k and n_r, the leg's travel) are held in normalised units.

INPUTS = (
    "body_mass_kg",
    "foot_mass_kg",
    "leg_length_m",
    "damping_ratio",
    "motor_constant_nm2_per_w",
    "rotor_inertia_kg_m2",
    "peak_torque_nm",
    "max_speed_rad_s",
    "leg_ratio_rad_per_m",
    "apex_height_m",
)
LAW_INPUT = {"paper": "efficiency_exponent", "efficiency": "efficiency", "coulomb": "friction_torque_nm"}
FLIP = 0.10  # the error a datasheet number may plausibly carry
_STEP = 1e-5  # relative step of the central differences of the conversion


@dataclass(frozen=True)
class InputEffect:
    """One input's effect on one cost function's recommendation. d_pea, d_sea: dJ/dln(theta) of each optimum
    [J per unit relative change]; flip_at: the relative error of the input that closes the gap (first order;
    its sign says the direction; inf where the gap does not move)."""

    input: str
    d_pea_j: float
    d_sea_j: float
    flip_at: float

    @property
    def could_flip(self) -> bool:
        return bool(abs(self.flip_at) <= FLIP)


def inputs_of(design: Design) -> tuple[str, ...]:
    """The SI inputs whose error is measured: the design's, and its friction law's number where it has one."""
    law = LAW_INPUT.get(design.friction)
    return (*INPUTS, law) if law else INPUTS


def energy_gradient(design: Design, solution: Solution, name: str, grad: dict[str, float]) -> float:
    """dJ/dln(theta) [J] of one optimum's energy per hop for the input `name` (module docstring)."""
    tc = transcription(solution.problem.actuator, solution.grid)
    p = solution.problem

    def at(factor: float) -> tuple[np.ndarray, float]:
        moved = replace(design, **{name: getattr(design, name) * factor})
        params = moved.params()  # its k and n_r entries do not count: the NLP's own k and n_r stand in for them
        return tc.parameters(params, p.cost_fn, sigma=solution.sigma, alpha=solution.alpha), moved.units.energy_j

    (p_hi, e_hi), (p_lo, e_lo) = at(1 + _STEP), at(1 - _STEP)
    dp = (p_hi - p_lo) / (2 * _STEP)
    de = (e_hi - e_lo) / (2 * _STEP)
    g = np.array([grad[n] for n in NLP_PARAMETERS])
    return float(de * solution.cost + design.units.energy_j * g @ dp)


def effects(design: Design, pea: Solution, sea: Solution) -> list[InputEffect]:
    """Each input's effect on the recommendation between two converged optima of one cost function, the inputs
    that flip it soonest first. Raises SensitivityError where an optimum's multipliers cannot be had."""
    gp, gs = cost_gradient(pea), cost_gradient(sea)
    gap = (sea.cost - pea.cost) * design.units.energy_j  # > 0: PEA cheaper
    out = []
    for name in inputs_of(design):
        dp, ds = energy_gradient(design, pea, name, gp), energy_gradient(design, sea, name, gs)
        slope = ds - dp
        flip = float(-gap / slope) if slope != 0 else math.inf
        out.append(InputEffect(name, dp, ds, flip))
    return sorted(out, key=lambda e: abs(e.flip_at))


def recommendation_sensitivity(design: Design, solutions: dict[str, Solution]) -> dict[str, list[InputEffect] | str]:
    """{cost function: the inputs' effects, or why there are none (an optimum unconverged or not re-solvable)}."""
    out: dict[str, list[InputEffect] | str] = {}
    for c in design.cost_functions:
        pea, sea = solutions.get(f"pea-{c}"), solutions.get(f"sea-{c}")
        if not (pea and sea and pea.converged and sea.converged):
            out[c] = "not both optima converged: no multipliers to differentiate"
            continue
        try:
            out[c] = effects(design, pea, sea)
        except SensitivityError as exc:
            out[c] = str(exc)
    return out


def robustness_of(
    store: Store, solutions: dict[str, Solution], samples: int, progress: Progress | None = None
) -> dict[str, dict]:
    """{key: the Monte Carlo's numbers (`robustness.summary`: ROBUSTNESS_NUMBERS)} of each converged optimum under
    the periodic hybrid LQR, `samples` draws of the default 5 % errors on k, zeta, m1, m2, j_rot, T_f (seed 0),
    ROBUSTNESS_HOPS hops, at the step that resolves the optimum's hop (`robustness.at_monte_carlo_step`: 1e-3 unless a
    grazing touchdown needs a finer one; "timestep" in the numbers); {"runs", "error"} where a draw leaves the
    parameters' allowed ranges. The runs are cached under OUT/robustness/<key> (fingerprinted by the optimum's
    content and the study's settings, the step included) and the steps in OUT/robustness-steps.json
    (`monte_carlo_step_computation`), so a resumed design does not run them again."""
    if samples == 0:
        return {}
    errors = rb.monte_carlo(samples, 0, rb.DEFAULT_SPREAD)
    converged = {key: sol for key, sol in solutions.items() if sol.converged}
    steps = store.cached(
        "robustness-steps.json",
        converged,
        _monte_carlo_step,
        "Monte Carlo step",
        computation=monte_carlo_step_computation(),
        progress=progress,
    )
    out = {}
    for key, sol in converged.items():
        cache = store.folder / "robustness" / key
        try:
            at_step = replace(ROBUSTNESS_OPTIONS, timestep=steps[key]["timestep"])
            runs = rb.run_study(store.path(sol.problem), errors, at_step, cache, progress=progress)
        except ParameterError as exc:  # a draw outside what the model allows (a k at the top of its range, + 5 %)
            out[key] = {"runs": samples, "error": str(exc)}
            continue
        numbers = rb.summary(runs, sol, ROBUSTNESS_HOPS)
        out[key] = {name: numbers[name] for name in ROBUSTNESS_NUMBERS} | {
            "runs": samples,
            "timestep": at_step.timestep,
        }
    return out


def monte_carlo_step_computation() -> str:
    """What a cached Monte Carlo step was picked by: the rule and the LQR's code and weights it ran
    (`robustness.at_monte_carlo_step`), so a changed rule or controller picks it again."""
    from mjhop.sim.lqr import Weights

    return (
        f"robustness.at_monte_carlo_step({rb.MONTE_CARLO_STEP_RULE}; lqr {rb.controller_fingerprint('lqr')}; "
        f"{Weights()})"
    )


def _monte_carlo_step(path: str) -> dict:
    """{"timestep": the step of the optimum's Monte Carlo under the LQR at its default weight} [time]."""
    return {"timestep": rb.at_monte_carlo_step(load(path), ROBUSTNESS_OPTIONS).timestep}


def _write_models(folder: Path, solutions: dict[str, Solution]) -> None:
    from mjhop.sim.mjcf import build_spec

    folder.mkdir(parents=True, exist_ok=True)
    for sol in solutions.values():
        atomic_write_text(folder / f"{sol.name}.xml", build_spec(sol.problem.actuator, sol.params).to_xml())


def _jsonable(answer: DesignAnswer) -> dict:
    return {
        "design": design_to_dict(answer.design),
        "optima": {k: asdict(o) for k, o in answer.optima.items()},
        "recommendations": [asdict(r) for r in answer.recommendations],
        "sensitivity": {
            c: effs if isinstance(effs, str) else [{**asdict(e), "could_flip": e.could_flip} for e in effs]
            for c, effs in answer.sensitivity.items()
        },
        "robustness": answer.robustness,
        "complete": answer.complete,
    }
