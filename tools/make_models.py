"""Regenerate models/: the MJCF of each optimum, and a copy of the solution files they come from.

python tools/make_models.py [--from results] [--to models]

models/optima/ keeps the solutions (npz + json) so that tests can rebuild and replay the models without
re-solving; tests/test_models.py regenerates every .xml from them and compares the text.
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

from mjhop.sim.mjcf import write_models
from mjhop.solution import load_dir


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--from", dest="source", type=Path, default=Path("results"), help="solution directory")
    ap.add_argument("--to", dest="target", type=Path, default=Path("models"))
    args = ap.parse_args()
    sols = load_dir(args.source)
    if not sols:
        raise SystemExit(f"no solutions in {args.source}: run `mjhop reproduce --out {args.source}` first")
    optima = args.target / "optima"
    optima.mkdir(parents=True, exist_ok=True)
    for name in sols:
        for suffix in (".npz", ".json"):  # the .json last: a solution is complete when its .json exists
            shutil.copyfile(args.source / f"{name}{suffix}", optima / f"{name}{suffix}")
    for path in write_models(load_dir(optima), args.target):
        print(path)


if __name__ == "__main__":
    main()
