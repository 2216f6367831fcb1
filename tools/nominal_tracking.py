"""The nominal check: every optimum under tracking control, no parameter error, for many hops.

python tools/nominal_tracking.py [--optima models/optima] [--hops 100] [--timestep 2e-4] [--only NAME ...]
    [--out FILE.md]

Per optimum: hops sustained, the worst apex error relative to the optimum's apex height, and the worst and
the mean per-hop cost of its own cost function relative to the optimiser's. The check passes with every
hop sustained, every apex within 1 % and every per-hop cost within 1.05x.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from mjhop.fileio import atomic_write_text
from mjhop.model.params import ACTUATORS, COST_FUNCTIONS, TRANSMISSIONS
from mjhop.solution import load_dir
from mjhop.studies import robustness as rb


def check(sol, hops: int, timestep: float) -> dict:
    runs = rb.simulate(sol, rb.errors_matrix([{}]), rb.StudyOptions(mode="tracking", hops=hops, timestep=timestep))
    c = COST_FUNCTIONS.index(sol.problem.cost_fn)
    nominal = sol.costs_exact[sol.problem.cost_fn]
    y = sol.problem.params.apex_height
    apex_err = float(np.nanmax(np.abs(runs.apex[0] - y)) / y)
    worst, mean = np.nanmax(runs.costs[0, :, c]) / nominal, np.nanmean(runs.costs[0, :, c]) / nominal
    ok = bool(runs.hops[0] >= hops and apex_err <= 0.01 and worst <= 1.05)
    return {
        "hops": int(runs.hops[0]),
        "apex_error_max": apex_err,
        "cost_ratio_max": float(worst),
        "cost_ratio_mean": float(mean),
        "passes": ok,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--optima", type=Path, default=Path("models/optima"))
    ap.add_argument("--hops", type=int, default=100)
    ap.add_argument("--timestep", type=float, default=2e-4)
    ap.add_argument("--only", nargs="*", default=None, help="optima by name (default: all)")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    sols = load_dir(args.optima)
    lines = [
        f"# Nominal tracking, {args.hops} hops, dt {args.timestep:g}",
        "",
        "| optimum | converged | hops | worst apex error | worst / mean per-hop cost ratio | passes |",
        "|---|---|---|---|---|---|",
    ]
    for name in [f"{t}-{a}-{c}" for t in TRANSMISSIONS for a in ACTUATORS for c in COST_FUNCTIONS]:
        if name not in sols or (args.only and name not in args.only):
            continue
        t0 = time.perf_counter()
        r = check(sols[name], args.hops, args.timestep)
        conv, passes = ("yes" if sols[name].converged else "no"), ("yes" if r["passes"] else "**no**")
        lines.append(
            f"| {name} | {conv} | {r['hops']} | {r['apex_error_max']:.3%} "
            f"| {r['cost_ratio_max']:.4f} / {r['cost_ratio_mean']:.4f} | {passes} |"
        )
        print(lines[-1], f"({time.perf_counter() - t0:.0f} s)", flush=True)
    text = "\n".join(lines) + "\n"
    if args.out:
        atomic_write_text(args.out, text)
    print(text)


if __name__ == "__main__":
    main()
