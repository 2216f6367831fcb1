"""FATROP against IPOPT + MUMPS on the same hop NLP, the same start, in one run.

    python tools/bench_fatrop.py [--optima models/optima] [--names N ...] [--grids 24/20/24 48/40/48]
        [--max-iter 3000]

Per optimum and grid, the start a polish makes: the shipped optimum interpolated onto the grid, at the paper's
smoothing, k and n_r free. Three solves from it:

- IPOPT + MUMPS on the project's transcription (`collocation.Transcription`, the "near" call of
  `solver.ipopt_solver`): the reference;
- IPOPT + MUMPS on its stage-wise form (`stagewise.Stagewise`: the same NLP with the design, the durations and
  the apex state carried through every stage), which separates the formulation's effect from the solver's;
- FATROP on the stage-wise form (`stagewise.fatrop_solver`).

Prints per solve: whether it converged, iterations, wall seconds, milliseconds per iteration, the objective
reached; FATROP's ratios to the reference per iteration and per solve; and per grid the two forms' sizes
(variables, and per stage the states, controls and own constraints).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import casadi as ca
import numpy as np

from mjhop.model.trajectory import Grid
from mjhop.ocp.options import Budget, SolverOptions
from mjhop.ocp.solver import ipopt_options, ipopt_solver, transcription
from mjhop.ocp.stagewise import Stagewise, fatrop_solver
from mjhop.solution import load_dir

DEFAULT_NAMES = ("frictionless-pea-mech", "ballscrew-sea-el", "knee-pea-therm")  # one per transmission


def timed(solver: ca.Function, **inputs) -> dict:
    """One call: converged, iterations, wall [s], objective."""
    t0 = time.perf_counter()
    res = solver(**inputs)
    wall = time.perf_counter() - t0
    stats = solver.stats()
    return {
        "converged": bool(stats.get("success", False)),
        "iterations": int(stats.get("iter_count", 0)),
        "wall": wall,
        "f": float(res["f"]),
    }


def compare(solution, grid: Grid, max_iter: int) -> dict[str, dict]:
    """The three solves of one optimum on one grid (module doc)."""
    options = SolverOptions()
    budget = Budget(max_iter, 600.0)
    problem = solution.problem
    tc = transcription(problem.actuator, grid)
    sw = Stagewise(tc)
    params = problem.params
    lbx, ubx = tc.bounds(params)
    x0 = np.clip(tc.pack(solution.trajectory, params.T_mmax), lbx, ubx)
    par = tc.parameters(params, problem.cost_fn, sigma=options.sigma, alpha=options.alpha)
    common = {"p": par}
    staged = {
        "x0": sw.from_transcription(x0),
        "lbx": sw.from_transcription(lbx),
        "ubx": sw.from_transcription(ubx),
        "lbg": sw.nlp["lbg"],
        "ubg": sw.nlp["ubg"],
        **common,
    }
    reference = ipopt_solver(problem.actuator, grid, "near", budget, options)
    ipopt_staged = ca.nlpsol("staged", "ipopt", sw.nlp["nlp"], ipopt_options("near", budget, options))
    return {
        "IPOPT": timed(reference, x0=x0, lbx=lbx, ubx=ubx, lbg=tc.nlp["lbg"], ubg=tc.nlp["ubg"], **common),
        "IPOPT stage-wise": timed(ipopt_staged, **staged),
        "FATROP stage-wise": timed(fatrop_solver(sw, tol=options.tol, max_iter=max_iter), **staged),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--optima", type=Path, default=Path("models/optima"))
    ap.add_argument("--names", nargs="+", default=list(DEFAULT_NAMES))
    ap.add_argument("--grids", nargs="+", default=["24/20/24", "48/40/48"])
    ap.add_argument("--max-iter", type=int, default=3000)
    args = ap.parse_args()
    optima = load_dir(args.optima)
    unknown = [n for n in args.names if n not in optima]
    if unknown:
        ap.error(f"not in {args.optima}: {', '.join(unknown)}")
    try:
        grids = [Grid(tuple(int(v) for v in g.split("/"))) for g in args.grids]
    except ValueError:
        ap.error("--grids: give intervals per phase as N1/N2/N3, e.g. 24/20/24")
    print("| optimum | grid | solver | converged | iterations | wall s | ms / iteration | objective |")
    print("|---|---|---|---|---|---|---|---|")
    for name in args.names:
        for grid in grids:
            runs = compare(optima[name], grid, args.max_iter)
            for solver, r in runs.items():
                per = 1e3 * r["wall"] / max(r["iterations"], 1)
                print(
                    f"| {name} | {'/'.join(map(str, grid.intervals))} | {solver} | {'yes' if r['converged'] else 'no'} "
                    f"| {r['iterations']} | {r['wall']:.2f} | {per:.2f} | {r['f']:.6f} |",
                    flush=True,
                )
            sw = Stagewise(transcription(optima[name].problem.actuator, grid))
            print(
                f"|  |  | sizes | variables {sw.tc.nw} compact, {sw.nw} stage-wise; per stage "
                f"{min(sw.nx)}-{max(sw.nx)} states, {min(sw.nu[:-1])}-{max(sw.nu)} controls, "
                f"{min(sw.nlp['ng'])}-{max(sw.nlp['ng'])} constraints | | | | |",
                flush=True,
            )
            ref, fat = runs["IPOPT"], runs["FATROP stage-wise"]
            per_iter = (fat["wall"] / max(fat["iterations"], 1)) / (ref["wall"] / max(ref["iterations"], 1))
            print(f"|  |  | FATROP / IPOPT | | | {fat['wall'] / ref['wall']:.2f}x | {per_iter:.2f}x | |", flush=True)


if __name__ == "__main__":
    main()
