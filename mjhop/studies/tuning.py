"""The LQR's weight scale, picked per optimum: a short Monte Carlo of its own draws per candidate scale, and the
rule that picks among them (`WeightTuning`); the robustness study records the choice in each row."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from mjhop.model.params import ParameterError
from mjhop.sim.batch import StudyOptions, simulate
from mjhop.solution import Solution
from mjhop.studies.robustness import (
    DEFAULT_SPREAD,
    MAX_HALVINGS,
    NOMINAL_TIMESTEP,
    ON_TARGET_GOAL,
    RESOLUTION,
    RESOLUTION_HOPS,
    measurement_fingerprint,
    monte_carlo,
    resolved_nominal,
    summary,
)
from mjhop.studies.stability import CLOSED_LOOP_TIMESTEP, closed_loop_map
from mjhop.verify.verdicts import ROBUSTNESS, cost_increase_key

NOMINAL_COST_RATIO = ROBUSTNESS["nominal_cost_ratio"]  # the nominal per-hop cost's bound, x the optimiser's
MAX_MULTIPLIER = ROBUSTNESS["multiplier"]  # the closed loop's largest return-map multiplier, at most
COST_INCREASE = ROBUSTNESS["cost_increase"]  # the Monte Carlo's median cost-per-energy increase, at most
COST_INCREASE_MECH = ROBUSTNESS["cost_increase_mech"]  # the same for a C_mech optimum
NOMINAL_CHECK = (
    f"at the resolving step from check_timestep: resolution {RESOLUTION:g}, at most {MAX_HALVINGS} halvings, "
    f"{RESOLUTION_HOPS} hops"
)
"""How a scale's nominal hop is judged (`robustness.resolved_nominal`), recorded with the settings so that a row
judged otherwise is tuned again."""


@dataclass(frozen=True)
class WeightTuning:
    """How a study picks the LQR's weight scale (`lqr.Weights.scale`) per optimum: a Monte Carlo of `samples`
    draws of DEFAULT_SPREAD with its own `seed` (not the reported study's, so the reported numbers are not
    fitted to the draws they report), `hops` hops, per scale in `scales` (the first is the default). The
    draws must tell a share on target of 95 % from one of 100 %: on 40 draws frictionless-sea-mech at scale 1
    was 100 % on target and 94 % on the study's 1000; 200 draws put the standard error near 1.5 points.

    A scale meets the tuning's goals when it puts at least ON_TARGET_GOAL of the runs on target (hops 3-H, 5 % of
    the fall height), the runs' median cost per unit of fall energy rises over the optimum's by at most
    `cost_increase_limit` (`cost_increase_limit_mech` for a C_mech optimum), its nominal hop costs at most
    `cost_limit` times the optimiser's, and the closed loop's largest return-map multiplier (MuJoCo, nominal) is at
    most `max_multiplier`: the four checks of `verdicts.ROBUSTNESS` that the weight decides, the Monte Carlo at the
    options' step (`robustness.MONTE_CARLO_TIMESTEP` in the study, 1e-3, whatever the step its reported Monte Carlo
    runs at, `robustness.monte_carlo_step`: the tuning tries up to eight scales, and a grazing optimum's resolving
    step would cost each of them 16x), the nominal hop at the step that resolves it, as the study checks it
    (`robustness.resolved_nominal` from `check_timestep`, the study's `robustness.NOMINAL_TIMESTEP`: at 1e-3,
    ballscrew-pea-therm's nominal hop at scale 1 costs 1.099x the optimiser's, at 2.5e-4 1.008x, at 1.25e-4 1.003x;
    frictionless-pea-therm's grazing touchdown needs 6.25e-5, and judged at 2.5e-4 its scale 10 cost 1.08x, which
    the step made, not the weight), the multiplier at `multiplier_timestep` (the study's
    `stability.CLOSED_LOOP_TIMESTEP`, where MuJoCo's hop map is smooth over the difference step). The default is
    kept when it meets them; otherwise the first scale in `scales` that does; where none does, the scale with the
    most runs on target among those whose nominal hop costs at most `cost_limit` times the optimiser's, if it beats
    the default by at least `margin`. The weight trades cost for robustness (docs/robustness/lqr_tradeoff.md): a
    stiffer LQR holds the apex closer and damps the hop-to-hop modes harder where the proportional LQR leaves them
    slow, and fights the feed-forward harder wherever the simulation differs from the design model, which the cost
    goals keep from eating the optimum's saving.

    The scales run from the default outwards, the lighter first, because the cost rises with the scale while
    the multiplier need not fall: on ballscrew-sea-therm (its optimum of cost 0.061692, 200 draws,
    `tools/lqr_tradeoff.py --seed 1 --multipliers`) the median cost rises +1.3 %, +3.9 %, +11.9 %, +31 % at
    scales 0.03, 0.1, 0.3, 1 and the multiplier is 0.245, 0.198, 0.244, 0.266 (dt 1.25e-5), so of two scales
    that meet the goals the lighter is the cheaper. The stiff end is finer (20, 50, 100) because a grazing
    touchdown needs it and its nominal cost rises steeply there: frictionless-pea-therm (200 draws of seed 1,
    nominal hop at its resolving step, `tools/lqr_weight_scan.py`) on target 86.5 / 91.0 / 93.0 / 95.5 /
    96.5 % at scales 10 / 20 / 30 / 50 / 100, nominal cost 1.011x at 20, 1.015x at 30, 1.019x at 50, 1.065x
    at 100."""

    scales: tuple[float, ...] = (0.1, 0.03, 0.3, 1.0, 10.0, 20.0, 50.0, 100.0)
    seed: int = 1
    samples: int = 200
    hops: int = 20
    margin: float = 0.05
    cost_limit: float = NOMINAL_COST_RATIO
    cost_increase_limit: float = COST_INCREASE
    cost_increase_limit_mech: float = COST_INCREASE_MECH
    max_multiplier: float = MAX_MULTIPLIER
    check_timestep: float = NOMINAL_TIMESTEP
    multiplier_timestep: float = CLOSED_LOOP_TIMESTEP

    def __post_init__(self) -> None:
        if not self.scales or not all(math.isfinite(x) and x > 0 for x in self.scales):
            raise ParameterError(f"WeightTuning.scales = {self.scales!r}: give one or more positive weight scales")
        if self.samples < 1 or self.hops < 3:
            raise ParameterError(
                f"WeightTuning: samples = {self.samples} (need at least 1), hops = {self.hops} (need at least 3: "
                "on target counts hops 3 on)"
            )
        steps = (self.check_timestep, self.multiplier_timestep)
        if not (self.margin >= 0 and self.cost_limit > 0 and self.max_multiplier > 0 and min(steps) > 0):
            raise ParameterError(
                f"WeightTuning: margin {self.margin!r} needs 0 or more, cost_limit {self.cost_limit!r}, "
                f"max_multiplier {self.max_multiplier!r}, check_timestep {self.check_timestep!r} and "
                f"multiplier_timestep {self.multiplier_timestep!r} positive numbers"
            )
        if not (math.isfinite(self.cost_increase_limit) and math.isfinite(self.cost_increase_limit_mech)):
            raise ParameterError(
                f"WeightTuning: cost_increase_limit {self.cost_increase_limit!r} and cost_increase_limit_mech "
                f"{self.cost_increase_limit_mech!r} need finite numbers (a share of the optimum's cost: 0.15 for 15 %)"
            )

    def cost_increase_for(self, cost_fn: str) -> float:
        """The bound on the Monte Carlo's median cost-per-energy increase [-] for an optimum of `cost_fn`: the
        tuning's own limit for the bound `verdicts.cost_increase_key` names (C_mech has its own)."""
        limits = {"cost_increase": self.cost_increase_limit, "cost_increase_mech": self.cost_increase_limit_mech}
        return limits[cost_increase_key(cost_fn)]

    def record(self) -> dict:
        """The settings, as a study's row records them (so a row tuned otherwise is tuned again), with the
        fingerprint of the code that measures the multiplier (`robustness.measurement_fingerprint`)."""
        names = (
            "seed",
            "samples",
            "hops",
            "margin",
            "cost_limit",
            "cost_increase_limit",
            "cost_increase_limit_mech",
            "max_multiplier",
            "check_timestep",
            "multiplier_timestep",
        )
        extra = {
            "scales": list(self.scales),
            "multiplier_measure": measurement_fingerprint(),
            "nominal_check": NOMINAL_CHECK,
        }
        return {f: getattr(self, f) for f in names} | extra


def resolved_cost_ratio(solution: Solution, options: StudyOptions) -> tuple[float, float]:
    """The mean per-hop cost of the nominal hopper over `options.hops` hops under the controller, against the
    optimiser's (nan when it falls), at the step that resolves the nominal hop (`robustness.resolved_nominal`,
    from options.timestep), and that step [time]."""
    run = resolved_nominal(solution, options)
    ratio = run["cost_ratio"] if run["hops"] >= options.hops else math.nan
    return ratio, float(run["timestep"])


def tune_weights(
    solution: Solution, tuning: WeightTuning = WeightTuning(), options: StudyOptions | None = None
) -> dict:
    """{"scale": the chosen scale, "on_target": {scale: share on target}, "cost_increase": {scale: the Monte
    Carlo's median cost-per-energy increase}, "nominal_cost_ratio": {scale: ratio}, "nominal_timestep": {scale:
    the step that resolved it}, "multiplier": {scale: the
    closed loop's largest multiplier, None where not measured}, **tuning.record()} (`WeightTuning`). Scales are
    tried in order until one meets the goals; a multiplier is measured only for a scale that meets the other
    three. `options`: the study's other settings (the Monte Carlo's time step, threads); its mode is the
    LQR's."""
    from mjhop.sim.lqr import Weights

    base = replace(options or StudyOptions(), mode="lqr", hops=tuning.hops)
    errors = monte_carlo(tuning.samples, tuning.seed, DEFAULT_SPREAD)
    shares: dict[float, float] = {}
    increases: dict[float, float] = {}
    ratios: dict[float, float] = {}
    steps: dict[float, float] = {}
    multipliers: dict[float, float | None] = {}
    met = None
    for scale in tuning.scales:
        opts = replace(base, weights=replace(Weights(), scale=scale))
        runs = summary(simulate(solution, errors, opts), solution, tuning.hops)
        shares[scale] = runs["on_target_fall_steady"]
        increases[scale] = runs["cost_per_energy_increase_median"]
        ratios[scale], steps[scale] = resolved_cost_ratio(solution, replace(opts, timestep=tuning.check_timestep))
        multipliers[scale] = None
        cheap = increases[scale] <= tuning.cost_increase_for(solution.problem.cost_fn)
        if shares[scale] >= ON_TARGET_GOAL and cheap and ratios[scale] <= tuning.cost_limit:
            multipliers[scale] = largest_multiplier(solution, replace(opts, timestep=tuning.multiplier_timestep))
            if multipliers[scale] is not None and multipliers[scale] <= tuning.max_multiplier:
                met = scale
                break
    return {
        "scale": met if met is not None else _most_on_target(shares, ratios, tuning),
        "on_target": {f"{s:g}": v for s, v in shares.items()},
        "cost_increase": {f"{s:g}": v for s, v in increases.items()},
        "nominal_cost_ratio": {f"{s:g}": v for s, v in ratios.items()},
        "nominal_timestep": {f"{s:g}": v for s, v in steps.items()},
        "multiplier": {f"{s:g}": v for s, v in multipliers.items()},
        **tuning.record(),
    }


def largest_multiplier(solution: Solution, options: StudyOptions) -> float | None:
    """The closed loop's largest return-map multiplier in MuJoCo (None when a perturbed hop fails)."""
    try:
        return closed_loop_map(solution, options).largest
    except RuntimeError:
        return None


def _most_on_target(shares: dict[float, float], ratios: dict[float, float], tuning: WeightTuning) -> float:
    """Where no scale meets the goals: the one with the most runs on target among those whose nominal hop
    stays within the cost limit, if it beats the default by the margin; else the default."""
    default = tuning.scales[0]
    allowed = [s for s in shares if s == default or ratios[s] <= tuning.cost_limit]
    best = max(allowed, key=lambda s: (shares[s], -abs(math.log(s / default))))
    return best if shares[best] >= shares[default] + tuning.margin else default
