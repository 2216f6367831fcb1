"""The weight tuning's three goals at any weight scales, one optimum at a time: per scale, the share of the
tuning's draws on target, the nominal hop's cost ratio and the closed loop's largest multiplier
(`tuning.tune_weights` with that one scale and no bound on the multiplier, which it measures where the other
two goals are met, as the study's tuning does).

python tools/lqr_weight_scan.py NAME --scales 0.2 0.3 0.5 [--optima models/optima]

Says what lies between the scales the study tunes over (`tuning.WeightTuning.scales`).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from mjhop.solution import load_dir
from mjhop.studies.tuning import WeightTuning, tune_weights


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("name")
    ap.add_argument("--scales", type=float, nargs="+", required=True)
    ap.add_argument("--optima", type=Path, default=Path("models/optima"))
    args = ap.parse_args()
    optima = load_dir(args.optima)
    if args.name not in optima:
        ap.error(f"{args.name}: not in {args.optima}")
    if not all(math.isfinite(s) and s > 0 for s in args.scales):
        ap.error("--scales: give positive weight scales")
    print("| optimum | scale | on target | nominal cost ratio | closed-loop multiplier |")
    print("|---|---|---|---|---|")
    for scale in args.scales:
        row = tune_weights(optima[args.name], WeightTuning(scales=(scale,), max_multiplier=math.inf))
        key = f"{scale:g}"
        mult = row["multiplier"][key]
        print(
            f"| {args.name} | {key} | {row['on_target'][key]:.1%} | {row['nominal_cost_ratio'][key]:.3f} | "
            f"{'not measured' if mult is None else f'{mult:.2f}'} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
