"""Benchmark of the chain pass of `mjhop reproduce` on saved optima, as if they had all been solved now.

    python tools/bench_chain.py [--from models/optima] [--out DIR] [--jobs N]

Copies the solution files of --from into DIR (default: a temporary folder) and runs `reproduce._chain`
there with every converged optimum as a target (a fresh `mjhop reproduce` chains the optima it has just
solved, which is the same start). Prints the wall time and, per problem, the cost before and after and
where the kept optimum came from; the improved files are left in DIR.
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
from pathlib import Path

from mjhop.model.problem import all_problems
from mjhop.ocp.options import SolverOptions
from mjhop.ocp.tasks import open_pool
from mjhop.studies import pipeline
from mjhop.studies.pipeline import Workers
from mjhop.studies.store import Store


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--from", dest="source", type=Path, default=Path("models/optima"))
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--jobs", type=int, default=len(os.sched_getaffinity(0)))
    args = ap.parse_args()
    out = args.out or Path(tempfile.mkdtemp(prefix="mjhop-chain-"))
    out.mkdir(parents=True, exist_ok=True)
    for f in [*args.source.glob("*.json"), *args.source.glob("*.npz")]:
        shutil.copy2(f, out / f.name)
    problems = all_problems()
    store = Store(out)
    before = store.load_all({p.name: p for p in problems}, unconverged=True)
    t0 = time.perf_counter()
    with open_pool(args.jobs) as pool:
        after = pipeline.chain(store, before, list(before), SolverOptions(), Workers(pool))
    print(f"chain pass over {len(before)} saved optima in {out}: {time.perf_counter() - t0:.0f} s, jobs {args.jobs}")
    print("| problem | converged | cost before | cost after | change | kept optimum from |")
    print("|---|---|---|---|---|---|")
    for name in sorted(after):
        old, new = before[name], after[name]
        change = f"{new.cost / old.cost - 1:+.2%}"
        print(f"| {name} | {new.converged} | {old.cost:.5g} | {new.cost:.5g} | {change} | {new.trajectory.label} |")


if __name__ == "__main__":
    main()
