"""How the LQR's closed-loop multiplier in MuJoCo depends on the step of its central differences and the time
step: per optimum, the largest multiplier of `stability.closed_loop_map` (the LQR at the weight scale the
robustness study picked, piece by piece of its per-hop correction) and the Jacobian's dy/dy entry (the apex
height's own carry-over) at each (time step, difference step) pair.

python tools/closed_loop_convergence.py [--optima models/optima] [--study docs/robustness/robustness.json]
    [--pairs 1e-3:3e-4 1e-3:1e-3 1e-3:3e-3 1e-3:1e-2] [--jobs 2] [NAME ...]

The verdict's multiplier (`verdicts.ROBUSTNESS`, at most 0.5) is one such pair, the study's (dt 2.5e-4,
`robustness.NOMINAL_TIMESTEP`, step 1e-3); the default pairs are at the Monte Carlo's dt 1e-3. A closed loop
that saturates its torque and updates its feedback every few steps is not smooth at that scale, so a
multiplier that moves with the difference step is a property of the measurement as much as of the hopper;
where the columns agree the number can be read as the hopper's.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import json
from dataclasses import replace
from pathlib import Path

from return_map_convergence import optima_paths, pair  # tools/ is on the path of a script run from it

from mjhop.sim import lqr
from mjhop.sim.batch import StudyOptions
from mjhop.solution import load
from mjhop.studies import stability


def study_scales(path: Path) -> dict[str, float]:
    """The LQR weight scale the robustness study picked per optimum ({} where there is no study file)."""
    if not path.exists():
        return {}
    rows = json.loads(path.read_text())
    return {name: float(row["lqr_weights"]["scale"]) for name, row in rows.items() if "lqr_weights" in row}


def add_study_arguments(ap: argparse.ArgumentParser) -> None:
    """The arguments of a tool that measures named optima under the study's LQR: NAME ..., --optima, --study
    (where the weight scales come from) and --jobs."""
    ap.add_argument("names", nargs="*", help="optima to measure (default: all)")
    ap.add_argument("--optima", type=Path, default=Path("models/optima"))
    ap.add_argument("--study", type=Path, default=Path("docs/robustness/robustness.json"))
    ap.add_argument("--jobs", type=int, default=2)


def row(path: str, scale: float, pairs: list[tuple[float, float]]) -> str:
    sol = load(path)
    cells = []
    for dt, step in pairs:
        options = StudyOptions(mode="lqr", hops=1, timestep=dt, weights=replace(lqr.Weights(), scale=scale))
        try:
            m = stability.closed_loop_map(sol, options, step=step)
            cells.append(f"{m.largest:.3f} ({m.jacobian[0, 0]:+.3f})")
        except RuntimeError:
            cells.append("a perturbed hop failed")
    return f"| {sol.name} | {scale:g} | " + " | ".join(cells) + " |"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_study_arguments(ap)
    ap.add_argument("--pairs", type=pair, nargs="+", default=[(1e-3, 3e-4), (1e-3, 1e-3), (1e-3, 3e-3), (1e-3, 1e-2)])
    args = ap.parse_args()
    names, paths = optima_paths(ap, args.optima, args.names)
    scales = study_scales(args.study)
    chosen = [scales.get(n, lqr.Weights().scale) for n in names]
    head = " | ".join(f"dt {dt:g}, step {s:g}: largest (dy/dy)" for dt, s in args.pairs)
    print(f"| optimum | weight scale | {head} |")
    print("|---|---|" + "---|" * len(args.pairs))
    with cf.ProcessPoolExecutor(max(1, args.jobs)) as pool:
        for line in pool.map(row, paths, chosen, [args.pairs] * len(paths)):
            print(line, flush=True)


if __name__ == "__main__":
    main()
