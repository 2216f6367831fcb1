"""Benchmark of `mjhop reproduce`: wall time of the whole study and per-start solve times.

    python tools/bench_reproduce.py [--out DIR] [--jobs N]

Solves everything from scratch (--force) into DIR (default: a temporary folder), then reads the
per-start records back from the solution files. Prints a markdown block for BENCHMARKS.md.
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

from mjhop.solution import load_dir


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--jobs", type=int, default=len(os.sched_getaffinity(0)))
    args = ap.parse_args()
    out = args.out or Path(tempfile.mkdtemp(prefix="mjhop-bench-"))
    t0 = time.perf_counter()
    cmd = [sys.executable, "-m", "mjhop.cli", "reproduce", "--out", str(out), "--force", "--jobs", str(args.jobs)]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    free = load_dir(out)
    fixed = load_dir(out / "fixed")
    records = [r for s in [*free.values(), *fixed.values()] for r in s.starts]
    coarse = [r for r in records if not r.label.startswith("polish")]
    polish = [r for r in records if r.label.startswith("polish")]
    print(f"## `mjhop reproduce` ({args.jobs} jobs, {os.cpu_count()} cores)\n")
    print(f"- command: `python tools/bench_reproduce.py --jobs {args.jobs}` (exit code {proc.returncode})")
    print(f"- wall time of the whole study: {wall:.0f} s ({wall / 60:.1f} min)")
    print(
        f"- free optima converged: {sum(s.converged for s in free.values())}/{len(free)}; "
        f"fixed-design: {sum(s.converged for s in fixed.values())}/{len(fixed)}"
    )
    for name, recs in (("multistart starts", coarse), ("fine-grid polishes", polish)):
        if recs:
            times = [r.wall_s for r in recs]
            print(
                f"- {name}: {len(recs)}, converged {sum(r.converged for r in recs)}, "
                f"solve time median {statistics.median(times):.2f} s, max {max(times):.1f} s"
            )
    if proc.returncode not in (0, 1):
        print(proc.stderr[-2000:], file=sys.stderr)


if __name__ == "__main__":
    main()
