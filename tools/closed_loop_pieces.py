"""Why the LQR's closed-loop multiplier is measured piece by piece, with c's column on the piece's own side: per
optimum, the largest multiplier and the apex per unit c (the Jacobian's y row, c column) of each piece of the
per-hop correction (`stability.closed_loop_pieces`) with c's column one-sided on the piece's side of c = 0 (what
the study reports), central across c = 0 (the piece and its mirror image), and on the whole law across c = 0
(raising on one side, lowering on the other), beside the rise per unit c the law uses; then one hop of the
study's law started at c = -C0 and +C0 from the nominal apex: c after the hop, and the apex error.

python tools/closed_loop_pieces.py [--optima models/optima] [--study docs/robustness/robustness.json]
    [--timestep 1.25e-5] [--step 1e-3] [--c0 0.01] [--jobs 2] [NAME ...]

The LQR at the weight scale the robustness study picked (`closed_loop_convergence.study_scales`); the study's
multiplier is the "own side" column's largest (`verdicts.ROBUSTNESS`, at most 0.5). Where the stance torque
sits at T_mmax the plant does not follow a family's mirror image, so the "across" column averages the
family's response with a clipped one.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
from dataclasses import replace

import numpy as np
from closed_loop_convergence import add_study_arguments, study_scales  # tools/ is on the path of a script run from it
from return_map_convergence import optima_paths

from mjhop.sim import batch, lqr
from mjhop.sim.batch import StudyOptions, errors_matrix
from mjhop.solution import load
from mjhop.studies import robustness as rb
from mjhop.studies import stability


def apex_per_c(m: stability.ReturnMap) -> float | None:
    """The apex height's change per unit c over one hop (None where the piece has no c)."""
    return float(m.jacobian[m.coordinates.index("y"), -1]) if m.coordinates[-1] == "c" else None


def cell(m: stability.ReturnMap) -> str:
    dy = apex_per_c(m)
    return f"{m.largest:.3f}" + (f" ({dy:+.3f})" if dy is not None else "")


def one_hop_from(sol, options: StudyOptions, c0: float) -> str:
    """c after one hop of the study's law started at c0 from the nominal apex, and that hop's apex error [l0]."""
    runs = rb.simulate(sol, errors_matrix([{}]), replace(options, hops=1), controller_state=np.array([c0]))
    error = float(runs.apex[0, 0] - sol.params.apex_height)
    return f"{c0:+g} -> {float(runs.apex_controller[0, 0]):+.4f} (apex {error:+.1e})"


def row(path: str, scale: float, timestep: float, step: float, c0: float) -> str:
    sol = load(path)
    options = StudyOptions(mode="lqr", hops=1, timestep=timestep, weights=replace(lqr.Weights(), scale=scale))
    law = batch.lqr_law(sol, options)
    cells = []
    try:
        own = stability.closed_loop_pieces(sol, options, step=step)
        across = stability.closed_loop_pieces(sol, options, step=step, c_column="across")
        whole = stability.closed_loop_pieces(sol, options, step=step, c_column="whole law")[0]
    except RuntimeError:
        return f"| {sol.name} | {scale:g} | a perturbed hop failed |"
    for i in range(2):
        cells += [cell(own[i]), cell(across[i]), f"{law.rise[i]:.3f}" if law.apex_gain else "off"]
    cells.append(cell(whole))
    cells += [one_hop_from(sol, options, -c0), one_hop_from(sol, options, c0)] if law.apex_gain else ["off", "off"]
    return f"| {sol.name} | {scale:g} | " + " | ".join(cells) + " |"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_study_arguments(ap)
    ap.add_argument("--timestep", type=float, default=stability.CLOSED_LOOP_TIMESTEP)
    ap.add_argument("--step", type=float, default=1e-3, help="the apex error the differences are taken over [l0]")
    ap.add_argument("--c0", type=float, default=0.01, help="the correction the one-hop runs start from")
    args = ap.parse_args()
    names, paths = optima_paths(ap, args.optima, args.names)
    scales = study_scales(args.study)
    print(f"LQR closed loop by piece, dt {args.timestep:g}, difference step {args.step:g}; per piece: largest")
    print("multiplier (apex per unit c), c's column on the piece's own side / across c = 0, and the law's rise\n")
    print(
        "| optimum | scale | raise: own side | raise: across | raise: rise | lower: own side | lower: across | "
        f"lower: rise | whole law across | one hop from c = -{args.c0:g} | from c = +{args.c0:g} |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    with cf.ProcessPoolExecutor(args.jobs) as pool:
        jobs = [
            pool.submit(row, p, scales.get(n, lqr.Weights().scale), args.timestep, args.step, args.c0)
            for n, p in zip(names, paths, strict=True)
        ]
        for job in jobs:
            print(job.result(), flush=True)


if __name__ == "__main__":
    main()
