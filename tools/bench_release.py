"""Benchmark of the release step of `mjhop reproduce` on a saved study folder.

    python tools/bench_release.py --from STUDY [--siblings] [--only NAME ...] [--out DIR] [--jobs N]

STUDY is a `mjhop reproduce` folder (free optima and fixed/). Its files are copied into DIR (default: a
temporary folder); every unconverged free problem there (or the --only ones) is released
(`fallbacks.release_many`) from its fixed-design optimum and, with --siblings, from its siblings' optima,
each held first. Prints the wall time and, per problem, every release attempt (status, iterations, wall
seconds, cost) and the solution kept; the results are saved in DIR.
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
from dataclasses import replace
from pathlib import Path

from mjhop.model.problem import all_problems
from mjhop.ocp.options import SolverOptions
from mjhop.ocp.tasks import open_pool
from mjhop.solution import load_dir
from mjhop.studies import pipeline
from mjhop.studies.pipeline import Workers
from mjhop.studies.store import Store


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--from", dest="source", type=Path, required=True, help="a mjhop reproduce folder")
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--siblings", action="store_true", help="release from the siblings' optima too")
    ap.add_argument("--only", nargs="*", default=None, help="problem names (default: the unconverged ones)")
    ap.add_argument("--jobs", type=int, default=len(os.sched_getaffinity(0)))
    args = ap.parse_args()
    if not (args.source / "fixed").is_dir():
        ap.error(
            f"--from {args.source}: not a mjhop reproduce folder (no fixed/ in it); "
            "give the --out DIR of a `mjhop reproduce` run"
        )
    out = args.out or Path(tempfile.mkdtemp(prefix="mjhop-release-"))
    shutil.copytree(args.source, out, dirs_exist_ok=True)
    store = Store(out)
    solutions = store.load_all({p.name: p for p in all_problems()}, unconverged=True)
    targets = {n: s for n, s in solutions.items() if (n in args.only if args.only else not s.converged)}
    targets = {n: replace(s, converged=False) for n, s in targets.items()}  # --only may name a converged one
    designs = [*solutions.values(), *load_dir(out / "fixed").values()]
    options = replace(SolverOptions(), release_siblings=args.siblings)
    t0 = time.perf_counter()
    with open_pool(args.jobs) as pool:
        released = pipeline.release(store, targets, designs, options, Workers(pool))
    print(f"release of {sorted(targets)} in {out}: {time.perf_counter() - t0:.0f} s, jobs {args.jobs}")
    print("| problem | attempt | status | iterations | wall s | cost |")
    print("|---|---|---|---|---|---|")
    for name, sol in sorted(released.items()):
        for r in sol.starts[len(targets[name].starts) :]:
            print(f"| {name} | {r.label} | {r.status} | {r.iterations} | {r.wall_s:.0f} | {r.cost:.5g} |")
        state = "converged" if sol.converged else "NOT converged"
        print(f"| {name} | kept: {sol.trajectory.label} | {state} | | | {sol.cost:.5g} |")


if __name__ == "__main__":
    main()
