"""The sweep's chain pass over points saved before the sweep had it (`fallbacks.chain_many`, in place).

    python tools/chain_sweep.py DIR [--quantity n_l] [--values 2,200] [--jobs N]

A sweep now chains the optima of each point it solves (`sweep.solve_point`); points saved by an older
sweep were not chained, and a resumed sweep loads them as they are. This runs the same pass over every
saved point of the quantity under DIR (or the --values given): each converged optimum is solved once more
from the point's other optima of its actuator and replaced where that is cheaper. Prints, per point, every
optimum that changed and the point's wall time. A bisection point holds one cost function: nothing to chain.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

from mjhop.ocp.tasks import open_pool
from mjhop.studies import sweep


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("out", type=Path, help="a sweep folder (the --out of `mjhop sweep`)")
    ap.add_argument("--quantity", default="n_l", choices=sweep.QUANTITIES)
    ap.add_argument("--values", default=None, help="comma-separated point values (default: every saved point)")
    ap.add_argument("--jobs", type=int, default=len(os.sched_getaffinity(0)))
    args = ap.parse_args()
    available = sweep.saved_values(args.out, args.quantity)
    if not available:
        sys.exit(f"{args.out}: no saved {args.quantity} points ({args.quantity}=<value> folders); give a sweep's --out")
    try:
        values = [float(v) for v in args.values.split(",")] if args.values else available
    except ValueError:
        sys.exit(f"--values {args.values!r}: give numbers separated by commas, e.g. 2,200")
    options = sweep.SweepOptions(args.quantity, (min(available), 2 * max(available)))
    before = {p.value: p.solutions for p in sweep.load_points(args.out, options)}
    with open_pool(args.jobs) as pool:
        for i, value in enumerate(values, 1):
            old = next((sols for v, sols in before.items() if math.isclose(v, value, rel_tol=1e-5)), None)
            if old is None:
                sys.exit(f"--values: no saved point {args.quantity}={value:.6g} under {args.out}")
            t0 = time.perf_counter()
            new = sweep.chain_point(args.out, options, value, pool=pool).solutions
            for key in sorted(k for k in new if new[k].cost != old[k].cost):
                print(f"{args.quantity} = {value:.6g} {key}: {old[key].cost:.6g} -> {new[key].cost:.6g}")
            print(f"[{i}/{len(values)}] {args.quantity} = {value:.6g}: {time.perf_counter() - t0:.1f} s", flush=True)


if __name__ == "__main__":
    main()
