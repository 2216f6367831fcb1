"""The texture of MuJoCo's one-hop map: how far the apex after one hop strays from a straight line in the apex
offset it starts from, per time step, open loop and under the study's LQR.

python tools/hop_texture.py [--optima models/optima] [--study docs/robustness/robustness.json]
    [--timesteps 2.5e-4 5e-5 1.25e-5] [--span 3e-4] [--points 25] [NAME ...]

Per optimum and time step: one hop from the optimum's apex raised by `points` offsets evenly over +-span [l0]
(open loop: T_m(t) on the clock; the LQR at the weight scale the robustness study picked, its per-hop
correction off), a straight line fitted to the apex heights reached, and the largest residual [l0] beside
the line's slope over the span. A residual near slope x span makes a central difference over that step a
measurement of the texture (where on the step grid the foot first meets the soft floor), not of the map.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from closed_loop_convergence import study_scales  # tools/ is on the path of a script run from it
from return_map_convergence import optima_paths

from mjhop.model.dynamics import LAYOUTS
from mjhop.sim import batch, lqr
from mjhop.solution import load
from mjhop.studies import robustness as rb


def texture(sol, mode: str, timestep: float, span: float, points: int, scale: float) -> tuple[float, float]:
    """(largest residual [l0], slope [-]) of the apex height after one hop against the starting apex offset."""
    options = rb.StudyOptions(mode=mode, hops=1, timestep=timestep, weights=lqr.Weights(scale=scale))
    offsets = np.linspace(-span, span, points)
    states = np.zeros((points, len(LAYOUTS[sol.problem.actuator].flight)))
    states[:, 0] = offsets
    law = batch.lqr_law(sol, options).replaced(apex_gain=0.0) if mode == "lqr" else None
    runs = rb.simulate(sol, rb.errors_matrix([{}] * points), options, states, law=law)
    if np.any(runs.hops < 1):
        raise RuntimeError(f"{sol.name}: a hop from an offset apex failed at dt {timestep:g} under {mode}")
    apex = runs.apex[:, 0]
    slope, intercept = np.polyfit(offsets, apex, 1)
    return float(np.abs(apex - (slope * offsets + intercept)).max()), float(slope)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("names", nargs="*", help="optima to measure (default: all)")
    ap.add_argument("--optima", type=Path, default=Path("models/optima"))
    ap.add_argument("--study", type=Path, default=Path("docs/robustness/robustness.json"))
    ap.add_argument("--timesteps", type=float, nargs="+", default=[2.5e-4, 5e-5, 1.25e-5])
    ap.add_argument("--span", type=float, default=3e-4)
    ap.add_argument("--points", type=int, default=25)
    args = ap.parse_args()
    if args.span <= 0 or args.points < 3 or any(dt <= 0 for dt in args.timesteps):
        ap.error("--span and --timesteps need positive numbers, --points at least 3")
    names, paths = optima_paths(ap, args.optima, args.names)
    scales = study_scales(args.study)
    modes = ("open-loop", "lqr")
    head = " | ".join(f"{mode} dt {dt:g}: residual [l0] (slope)" for mode in modes for dt in args.timesteps)
    print(f"| optimum | {head} |")
    print("|---|" + "---|" * (2 * len(args.timesteps)))
    for name, path in zip(names, paths, strict=True):
        sol = load(path)
        scale = scales.get(name, lqr.Weights().scale)
        cells = []
        for mode in modes:
            for dt in args.timesteps:
                residual, slope = texture(sol, mode, dt, args.span, args.points, scale)
                cells.append(f"{residual:.1e} ({slope:+.3f})")
        print(f"| {name} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
