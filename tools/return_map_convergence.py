"""How the MuJoCo return map converges to the variational one as the time step and the difference step shrink:
per optimum, the largest open-loop multiplier from CasADi's variational equations and from MuJoCo's central
differences (`stability.mujoco_map`, callback friction: the optimiser's own model) at each (time step,
difference step) pair, and the relative Frobenius distance of the two Jacobians.

python tools/return_map_convergence.py [--optima models/optima] [--pairs 5e-5:1e-3 2e-5:2e-4 1e-5:1e-4]
    [--jobs 2] [NAME ...]

A multiplier is the eigenvalue of a matrix: where two are close (a near-defective pair) or one sits at 1, a
small error in the matrix moves it a lot, so the distance of the Jacobians is the measure that says whether
the two maps agree; the multipliers follow where the maps converge.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
from pathlib import Path

import numpy as np

from mjhop.solution import load, load_dir
from mjhop.studies import stability


def pair(text: str) -> tuple[float, float]:
    """An argparse type: TIMESTEP:STEP, a time step in (0, 1e-3] and a difference step in (0, 1e-2]."""
    try:
        dt, step = (float(x) for x in text.split(":"))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"{text!r}: give TIMESTEP:STEP, e.g. 2e-5:2e-4") from exc
    if not (0 < dt <= 1e-3 and 0 < step <= 1e-2):
        raise argparse.ArgumentTypeError(f"{text!r}: the time step must be in (0, 1e-3], the step in (0, 1e-2]")
    return dt, step


def optima_paths(ap: argparse.ArgumentParser, optima: Path, names: list[str]) -> tuple[list[str], list[str]]:
    """(names, solution file paths) of the optima named (all in `optima` when none is); a name without its file
    is a usage error."""
    names = names or sorted(load_dir(optima))
    paths = [str(optima / f"{n}.json") for n in names]
    for p in paths:
        if not Path(p).exists():
            ap.error(f"{p}: no such optimum")
    return names, paths


def row(path: str, pairs: list[tuple[float, float]]) -> str:
    sol = load(path)
    var = stability.variational_map(sol)
    cells = []
    for dt, step in pairs:
        mj = stability.mujoco_map(sol, timestep=dt, step=step)
        distance = np.linalg.norm(mj.jacobian - var.jacobian) / np.linalg.norm(var.jacobian)
        cells.append(f"{mj.largest:.3f} / {distance:.3f}")
    return f"| {sol.name} | {var.largest:.3f} | " + " | ".join(cells) + " |"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("names", nargs="*", help="optima to measure (default: all)")
    ap.add_argument("--optima", type=Path, default=Path("models/optima"))
    ap.add_argument("--pairs", type=pair, nargs="+", default=[(5e-5, 1e-3), (2e-5, 2e-4), (1e-5, 1e-4)])
    ap.add_argument("--jobs", type=int, default=2)
    args = ap.parse_args()
    _, paths = optima_paths(ap, args.optima, args.names)
    head = " | ".join(f"MuJoCo dt {dt:g}, step {s:g}: largest / distance" for dt, s in args.pairs)
    print(f"| optimum | variational largest | {head} |")
    print("|---|---|" + "---|" * len(args.pairs))
    with cf.ProcessPoolExecutor(max(1, args.jobs)) as pool:
        for line in pool.map(row, paths, [args.pairs] * len(paths)):
            print(line, flush=True)


if __name__ == "__main__":
    main()
