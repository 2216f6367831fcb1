"""Benchmark of `mjhop reproduce`: wall time of the whole study and per-start solve times.

    python tools/bench_reproduce.py [--out DIR] [--jobs N]
    python tools/bench_reproduce.py --records DIR     # only read the records of a study already run
    python tools/bench_reproduce.py --reference       # only the reference solve (the machine's speed)

Solves everything from scratch (--force) into DIR (default: a temporary folder), then reads the
per-start records back from the solution files (free optima and fixed-design checks), grouped by the step
that made each solve (cold start, warm start or chain, polish, hold, release, refinement: `Origin.step`),
and the run's wall time per stage with its CPU time (OUT/timings.json, `reproduce.StageClock`). Before and
after the study it times a reference solve (`reference_solve`): how fast the shared machine ran, so that two
runs on different days can be compared. Prints a markdown block for BENCHMARKS.md.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from mjhop.solution import load_dir


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--jobs", type=int, default=len(os.sched_getaffinity(0)))
    ap.add_argument("--records", type=Path, default=None, help="a study folder to read instead of solving")
    ap.add_argument("--reference", action="store_true", help="only time the reference solve")
    args = ap.parse_args()
    if args.reference:
        print(f"- reference solve: {reference_solve():.2f} ms per iteration")
        return
    if args.records is not None:
        if not (args.records / "summary.md").exists():
            sys.exit(f"--records {args.records}: not a `mjhop reproduce` folder (no summary.md)")
        print_records(args.records)
        return
    out = args.out or Path(tempfile.mkdtemp(prefix="mjhop-bench-"))
    before = reference_solve()
    t0 = time.perf_counter()
    cmd = [sys.executable, "-m", "mjhop.cli", "reproduce", "--out", str(out), "--force", "--jobs", str(args.jobs)]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    print(f"## `mjhop reproduce` ({args.jobs} jobs, {os.cpu_count()} cores)\n")
    print(f"- command: `python tools/bench_reproduce.py --jobs {args.jobs}` (exit code {proc.returncode})")
    print(f"- wall time of the whole study: {wall:.0f} s ({wall / 60:.1f} min)")
    print(f"- reference solve before / after: {before:.2f} / {reference_solve():.2f} ms per iteration")
    print_records(out)
    if proc.returncode not in (0, 1):
        print(proc.stderr[-2000:], file=sys.stderr)


def reference_solve() -> float:
    """CPU time [ms] per IPOPT iteration of one fixed solve, the second of two in this process (the first builds
    the solvers): knee SEA C_el's cold start 2 through the coarse continuation at the default settings
    (176 iterations, about 1 s)."""
    from mjhop.model.problem import make_problem
    from mjhop.ocp import solver
    from mjhop.ocp.options import SolverOptions
    from mjhop.ocp.search import cold_guesses

    problem = make_problem("sea", "el", "knee")
    options = SolverOptions()
    guess = cold_guesses(problem, options.starts)[2]
    solver.solve_start(problem, guess, options)
    cpu0 = time.process_time()
    outcome = solver.solve_start(problem, guess, options)
    return 1000 * (time.process_time() - cpu0) / max(outcome.record.iterations, 1)


def print_records(out: Path) -> None:
    """Convergence, and the solves by step (`Origin.step` of each record: cold starts, warm starts and chains,
    polishes, holds, releases, refinements) with their count, share converged and solve time, over a study
    folder's solution files (free optima and fixed-design checks apart). The solve times are each IPOPT call's
    wall time in its worker process, so their sum over both is the study's CPU in IPOPT."""
    free = load_dir(out)
    fixed = load_dir(out / "fixed")
    print(
        f"- free optima converged: {sum(s.converged for s in free.values())}/{len(free)}; "
        f"fixed-design: {sum(s.converged for s in fixed.values())}/{len(fixed)}"
    )
    print("\n| problems | step | solves | converged | solve s median | max | sum |")
    print("|---|---|---|---|---|---|---|")
    total = 0.0
    for kind, sols in (("free", free), ("fixed design", fixed)):
        by_step: dict[str, list] = {}
        for sol in sols.values():
            for r in sol.starts:
                by_step.setdefault(str(r.origin.step), []).append(r)
        for step, recs in sorted(by_step.items(), key=lambda kv: -sum(r.wall_s for r in kv[1])):
            times = [r.wall_s for r in recs]
            total += sum(times)
            print(
                f"| {kind} | {step} | {len(recs)} | {sum(r.converged for r in recs)} | "
                f"{statistics.median(times):.2f} | {max(times):.1f} | {sum(times):.0f} |"
            )
    print(f"\nIPOPT calls in all: {total:.0f} s of worker time.")
    print_timings(out)


def print_timings(out: Path) -> None:
    """The stages' wall time and the run's CPU time from OUT/timings.json (absent before the stage clock)."""
    path = out / "timings.json"
    if not path.exists():
        print(f"\n(no {path}: the stages' times were not recorded)")
        return
    record = json.loads(path.read_text())
    print("\n| stage (wall s; fixed designs and accuracy run beside each other) | wall s |")
    print("|---|---|")
    for stage, wall in record["wall_s"].items():
        print(f"| {stage} | {wall:.0f} |")
    cpu = record["cpu_s"]
    print(f"\nCPU: {cpu['workers']:.0f} s in the worker processes, {cpu['this process']:.0f} s in the main one.")


if __name__ == "__main__":
    main()
