"""The accuracy check's final local refinements, one optimum at a time: each of `accuracy.FINAL_TRIES` run once
from the optimum (one IPOPT call on the final tries' budget, `SolverOptions.final_release`), and, with --toward,
the rounds the study runs (`accuracy.toward_requirement`), each round's attempts listed.

python tools/final_tries.py SOLUTION.json [--refine-barrier MU] [--toward] [--no-tries]

--refine-barrier MU first solves the optimum again on the uniform refinement mesh (`fallbacks.refine_many`,
72/60/72) from IPOPT's initial barrier MU (the study's `SolverOptions.refine_mu_init`), as the accuracy stage does
for an optimum that misses by much, and runs the tries from that result. Prints, per try, its status,
iterations, CPU time in this process and cost; per round of --toward, the try that refined and every attempt;
and the re-integration (`accuracy.check`) of what it starts from and of what the rounds keep. The solution files
of a `mjhop reproduce --no-refine` study are the uniform-mesh optima the study refines.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

from mjhop.errors import UserInputError
from mjhop.ocp import fallbacks
from mjhop.ocp.options import SolverOptions
from mjhop.ocp.tasks import run_task
from mjhop.solution import Solution
from mjhop.solution.reader import load
from mjhop.verify import accuracy


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("solution", type=Path)
    ap.add_argument("--refine-barrier", type=float, default=None, metavar="MU")
    ap.add_argument("--toward", action="store_true", help="run the study's rounds of final tries too")
    ap.add_argument("--no-tries", action="store_true", help="skip the single run of each try")
    args = ap.parse_args()
    if args.refine_barrier is not None and not args.refine_barrier > 0:
        ap.error(f"--refine-barrier {args.refine_barrier}: IPOPT's initial barrier must be above 0 (e.g. 1e-5)")
    try:
        start = load(args.solution)
    except UserInputError as exc:
        sys.exit(f"final_tries: {exc}")
    if args.refine_barrier is not None:
        start = refined_uniformly(start, args.refine_barrier)
    report("start", start)
    if not args.no_tries:
        run_each_try(start)
    if args.toward:
        run_rounds(start)


def refined_uniformly(solution: Solution, barrier: float) -> Solution:
    options = SolverOptions(refine_mu_init=barrier)
    t = time.process_time()
    got = fallbacks.refine_many([solution], options).get(solution.name)
    if got is None:
        sys.exit(f"final_tries: the refinement on {options.refine_grid.intervals} from barrier {barrier} failed")
    last = got.starts[-1]
    print(
        f"refined on {got.grid.intervals} from barrier {barrier}: {last.iterations} iterations, "
        f"{time.process_time() - t:.1f} CPU s"
    )
    return got


def report(what: str, solution: Solution) -> None:
    record = accuracy.check(solution)
    print(
        f"{what}: {solution.name} cost {solution.cost:.6f} on {solution.grid.intervals}, re-integrated apex "
        f"{record.get('apex_error', float('nan')):+.2e}, cost {record.get('cost_rel_error', float('nan')):+.2e}"
    )


def run_each_try(solution: Solution) -> None:
    options = SolverOptions()
    final = replace(options, release=options.final_release)
    for how in accuracy.FINAL_TRIES:
        t = time.process_time()
        record = run_task(fallbacks.local_task(solution, how, final)).record
        print(
            f"  {how}: {record.status}, {record.iterations} iterations, {time.process_time() - t:.1f} CPU s, "
            f"cost {record.cost:.6f}"
        )


def run_rounds(solution: Solution) -> None:
    real = accuracy.refine_locally_tried

    def listed(solutions, tries, options, **kw):
        solutions = list(solutions)
        out = real(solutions, tries, options, **kw)
        for s in solutions:
            got = out.get(s.name)
            print(f"round from {s.cost:.6f}: " + (f"{got[1]} -> {got[0].cost:.6f}" if got else "nothing refined"))
            for r in got[0].starts[len(s.starts) :] if got else ():
                print(f"    {r.status}, {r.iterations} iterations, {r.wall_s:.1f} s, cost {r.cost:.6f}")
        return out

    accuracy.refine_locally_tried = listed
    try:
        kept = accuracy.toward_requirement({solution.name: (solution, accuracy.check(solution))}, SolverOptions())
    finally:
        accuracy.refine_locally_tried = real
    if solution.name in kept:
        report("kept", kept[solution.name][0])
    else:
        print("kept: the optimum as it was")


if __name__ == "__main__":
    main()
