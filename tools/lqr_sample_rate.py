"""How the LQR's nominal hop depends on its update period: every optimum, 20 nominal hops in MuJoCo (dt 1e-3,
native friction) under the LQR with its weight from docs/robustness/robustness.json, at each number of time
steps per controller update (`batch.StudyOptions.control_steps`).

python tools/lqr_sample_rate.py [--optima models/optima] [--steps 10 2] [--hops 20]

Prints one row per optimum: the mean per-hop cost against the optimiser's and the worst apex error of hops 3 on,
per update period.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

from mjhop.sim import lqr
from mjhop.solution import load_dir
from mjhop.studies import robustness as rb

STUDY = Path(__file__).resolve().parent.parent / "docs" / "robustness" / "robustness.json"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--optima", type=Path, default=Path("models/optima"))
    ap.add_argument("--steps", type=int, nargs="+", default=[10, 2], help="time steps per controller update")
    ap.add_argument("--hops", type=int, default=20)
    args = ap.parse_args()
    if min(args.steps) < 1 or args.hops < 3:
        ap.error("--steps need at least 1 each, --hops at least 3")
    rows = json.loads(STUDY.read_text()) if STUDY.exists() else {}
    header = " | ".join(f"{n} steps: cost / apex" for n in args.steps)
    print(f"| optimum | weight | {header} |")
    print("|---|---|" + "---|" * len(args.steps))
    for name, sol in sorted(load_dir(args.optima).items()):
        scale = rows.get(name, {}).get("lqr_weights", {}).get("scale", lqr.Weights().scale)
        cells = []
        for n in args.steps:
            options = rb.StudyOptions(
                mode="lqr", hops=args.hops, control_steps=n, weights=replace(lqr.Weights(), scale=scale)
            )
            run = rb.nominal(sol, options)
            apex = run["apex_error_max"]
            fell = "" if run["hops"] >= args.hops else f" (fell at hop {run['hops'] + 1})"
            cells.append(f"{run['cost_ratio']:.3f} / {'–' if apex is None else f'{apex:.2%}'}{fell}")
        print(f"| {name} | {scale:g} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
