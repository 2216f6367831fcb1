"""How the LQR's nominal hop depends on its update period and the time step: every optimum, 20 nominal hops in
MuJoCo (native friction) under the LQR with its weight from docs/robustness/robustness.json, at each setting
DT:STEPS of the time step [time] and the time steps per controller update (`batch.StudyOptions.timestep`,
`control_steps`).

python tools/lqr_sample_rate.py [--optima models/optima] [--settings 1e-3:10 1e-3:2] [--hops 20]

Prints one row per optimum: the mean per-hop cost against the optimiser's and the worst apex error of hops 3 on,
per setting. 1e-3:10 is the robustness study's; 1e-4:100 keeps its update period (0.01) at a tenth of its step.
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
    ap.add_argument(
        "--settings", nargs="+", default=["1e-3:10", "1e-3:2"], help="DT:STEPS, time step and steps per update"
    )
    ap.add_argument("--hops", type=int, default=20)
    args = ap.parse_args()
    try:
        settings = [(float(dt), int(n)) for dt, n in (s.split(":") for s in args.settings)]
    except ValueError:
        ap.error("--settings: give DT:STEPS pairs, e.g. 1e-3:10 1e-4:100")
    if min(n for _, n in settings) < 1 or args.hops < 3:
        ap.error("--settings need at least 1 step per update each, --hops at least 3")
    rows = json.loads(STUDY.read_text()) if STUDY.exists() else {}
    header = " | ".join(f"dt {dt:g}, {n} steps: cost / apex" for dt, n in settings)
    print(f"| optimum | weight | {header} |")
    print("|---|---|" + "---|" * len(settings))
    for name, sol in sorted(load_dir(args.optima).items()):
        scale = rows.get(name, {}).get("lqr_weights", {}).get("scale", lqr.Weights().scale)
        cells = []
        for dt, n in settings:
            options = rb.StudyOptions(
                mode="lqr",
                hops=args.hops,
                timestep=dt,
                control_steps=n,
                weights=replace(lqr.Weights(), scale=scale),
            )
            run = rb.nominal(sol, options)
            apex = run["apex_error_max"]
            fell = "" if run["hops"] >= args.hops else f" (fell at hop {run['hops'] + 1})"
            cells.append(f"{run['cost_ratio']:.3f} / {'–' if apex is None else f'{apex:.2%}'}{fell}")
        print(f"| {name} | {scale:g} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
