"""Which parameter errors a controller's cost comes from, against what the hopper itself must pay: per
parameter of the Monte Carlo (`robustness.DEFAULT_SPREAD`), one at a time at -E and +E, the per-hop cost under
the LQR (hops 3-H, against the optimiser's) beside that draw's cost floor (`mjhop.studies.floor`: the
optimiser's own best hop of that hopper at the optimum's design).

python tools/cost_breakdown.py NAME [--error 0.05] [--scale S] [--hops 20] [--optima models/optima]
    [--study docs/robustness/robustness.json]

The LQR's weight scale is the study's row's (`--study`) unless --scale gives one. A gap between the two columns
is what the controller pays beyond the floor for not knowing the error; a large floor is the hopper's own.
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np

from mjhop.sim import batch, lqr
from mjhop.solution import load_dir
from mjhop.studies import floor
from mjhop.studies import robustness as rb


def breakdown(sol, error: float, scale: float, hops: int) -> list[dict]:
    """Per (parameter, signed error): the LQR's per-hop cost increase over hops 3-H, its worst steady apex
    error [share of the apex height], whether it made every hop, and the floor's increase (nan where the floor's
    polish did not converge)."""
    names = list(rb.DEFAULT_SPREAD)
    rows = [{name: sign * error} for name in names for sign in (-1.0, 1.0)]
    errors = batch.errors_matrix([{}, *rows])
    options = rb.StudyOptions(mode="lqr", hops=hops, weights=replace(lqr.Weights(), scale=scale))
    runs = batch.simulate(sol, errors, options)
    c = rb.COST_FUNCTIONS.index(sol.problem.cost_fn)
    nominal = sol.costs_exact[sol.problem.cost_fn]
    height = sol.params.apex_height
    steady = rb.STEADY_FROM
    out = []
    for i, row in enumerate([{}, *rows]):
        out.append(
            {
                "error": ", ".join(f"{k} {v:+.0%}" for k, v in row.items()) or "none",
                "made": bool(runs.hops[i] >= hops),
                "apex_error": float(np.nanmax(np.abs(runs.apex[i, steady:] - height)) / height),
                "lqr": float(np.nanmean(runs.costs[i, steady:, c]) / nominal - 1.0),
                "floor": floor.floor(sol, errors[i]).increase if row else 0.0,  # nan where not converged
            }
        )
    return out


def study_scale(path: Path, name: str) -> float:
    """The LQR weight scale the robustness study tuned for `name`."""
    try:
        return float(json.loads(path.read_text())[name]["lqr_weights"]["scale"])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise SystemExit(f"{path}: no tuned weight scale for {name} ({exc}); give --scale") from exc


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("name")
    ap.add_argument("--error", type=float, default=0.05, help="the relative error of each parameter")
    ap.add_argument("--scale", type=float, help="the LQR weight scale (default: the study's)")
    ap.add_argument("--hops", type=int, default=20)
    ap.add_argument("--optima", type=Path, default=Path("models/optima"))
    ap.add_argument("--study", type=Path, default=Path("docs/robustness/robustness.json"))
    args = ap.parse_args()
    optima = load_dir(args.optima)
    if args.name not in optima:
        ap.error(f"{args.name}: not in {args.optima} (one of {', '.join(sorted(optima))})")
    if not 0 < args.error < 1 or args.hops <= rb.STEADY_FROM:
        ap.error(f"--error in (0, 1) and --hops above {rb.STEADY_FROM}")
    scale = args.scale if args.scale is not None else study_scale(args.study, args.name)
    if not (math.isfinite(scale) and scale > 0):
        ap.error("--scale: give a positive weight scale")
    print(f"{args.name}, LQR weight scale {scale:g}, {args.hops} hops")
    print("| error | every hop | steady apex error | LQR cost increase | floor |")
    print("|---|---|---|---|---|")
    for row in breakdown(optima[args.name], args.error, scale, args.hops):
        print(
            f"| {row['error']} | {'yes' if row['made'] else 'NO'} | {row['apex_error']:.2%} | "
            f"{row['lqr']:+.1%} | {row['floor']:+.1%} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
