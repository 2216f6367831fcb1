"""The robustness study over the 18 optima: nominal tracking, +-10 % errors, Monte Carlo, return-map multipliers.

python tools/robustness_study.py [--optima models/optima] [--out results/robustness] [--samples 200]

Per optimum: (1) nominal tracking for 100 hops: worst apex error and worst per-hop cost / optimiser's cost;
(2) every single-parameter error of +-10 % under tracking, 20 hops: which runs fail; (3) Monte Carlo of
SAMPLES joint errors (5 % normal on k, zeta, m1, m2, j_rot, T_f, K), 20 hops, open loop and tracking:
survival, apex error p95, median cost increase; (4) the largest return-map multiplier, open loop and
tracking. Writes OUT/robustness.json and OUT/robustness.md (tables and the PEA vs SEA comparison).
Resumes: an optimum whose results are saved is skipped unless it changed (cost, k, n_r) since.

--sensitivity: per optimum, every single-parameter error from -20 % to +20 % (8 values), open loop and
tracking, 20 hops: OUT/sensitivity/<name>.png (worst apex error and cost change against the error) and
OUT/sensitivity/<name>.md (the table). Skips optima whose two files exist and were made from the same
optimum (OUT/sensitivity/optima.json).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from mjhop import robustness as rb
from mjhop.fileio import atomic_write_text
from mjhop.params import ACTUATORS, COST_FUNCTIONS, TRANSMISSIONS
from mjhop.solution import load_dir

SINGLE = ("k", "zeta", "m1", "m2", "j_rot", "T_f", "K", "contact", "timestep", "apex")


def monte_carlo(sol, samples: int) -> dict:
    out = {}
    for mode in ("open-loop", "tracking"):
        errors = rb.monte_carlo(samples, 0, rb.DEFAULT_SPREAD)
        mc = rb.simulate(sol, errors, rb.StudyOptions(mode=mode, hops=20))
        out[f"mc_{mode}"] = rb.summary(mc, sol, 20)
    return out


def fingerprint(sol) -> dict:
    """What identifies the optimum a saved result was computed on (a re-solved optimum gets new results):
    cost, k and n_r to 6 significant digits (a re-run of the same optimum differs in IPOPT's last digits)."""
    return {name: float(f"{value:.6g}") for name, value in
            (("cost", sol.cost), ("k", sol.trajectory.k), ("n_r", sol.trajectory.n_r))}  # fmt: skip


def study(sol, samples: int) -> dict:
    out: dict = {"converged": sol.converged, "optimum": fingerprint(sol)}
    c = COST_FUNCTIONS.index(sol.problem.cost_fn)
    nominal_cost = sol.costs_exact[sol.problem.cost_fn]
    runs = rb.simulate(sol, rb.errors_matrix([{}]), rb.StudyOptions(mode="tracking", hops=100))
    out["nominal"] = {
        "hops": int(runs.hops[0]),
        "apex_error_max": float(np.nanmax(np.abs(runs.apex[0] - 1.3)) / 1.3),
        "cost_ratio_max": float(np.nanmax(runs.costs[0, :, c]) / nominal_cost),
    }
    grid = rb.one_at_a_time({p: np.array([-0.1, 0.1]) for p in SINGLE})
    runs = rb.simulate(sol, grid, rb.StudyOptions(mode="tracking", hops=20))
    rows = rb.table(runs, sol, 20)
    out["single_failures"] = [r["errors"] for r in rows if r["hops"] < 20]
    out.update(monte_carlo(sol, samples))
    for mode in ("open-loop", "tracking"):
        mult = rb.return_map_multipliers(sol, rb.StudyOptions(mode=mode))
        out[f"multiplier_{mode}"] = float(np.abs(mult[0])) if np.all(np.isfinite(mult)) else None
    return out


SENSITIVITY = np.array([-0.2, -0.15, -0.1, -0.05, 0.05, 0.1, 0.15, 0.2])


def sensitivity(name: str, sol, out: Path) -> None:
    """The one-at-a-time study of one optimum, both modes: a figure and a table (see the module doc)."""
    from mjhop import figures

    grid = rb.one_at_a_time({p: SENSITIVITY for p in SINGLE})
    runs = {mode: rb.simulate(sol, grid, rb.StudyOptions(mode=mode, hops=20)) for mode in ("open-loop", "tracking")}
    title = f"{name}: one parameter wrong at a time (MuJoCo, 20 hops, dt 1e-3)"
    figures.save(figures.figure_sensitivity(title, runs, sol, 20), out / f"{name}.png")
    tables = {mode: rb.table(r, sol, 20) for mode, r in runs.items()}
    lines = [f"# {name}: one parameter wrong at a time", "", f"![{name}]({name}.png)", "",
             "| error | open loop: hops / worst apex error / cost change | tracking: hops / worst apex error / "
             "cost change |", "|---|---|---|"]  # fmt: skip
    for a, b in zip(tables["open-loop"], tables["tracking"], strict=True):
        cells = [f"{r['hops']}/{r['of']} / {r['apex_error_max']:.2%} / {r['cost_increase']:+.2%}" for r in (a, b)]
        lines.append(f"| {a['errors']} | {cells[0]} | {cells[1]} |")
    atomic_write_text(out / f"{name}.md", "\n".join(lines) + "\n")


def markdown(results: dict) -> str:
    lines = ["# Robustness of the 18 optima (MuJoCo, dt 1e-3)", "",
             "Survival: all 20 hops, of any height; on target: all 20 hops with every apex within 5 % of 1.3.", "",
             "| optimum | conv. | nominal 100 hops: hops / apex err / cost ratio | +-10 % failures | "
             "MC open loop: survival / on target / apex p95 / cost | MC tracking: survival / on target / apex p95 / "
             "cost | "
             "multiplier open / tracking |", "|---|---|---|---|---|---|---|"]  # fmt: skip
    for name, r in results.items():
        n, o, t = r["nominal"], r["mc_open-loop"], r["mc_tracking"]
        mo, mt = r["multiplier_open-loop"], r["multiplier_tracking"]
        lines.append(
            f"| {name} | {'yes' if r['converged'] else 'NO'} | {n['hops']} / {n['apex_error_max']:.2%} / "
            f"{n['cost_ratio_max']:.3f} | {', '.join(r['single_failures']) or 'none'} | "
            f"{o['survival']:.0%} / {_pct(o.get('on_target'))} / {o['apex_error_p95']:.1%} / "
            f"{o['cost_increase_median']:+.1%} | {t['survival']:.0%} / {_pct(t.get('on_target'))} / "
            f"{t['apex_error_p95']:.1%} / {t['cost_increase_median']:+.1%} | "
            f"{_m(mo)} / {_m(mt)} |"
        )
    lines += ["", "## PEA vs SEA: is PEA the more fragile? (Monte Carlo, open loop: on target; multiplier)", "",
              "| transmission | cost | PEA on target / multiplier | SEA on target / multiplier | more robust |",
              "|---|---|---|---|---|"]  # fmt: skip
    for t in TRANSMISSIONS:
        for c in COST_FUNCTIONS:
            pea, sea = results.get(f"{t}-pea-{c}"), results.get(f"{t}-sea-{c}")
            if not (pea and sea):
                continue
            ps = pea["mc_open-loop"].get("on_target", pea["mc_open-loop"]["survival"])
            ss = sea["mc_open-loop"].get("on_target", sea["mc_open-loop"]["survival"])
            verdict = "PEA" if ps > ss else ("SEA" if ss > ps else "equal")
            lines.append(f"| {t} | {c} | {ps:.0%} / {_m(pea['multiplier_open-loop'])} | {ss:.0%} / "
                         f"{_m(sea['multiplier_open-loop'])} | {verdict} |")  # fmt: skip
    return "\n".join(lines) + "\n"


def _pct(v) -> str:
    return "–" if v is None else f"{v:.0%}"


def _m(v) -> str:
    return "–" if v is None else f"{v:.3f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--optima", type=Path, default=Path("models/optima"))
    ap.add_argument("--out", type=Path, default=Path("results/robustness"))
    ap.add_argument("--samples", type=int, default=200)
    ap.add_argument("--redo-mc", action="store_true", help="recompute only the Monte Carlo part of saved results")
    ap.add_argument("--sensitivity", action="store_true", help="only the -20..+20 %% plots and tables per optimum")
    args = ap.parse_args()
    sols = load_dir(args.optima)
    if args.sensitivity:
        folder = args.out / "sensitivity"
        folder.mkdir(parents=True, exist_ok=True)
        index_path = folder / "optima.json"  # the optimum each figure and table was made from
        index = json.loads(index_path.read_text()) if index_path.exists() else {}
        for name in sorted(sols):
            files = (folder / f"{name}.png", folder / f"{name}.md")
            if index.get(name) != fingerprint(sols[name]) or not all(f.exists() for f in files):
                t0 = time.perf_counter()
                sensitivity(name, sols[name], folder)
                index[name] = fingerprint(sols[name])
                atomic_write_text(index_path, json.dumps(index, indent=1))
                print(name, f"{time.perf_counter() - t0:.0f} s", flush=True)
        return
    results = {}
    path = args.out / "robustness.json"
    if path.exists():
        results = json.loads(path.read_text())
    order = [f"{t}-{a}-{c}" for t in TRANSMISSIONS for a in ACTUATORS for c in COST_FUNCTIONS]
    for name in [n for n in order if n in sols]:
        current = name in results and results[name].get("optimum") == fingerprint(sols[name])
        if current and args.redo_mc:
            results[name].update(monte_carlo(sols[name], args.samples))
            print(name, "Monte Carlo redone", flush=True)
            atomic_write_text(path, json.dumps(results, indent=1))
        if current:
            continue
        if name in results:
            print(name, "optimum changed since its results were computed: recomputing", flush=True)
        t0 = time.perf_counter()
        results[name] = study(sols[name], args.samples)
        results[name]["wall_s"] = time.perf_counter() - t0
        print(name, f"{results[name]['wall_s']:.0f} s", flush=True)
        args.out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(path, json.dumps(results, indent=1))
    atomic_write_text(args.out / "robustness.md", markdown({n: results[n] for n in order if n in results}))
    print(args.out / "robustness.md")


if __name__ == "__main__":
    main()
