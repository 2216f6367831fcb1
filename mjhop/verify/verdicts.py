"""The requirements an optimum must meet, held in one place, and the verdicts that apply them.

Two checks stand between an optimum and a reader:

- re-integration (`mjhop.verify.integrate`): the optimiser's own equations stepped by an adaptive stiff integrator
  reach the apex within REINTEGRATION["apex"] and the optimised cost within REINTEGRATION["cost"];
- MuJoCo, one open-loop hop (`mjhop.sim.replay`): apex within REPLAY["apex"], every one of the three costs
  within REPLAY["cost"] of the optimiser's exact costs, and the energy books closed to
  REPLAY["energy_residual"] of the positive motor work; every requested hop completed.

A study's optima are also judged against a reference set of optima of the same problems (`models/optima`, the
best each problem is known to reach): AS_GOOD["cost"] is how much dearer than its reference an optimum may be.

All bounds are relative. A solution that did not converge is not an optimum: its verdict never passes,
whatever the numbers, so nothing downstream can mistake it for one.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

REINTEGRATION: Mapping[str, float] = {"apex": 1e-4, "cost": 1e-3}
"""Re-integration: |apex error| and |cost error| relative to the optimiser's."""

REINTEGRATION_UNIFORM: Mapping[str, float] = {"apex": 1e-3, "cost": 5e-3}
"""Re-integration errors beyond which a study first solves an optimum again on a uniformly finer mesh
(`accuracy.refine`); within them, local refinements take it to REINTEGRATION (`accuracy.toward_requirement`)."""

REPLAY: Mapping[str, float] = {"apex": 5e-3, "cost": 0.02, "energy_residual": 1e-3}
"""MuJoCo, one open-loop hop: |apex error|, the largest |cost error| of the three costs, and |energy residual|
relative to the positive motor work."""

AS_GOOD: Mapping[str, float] = {"cost": 1e-4}
"""Against a reference optimum of the same problem: the cost at most this much dearer, relative (any cheaper
optimum passes)."""

ROBUSTNESS: Mapping[str, float] = {
    "nominal_hops": 100,
    "nominal_apex": 5e-3,
    "nominal_cost_ratio": 1.02,
    "survival": 1.0,
    "on_target": 0.95,
    "steady_p95": 0.02,
    "cost_increase": 0.15,
    "cost_increase_mech": 0.30,
    "multiplier": 0.5,
}
"""Robustness under a controller (`mjhop.studies.robustness`): nominal, at least nominal_hops hops with every
apex of hops 3 on within nominal_apex of its height and the mean per-hop cost at most nominal_cost_ratio x
the optimiser's; Monte Carlo of the parameter errors, at least `survival` of the runs hopping throughout and
`on_target` of them within 5 % of the fall height over hops 3 on, the steady apex error's 95th percentile at
most steady_p95, the median increase of the cost per unit of fall energy at most cost_increase
(cost_increase_mech for C_mech); the closed loop's largest return-map multiplier at most `multiplier`."""


@dataclass(frozen=True)
class Verdict:
    """Whether a check passed. misses: each requirement missed, in words (empty when it passes);
    bounds: the requirement's numbers; measured: the numbers it was judged on (same keys)."""

    check: str
    converged: bool
    misses: tuple[str, ...]
    bounds: Mapping[str, float]
    measured: Mapping[str, float] = field(default_factory=dict)

    @property
    def passes(self) -> bool:
        return self.converged and not self.misses

    def to_dict(self) -> dict[str, Any]:
        return {
            "check": self.check,
            "passes": self.passes,
            "converged": self.converged,
            "misses": list(self.misses),
            "bounds": dict(self.bounds),
            "measured": dict(self.measured),
        }

    def line(self) -> str:
        """One line for a terminal: PASS, or FAIL with every reason."""
        if self.passes:
            return f"PASS ({self.check})"
        return f"FAIL ({self.check}): " + "; ".join(self.reasons())

    def reasons(self) -> list[str]:
        return ([] if self.converged else ["not converged, not an optimum"]) + list(self.misses)


def _misses(measured: Mapping[str, float], bounds: Mapping[str, float], words: Mapping[str, str]) -> tuple[str, ...]:
    out = []
    for key, bound in bounds.items():
        value = measured[key]
        if not (math.isfinite(value) and abs(value) <= bound):
            out.append(f"{words[key]} {value:+.2e} outside +-{bound:g}")
    return tuple(out)


def reintegration(apex_error: float, cost_rel_error: float, *, converged: bool) -> Verdict:
    """The re-integration verdict from its relative apex and cost errors."""
    measured = {"apex": float(apex_error), "cost": float(cost_rel_error)}
    words = {"apex": "apex error", "cost": "cost error"}
    return Verdict("re-integration", converged, _misses(measured, REINTEGRATION, words), REINTEGRATION, measured)


def reintegration_miss(apex_error: float, cost_rel_error: float, bounds: Mapping[str, float] = REINTEGRATION) -> float:
    """The larger of |apex_error| and |cost_rel_error|, each over its bound in `bounds` (below 1: they are met;
    it ranks two attempts at the same optimum)."""
    return max(abs(apex_error) / bounds["apex"], abs(cost_rel_error) / bounds["cost"])


def replay(summary: Mapping[str, Any] | None, *, converged: bool) -> Verdict:
    """The MuJoCo verdict from a replay's summary (`ReplayResult.summary()`, its first hop at the top level).

    A replay that failed (stopped hopping, diverged, warned) or recorded no hop misses with its failure."""
    if not summary or "apex_error" not in summary:
        failure = (summary or {}).get("failure") or "no hop recorded"
        return Verdict("MuJoCo one hop", converged, (f"replay failed: {failure}",), REPLAY)
    errors = cost_errors(summary)
    worst = max(errors.values(), key=abs, default=math.nan)
    measured = {
        "apex": float(summary["apex_error"]),
        "cost": float(worst),
        "energy_residual": float(summary["energy_residual"]),
    }
    words = {
        "apex": "apex error",
        "cost": f"cost error (C_{max(errors, key=lambda k: abs(errors[k]), default='?')})",
        "energy_residual": "energy residual",
    }
    misses = _misses(measured, REPLAY, words)
    if summary.get("failure"):
        misses = (f"replay failed: {summary['failure']}", *misses)
    return Verdict("MuJoCo one hop", converged, misses, REPLAY, measured)


def as_good(cost: float, reference_cost: float, *, converged: bool, same_problem: bool = True) -> Verdict:
    """The verdict of an optimum against the reference optimum of its problem (AS_GOOD): its cost's excess
    over the reference's, relative. A solution of another problem (other parameters) misses whatever its cost."""
    excess = (cost - reference_cost) / abs(reference_cost)
    measured = {"cost": float(excess)}
    misses = []
    if not same_problem:
        misses.append("not the reference's problem (other parameters or smoothing)")
    if not (math.isfinite(excess) and excess <= AS_GOOD["cost"]):
        misses.append(f"cost {excess:+.2e} above the reference's (at most {AS_GOOD['cost']:+g})")
    return Verdict("as good as the reference", converged, tuple(misses), AS_GOOD, measured)


def cost_errors(summary: Mapping[str, Any]) -> dict[str, float]:
    """Relative error of each simulated cost against the optimiser's (a zero optimiser cost is left out)."""
    return {k: (summary["costs_sim"][k] - o) / o for k, o in summary["costs_opt"].items() if o}


def cost_increase_key(cost_fn: str) -> str:
    """The ROBUSTNESS key of the median cost increase's bound for an optimum of `cost_fn` (C_mech has its own)."""
    return "cost_increase_mech" if cost_fn == "mech" else "cost_increase"


def cost_increase_met(increase: float | None, cost_fn: str) -> bool:
    """Whether a Monte Carlo's median cost increase [-] meets ROBUSTNESS's bound for `cost_fn` (None or nan,
    not measured, does not)."""
    return increase is not None and increase <= ROBUSTNESS[cost_increase_key(cost_fn)]


def steady_p95_met(p95: float | None) -> bool:
    """Whether a Monte Carlo's steady apex error p95 [-] meets ROBUSTNESS's bound (None or nan, not measured,
    does not)."""
    return p95 is not None and p95 <= ROBUSTNESS["steady_p95"]


def robustness(
    nominal: Mapping[str, float],
    monte_carlo: Mapping[str, float],
    multiplier: float | None,
    *,
    cost_fn: str,
    converged: bool,
) -> Verdict:
    """The robustness verdict of one optimum under one controller (ROBUSTNESS) from its nominal run (hops,
    apex_error_max, cost_ratio; resolved False, a run at a step that `robustness.resolved_nominal` did not find
    resolved, is a miss), its Monte Carlo summary (`robustness.summary`) and its closed-loop multiplier (None:
    not measured, a miss)."""
    cost_key = cost_increase_key(cost_fn)
    b = ROBUSTNESS
    measured = {
        "nominal_hops": float(nominal["hops"]),
        "nominal_apex": _number(nominal.get("apex_error_max")),
        "nominal_cost_ratio": _number(nominal.get("cost_ratio")),
        "survival": _number(monte_carlo.get("survival")),
        "on_target": _number(monte_carlo.get("on_target_fall_steady")),
        "steady_p95": _number(monte_carlo.get("apex_error_p95_steady")),
        cost_key: _number(monte_carlo.get("cost_per_energy_increase_median")),
        "multiplier": _number(multiplier),
    }
    checks = [
        ("nominal_hops", "nominal hops", ".0f"),
        ("nominal_apex", "nominal apex error", ".2%"),
        ("nominal_cost_ratio", "nominal cost ratio", ".3f"),
        ("survival", "survival", ".1%"),
        ("on_target", "on target", ".1%"),
        ("steady_p95", "steady p95", ".1%"),
        (cost_key, "median cost increase", "+.1%"),
        ("multiplier", "multiplier", ".3f"),
    ]
    bounds = {key: b[key] for key, *_ in checks}
    failed = robustness_failed(measured, bounds)
    misses = tuple(
        f"{words} {measured[key]:{spec}} (need {'>=' if key in AT_LEAST else '<='} {b[key]:{spec}})"
        for key, words, spec in checks
        if key in failed
    )
    if nominal.get("resolved") is False:  # the step's own error could decide the nominal check
        misses += (f"nominal hop not resolved at dt {nominal['timestep']:g}",)
    return Verdict("robustness", converged, misses, bounds, measured)


AT_LEAST = frozenset({"nominal_hops", "survival", "on_target"})
"""ROBUSTNESS's lower bounds; the others are upper bounds."""


def robustness_failed(measured: Mapping[str, float], bounds: Mapping[str, float]) -> tuple[str, ...]:
    """The keys of `bounds` (ROBUSTNESS's) whose measured value misses its bound; nan misses every bound."""
    return tuple(
        key
        for key, bound in bounds.items()
        if not (measured[key] >= bound if key in AT_LEAST else measured[key] <= bound)
    )


def _number(value: Any) -> float:
    """A measured value as a float; None (not measured) as nan, which meets no bound."""
    return math.nan if value is None else float(value)
