"""Local mesh refinement against the re-integration error: each optimum's mesh split where its collocation
residual concentrates and the optimum solved again there from itself, as the study's accuracy check does
(`fallbacks.refine_locally_many`: one IPOPT call at the paper's smoothing, k and n_r free; where that does not
converge, the polish's continuation on the refined mesh, which the knee's sharp friction needs), and
re-integrated (`accuracy.check`).

python tools/mesh_refinement.py [--optima models/optima] [--names N ...] [--share 0.01] [--split 4]
    [--rounds 1] [--target 1e-4 1e-3] [--out DIR] [--uniform 48/40/48 72/60/72]

Only the optima whose re-integration misses the target (apex error, cost error: default 1e-4 and 1e-3, the
accuracy the study requires) are refined, each until it meets it or the rounds are used up. Prints per
optimum and round: the mesh's intervals, the re-integration's apex and cost errors, the cost against the
optimum's, and the solve's status, iterations and wall time. --out DIR saves each optimum's last refined
solution there (its file keeps the non-uniform mesh), for `mjhop check` and `mjhop validate`. --uniform GRID
... solves each refined optimum again on these uniform meshes (one release each), which says whether the
optimum it moved to exists there too.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from mjhop.model.params import ParameterError
from mjhop.model.trajectory import Grid, Step
from mjhop.ocp import fallbacks, mesh, solver
from mjhop.ocp.options import SolverOptions
from mjhop.solution import load_dir
from mjhop.verify import accuracy


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--optima", type=Path, default=Path("models/optima"))
    ap.add_argument("--names", nargs="+", default=None, help="default: every optimum")
    ap.add_argument("--share", type=float, default=0.01, help="split intervals at this share of the worst estimate")
    ap.add_argument("--split", type=int, default=4)
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--target", type=float, nargs=2, default=[1e-4, 1e-3], metavar=("APEX", "COST"))
    ap.add_argument("--out", type=Path, default=None, help="save the refined solutions in this folder")
    ap.add_argument("--uniform", nargs="*", default=[], help="uniform meshes N1/N2/N3 to solve the result on")
    args = ap.parse_args()
    if not (0 < args.share <= 1 and args.split >= 2 and args.rounds >= 1):
        ap.error("--share in (0, 1], --split at least 2, --rounds at least 1")
    try:
        uniform = [Grid(tuple(int(v) for v in g.split("/"))) for g in args.uniform]
    except (ValueError, ParameterError) as exc:
        ap.error(f"--uniform: give meshes as N1/N2/N3 with at least 2 intervals each ({exc})")
    optima = load_dir(args.optima)
    names = args.names or sorted(optima)
    unknown = [n for n in names if n not in optima]
    if unknown:
        ap.error(f"not in {args.optima}: {', '.join(unknown)}")
    options = SolverOptions()
    print("| optimum | round | intervals | apex error | cost error | cost vs optimum | k | solve |")
    print("|---|---|---|---|---|---|---|---|")
    apex_target, cost_target = args.target

    def met(record: dict) -> bool:
        return abs(record["apex_error"]) <= apex_target and abs(record["cost_rel_error"]) <= cost_target

    for name in names:
        current = optima[name]
        before = accuracy.check(current)
        print(
            f"| {name} | 0 | {'/'.join(map(str, current.grid.intervals))} | {before['apex_error']:+.1e} | "
            f"{before['cost_rel_error']:+.1e} | | {current.k:.1f} | {'meets the target' if met(before) else ''} |",
            flush=True,
        )
        if met(before):
            continue
        for round_ in range(1, args.rounds + 1):
            t0 = time.perf_counter()
            refined = fallbacks.refine_locally_many([current], options, share=args.share, split=args.split)
            wall = time.perf_counter() - t0
            if current.name not in refined:
                grid = mesh.refined_grid(current, share=args.share, split=args.split)
                solve = f"release and polish did not converge ({wall:.0f} s)"
                print(f"| {name} | {round_} | {'/'.join(map(str, grid.intervals))} | | | | | {solve} |", flush=True)
                break
            current = refined[current.name]
            last = current.starts[-1]
            how = "release failed; polish" if last.origin.step is Step.POLISH else "release"
            solve = f"{how}: {last.status} ({last.iterations} it, {wall:.0f} s)"
            print_row(name, str(round_), current, optima[name], solve)
            if args.out is not None:
                args.out.mkdir(parents=True, exist_ok=True)
                current.save(args.out)
            if met(accuracy.check(current)):
                break
        for grid in uniform if current is not optima[name] else []:
            t0 = time.perf_counter()
            out = solver.release(current.problem, current.trajectory, grid, options)
            solve = f"release: {out.record.status} ({out.record.iterations} it, {time.perf_counter() - t0:.0f} s)"
            if out.record.converged and out.trajectory is not None:
                again = solver.finish(current.problem, out, options, [], 0.0)
                print_row(name, "uniform", again, optima[name], solve)
            else:
                print(f"| {name} | uniform | {'/'.join(map(str, grid.intervals))} | | | | | {solve} |", flush=True)


def print_row(name: str, label: str, solution, optimum, solve: str) -> None:
    """One table row: the solution's mesh, re-integration errors, cost against the optimum's, k, the solve."""
    rec = accuracy.check(solution)
    change = solution.cost / optimum.cost - 1
    print(
        f"| {name} | {label} | {'/'.join(map(str, solution.grid.intervals))} | {rec['apex_error']:+.1e} | "
        f"{rec['cost_rel_error']:+.1e} | {change:+.2e} | {solution.k:.1f} | {solve} |",
        flush=True,
    )


if __name__ == "__main__":
    main()
