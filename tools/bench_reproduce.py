"""Benchmark of `mjhop reproduce`: wall time of the whole study and per-start solve times.

    python tools/bench_reproduce.py [--out DIR] [--jobs N]
    python tools/bench_reproduce.py --records DIR     # only read the records of a study already run

Solves everything from scratch (--force) into DIR (default: a temporary folder), then reads the
per-start records back from the solution files (free optima and fixed-design checks; a record on the
multistart's coarse grid counts as a start, any other as a fine-grid solve: polish, chain, release,
refinement). Prints a markdown block for BENCHMARKS.md.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from mjhop.ocp.options import SolverOptions
from mjhop.solution import load_dir


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--jobs", type=int, default=len(os.sched_getaffinity(0)))
    ap.add_argument("--records", type=Path, default=None, help="a study folder to read instead of solving")
    args = ap.parse_args()
    if args.records is not None:
        if not (args.records / "summary.md").exists():
            sys.exit(f"--records {args.records}: not a `mjhop reproduce` folder (no summary.md)")
        print_records(args.records)
        return
    out = args.out or Path(tempfile.mkdtemp(prefix="mjhop-bench-"))
    t0 = time.perf_counter()
    cmd = [sys.executable, "-m", "mjhop.cli", "reproduce", "--out", str(out), "--force", "--jobs", str(args.jobs)]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    print(f"## `mjhop reproduce` ({args.jobs} jobs, {os.cpu_count()} cores)\n")
    print(f"- command: `python tools/bench_reproduce.py --jobs {args.jobs}` (exit code {proc.returncode})")
    print(f"- wall time of the whole study: {wall:.0f} s ({wall / 60:.1f} min)")
    print_records(out)
    if proc.returncode not in (0, 1):
        print(proc.stderr[-2000:], file=sys.stderr)


def print_records(out: Path) -> None:
    """Convergence and per-start solve times over a study folder's solution files."""
    free = load_dir(out)
    fixed = load_dir(out / "fixed")
    records = [r for s in [*free.values(), *fixed.values()] for r in s.starts]
    coarse_grid = tuple(SolverOptions().grid.intervals)
    coarse = [r for r in records if tuple(r.grid) == coarse_grid]
    fine = [r for r in records if tuple(r.grid) != coarse_grid]
    print(
        f"- free optima converged: {sum(s.converged for s in free.values())}/{len(free)}; "
        f"fixed-design: {sum(s.converged for s in fixed.values())}/{len(fixed)}"
    )
    for name, recs in (("coarse-grid starts", coarse), ("fine-grid solves", fine)):
        if recs:
            times = [r.wall_s for r in recs]
            print(
                f"- {name}: {len(recs)}, converged {sum(r.converged for r in recs)}, "
                f"solve time median {statistics.median(times):.2f} s, max {max(times):.1f} s"
            )


if __name__ == "__main__":
    main()
