"""How the adaptive LQR's identification degrades with sensor noise: identified errors and the cost after the switch.

python tools/identify_noise.py [OPTIMUM] [--draws 20] [--hops 20] [--velocity-sd 0 1e-5 1e-4 1e-3]

The draws: the first DRAWS of the LQR Monte Carlo's errors (seed 0, `robustness.monte_carlo`), run as the
robustness study's identified-hopper row runs them (`mjhop.studies.adaptive`: LEARN_HOPS hops under the
study's LQR at its weight and Monte Carlo step from `docs/robustness/robustness.json`, identify, re-plan,
switch), with the identification reading the recorded states through an `identify.Sensor` of each velocity
standard deviation [l0 / time] and the position one that moves a chunk's end by as much over its span
(velocity_sd x the update period). The LQR itself sees the true state. Per noise level: the identification's
miss (median and largest over the draws, of the largest miss per draw), then over the hops after the switch
the median cost increase per unit of fall energy with its 95 % interval (`floor.median_interval`) and the
share of draws on target; beside them, the study's LQR (not learning) on the same draws. Exits 1 where a
draw's learning or re-plan does not converge.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
from rich.progress import Progress

from mjhop.executor import local_jobs
from mjhop.sim import identify, lqr
from mjhop.sim.batch import StudyOptions
from mjhop.solution import load
from mjhop.studies import adaptive, floor
from mjhop.studies import robustness as rb

ROOT = Path(__file__).resolve().parent.parent
MONTE_CARLO_SAMPLES = 1000  # the study's LQR Monte Carlo (`robustness_study.py --lqr-samples`): its first draws


def study_options(name: str, hops: int) -> StudyOptions:
    """The row's LQR Monte Carlo options as the shipped study ran them: its weight scale and time step."""
    row = json.loads((ROOT / "docs/robustness/robustness.json").read_text())[name]
    weights = replace(lqr.Weights(), scale=row["lqr_weights"]["scale"])
    return StudyOptions(mode="lqr", hops=hops, timestep=row["monte_carlo_step"]["timestep"], weights=weights)


def level(sol, errors: np.ndarray, study: StudyOptions, velocity_sd: float, progress: Progress) -> dict:
    """One noise level's numbers (module doc)."""
    span = study.control_steps * study.timestep
    sensor = identify.Sensor(position_sd=velocity_sd * span, velocity_sd=velocity_sd) if velocity_sd else None
    task = progress.add_task(f"velocity noise {velocity_sd:g}", total=len(errors))
    found = adaptive.identified_hoppers(
        sol,
        errors,
        study,
        progress=lambda done, _: progress.update(task, completed=done),
        jobs=local_jobs(),
        sensor=sensor,
    )
    converged = [f for f in found if f.converged]
    misses = [f.identification_error for f in converged]
    return {
        "velocity_sd": velocity_sd,
        "draws": len(found),
        "converged": len(converged),
        "miss_median": float(np.median(misses)) if misses else float("nan"),
        "miss_max": max(misses, default=float("nan")),
        "median_increase": floor.median_increase(converged),
        "median_interval": floor.median_interval(converged),
        "on_target": float(np.mean([f.on_target for f in converged])) if converged else float("nan"),
    }


def unlearned_increase(sol, errors: np.ndarray, study: StudyOptions) -> float:
    """The median cost increase per unit of fall energy of the same draws under the study's LQR, which does
    not learn the hopper (`robustness.summary` of one batch)."""
    return rb.summary(rb.simulate(sol, errors, study), sol, study.hops)["cost_per_energy_increase_median"]


def table(name: str, rows: list[dict], study: StudyOptions, unlearned: float) -> str:
    lines = [
        f"{name}: {rows[0]['draws']} draws, {study.hops} hops after the switch at dt {study.timestep:g}; "
        f"the study's LQR on the same draws {unlearned:+.1%}",
        "",
        "| velocity noise [l0/time] | converged | miss median / largest | cost increase (95 % interval) | on target |",
        "|---|---|---|---|---|",
    ]
    for r in rows:
        low, high = r["median_interval"]
        interval = f"[{low:+.1%}, {high:+.1%}]" if np.isfinite(low) else "(too few draws for one)"
        lines.append(
            f"| {r['velocity_sd']:g} | {r['converged']} of {r['draws']} | {r['miss_median']:.1e} / "
            f"{r['miss_max']:.1e} | {r['median_increase']:+.1%} {interval} | {r['on_target']:.0%} |"
        )
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("optimum", nargs="?", default="ballscrew-pea-therm", help="a name in models/optima")
    ap.add_argument("--draws", type=int, default=20)
    ap.add_argument("--hops", type=int, default=20)
    ap.add_argument("--velocity-sd", type=float, nargs="+", default=[0.0, 1e-5, 1e-4, 1e-3])
    args = ap.parse_args()
    sol = load(ROOT / "models/optima" / f"{args.optimum}.json")
    study = study_options(sol.name, args.hops)
    errors = rb.monte_carlo(MONTE_CARLO_SAMPLES, 0, rb.DEFAULT_SPREAD)[: args.draws]
    with Progress() as progress:
        rows = [level(sol, errors, study, sd, progress) for sd in args.velocity_sd]
    print(table(sol.name, rows, study, unlearned_increase(sol, errors, study)))
    return 0 if all(r["converged"] == r["draws"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
