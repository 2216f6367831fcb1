"""The robustness study over the 18 optima: nominal hops, Monte Carlo, return-map multipliers, per controller.

python tools/robustness_study.py [--optima models/optima] [--out results/robustness] [--samples 200] [--hops 20]

Controllers (`mjhop.studies.robustness.MODES`): open loop (T_m(t) on the clock), the baselines (`mjhop.sim.control`: SEA
PD with re-indexing, PEA feed-forward on the clock with the stance energy pump) and the periodic hybrid LQR
(`mjhop.sim.lqr`), all in MuJoCo at dt 1e-3 with native gear friction. Per optimum:

1. nominal: 100 hops under the LQR and the baseline: hops sustained, worst apex error over hops 3-100, mean
   per-hop cost / the optimiser's;
2. Monte Carlo: SAMPLES joint errors (5 % normal on k, zeta, m1, m2, j_rot, T_f; seed 0), HOPS hops, each
   controller: `robustness.summary` (survival, on target by the apex and by the fall height, over all hops
   and over hops 3-H, steady apex error p95, cost and cost-per-energy increase);
3. the motor constant K apart (it changes only the thermal cost): the costs' change at K -5 % and +5 %;
4. return-map multipliers: open loop from the variational equations and from MuJoCo (`mjhop.studies.stability`),
   and the closed loop in MuJoCo under the baseline and the LQR;
5. every single-parameter error of +-10 % under the LQR, HOPS hops: the runs that fail.

Each row records the content hash of the optimum it was computed from and the fingerprint of each
controller's code (`robustness.controller_fingerprint`); a row whose optimum changed is computed again, and
a row whose controller changed has that controller's numbers computed again (`tests/test_docs.py` fails
while docs/robustness holds a stale row).
Writes OUT/robustness.json and OUT/robustness.md (tables and the PEA vs SEA comparison).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from mjhop.fileio import atomic_write_text, dumps
from mjhop.model.params import ACTUATORS, COST_FUNCTIONS, TRANSMISSIONS
from mjhop.solution import load_dir
from mjhop.studies import robustness as rb
from mjhop.studies import stability

SINGLE = ("k", "zeta", "m1", "m2", "j_rot", "T_f", "contact", "timestep", "apex")
CONTROLLERS = ("open-loop", "tracking", "lqr")
NAMES = {"open-loop": "open loop", "tracking": "baseline", "lqr": "LQR"}


def nominal(sol, mode: str, hops: int = 100) -> dict:
    c = COST_FUNCTIONS.index(sol.problem.cost_fn)
    runs = rb.simulate(sol, rb.errors_matrix([{}]), rb.StudyOptions(mode=mode, hops=hops))
    apex = runs.apex[0, rb.STEADY_FROM :]
    return {
        "hops": int(runs.hops[0]),
        "apex_error_max": float(np.nanmax(np.abs(apex - 1.3)) / 1.3) if np.isfinite(apex).any() else None,
        "cost_ratio": float(np.nanmean(runs.costs[0, :, c]) / sol.costs_exact[sol.problem.cost_fn]),
    }


def multipliers(sol, redo: set[str], previous: dict) -> dict:
    if "open-loop" in redo:
        out = {"open-loop variational": stability.variational_map(sol).largest}
        out["open-loop MuJoCo"] = stability.mujoco_map(sol).largest
    else:
        out = {key: previous[key] for key in ("open-loop variational", "open-loop MuJoCo")}
    for mode in ("tracking", "lqr"):
        if mode not in redo:
            out[f"{mode} MuJoCo"] = previous[f"{mode} MuJoCo"]
            continue
        try:
            out[f"{mode} MuJoCo"] = stability.closed_loop_map(sol, rb.StudyOptions(mode=mode)).largest
        except RuntimeError:
            out[f"{mode} MuJoCo"] = None
    return out


def study(sol, samples: int, hops: int, previous: dict | None = None) -> dict:
    """One optimum's row; with `previous` (a row of the same optimum), only the controllers whose code
    changed are computed again."""
    fingerprints = {mode: rb.controller_fingerprint(mode) for mode in CONTROLLERS}
    if previous is None or previous.get("content_sha256") != sol.content_sha256():
        previous = {"nominal": {}, "monte_carlo": {}, "multipliers": {}}
        out: dict = {"motor_constant": {f"{e:+.0%}": rb.motor_constant_effect(sol, e) for e in (-0.05, 0.05)}}
        redo = set(CONTROLLERS)
    else:
        out = {"motor_constant": previous["motor_constant"]}
        redo = {m for m in CONTROLLERS if previous.get("controllers", {}).get(m) != fingerprints[m]}
    out.update(
        {
            "converged": sol.converged,
            "content_sha256": sol.content_sha256(),
            "controllers": fingerprints,
            "cost": sol.cost,
            "k": sol.k,
            "n": sol.n,
        }
    )
    out["nominal"] = {
        mode: nominal(sol, mode) if mode in redo else previous["nominal"][mode] for mode in ("tracking", "lqr")
    }
    errors = rb.monte_carlo(samples, 0, rb.DEFAULT_SPREAD)
    out["monte_carlo"] = {
        mode: rb.summary(rb.simulate(sol, errors, rb.StudyOptions(mode=mode, hops=hops)), sol, hops)
        if mode in redo
        else previous["monte_carlo"][mode]
        for mode in CONTROLLERS
    }
    out["multipliers"] = multipliers(sol, redo, previous["multipliers"])
    if "lqr" in redo:
        grid = rb.one_at_a_time({p: np.array([-0.1, 0.1]) for p in SINGLE})
        rows = rb.table(rb.simulate(sol, grid, rb.StudyOptions(mode="lqr", hops=hops)), sol, hops)
        out["single_failures_lqr"] = [r["errors"] for r in rows if r["hops"] < hops]
    else:
        out["single_failures_lqr"] = previous["single_failures_lqr"]
    return out


def _pct(v, spec=".0%") -> str:
    return "–" if v is None or not np.isfinite(v) else format(v, spec)


def _m(v) -> str:
    return "–" if v is None else f"{v:.3f}"


def markdown(results: dict, samples: int, hops: int) -> str:
    lines = [
        "# Robustness of the 18 optima (MuJoCo, dt 1e-3, native gear friction)",
        "",
        f"Made by `python tools/robustness_study.py --samples {samples} --hops {hops} --out docs/robustness` "
        "from `models/optima` (each row keyed by the optimum's content hash). Controllers: open loop (T_m(t) "
        "on the clock), the baseline (SEA: PD with re-indexing; PEA: feed-forward on the clock with the "
        "stance energy pump) and the periodic hybrid LQR of `mjhop.sim.lqr` (the same design for both).",
        "",
        f"Monte Carlo: {samples} draws of 5 % normal errors on k, zeta, m1, m2, j_rot, T_f (seed 0), "
        f"{hops} hops. Survival: every hop made, of any height. On target: every apex of hops 3-{hops} "
        "within 5 % of the fall height (apex minus the optimum's touchdown body height). Steady p95: the "
        f"95th percentile of the apex error over hops 3-{hops}, of the apex height. Cost: the median per-hop "
        "cost per unit of the hop's fall energy, against the optimum's.",
        "",
        "## Nominal (100 hops) and Monte Carlo",
        "",
        "| optimum | nominal LQR: hops / apex err / cost ratio | nominal baseline | MC open loop: survival / "
        "on target / steady p95 / cost | MC baseline | MC LQR | +-10 % failures under the LQR |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, r in results.items():
        cells = []
        for mode in ("lqr", "tracking"):
            n = r["nominal"][mode]
            cells.append(f"{n['hops']} / {_pct(n['apex_error_max'], '.2%')} / {n['cost_ratio']:.3f}")
        for mode in CONTROLLERS:
            mc = r["monte_carlo"][mode]
            cells.append(
                f"{_pct(mc['survival'])} / {_pct(mc['on_target_fall_steady'])} / "
                f"{_pct(mc['apex_error_p95_steady'], '.1%')} / "
                f"{_pct(mc['cost_per_energy_increase_median'], '+.1%')}"
            )
        lines.append(
            f"| {name}{'' if r['converged'] else ' (NOT CONVERGED)'} | "
            + " | ".join(cells)
            + f" | {', '.join(r['single_failures_lqr']) or 'none'} |"
        )
    lines += [
        "",
        "## Return-map multipliers (largest modulus)",
        "",
        "Open loop: the variational equations of the optimiser's model and central differences in MuJoCo "
        "(callback friction, dt 5e-5); closed loop: central differences in MuJoCo under the controller "
        "(dt 1e-3). Below 1: the hop returns to the optimum by itself.",
        "",
        "| optimum | open loop (variational) | open loop (MuJoCo) | agree within 5 % | baseline | LQR |",
        "|---|---|---|---|---|---|",
    ]
    for name, r in results.items():
        m = r["multipliers"]
        v, e = m["open-loop variational"], m["open-loop MuJoCo"]
        agree = "yes" if abs(e - v) <= 0.05 * v else f"**no** ({e / v - 1:+.0%})"
        lines.append(f"| {name} | {_m(v)} | {_m(e)} | {agree} | {_m(m['tracking MuJoCo'])} | {_m(m['lqr MuJoCo'])} |")
    lines += [
        "",
        "## The motor constant K (changes only the thermal loss)",
        "",
        "| optimum | C_therm at K -5 % / +5 % | C_el at K -5 % / +5 % |",
        "|---|---|---|",
    ]
    for name, r in results.items():
        k = r["motor_constant"]
        lines.append(
            f"| {name} | {k['-5%']['therm']:+.2%} / {k['+5%']['therm']:+.2%} | "
            f"{k['-5%']['el']:+.2%} / {k['+5%']['el']:+.2%} |"
        )
    lines += [
        "",
        "## PEA vs SEA under the same controller (the LQR): which is the more fragile?",
        "",
        "| transmission | cost | PEA on target / steady p95 / multiplier | SEA on target / steady p95 / "
        "multiplier | more robust (on target) |",
        "|---|---|---|---|---|",
    ]
    winners = {}
    for t in TRANSMISSIONS:
        for c in COST_FUNCTIONS:
            pea, sea = results.get(f"{t}-pea-{c}"), results.get(f"{t}-sea-{c}")
            if not (pea and sea):
                continue
            cells, scores = [], []
            for r in (pea, sea):
                mc = r["monte_carlo"]["lqr"]
                scores.append(mc["on_target_fall_steady"])
                cells.append(
                    f"{_pct(mc['on_target_fall_steady'])} / {_pct(mc['apex_error_p95_steady'], '.1%')} / "
                    f"{_m(r['multipliers']['lqr MuJoCo'])}"
                )
            verdict = "PEA" if scores[0] > scores[1] else ("SEA" if scores[1] > scores[0] else "equal")
            winners[(t, c)] = verdict
            lines.append(f"| {t} | {c} | {cells[0]} | {cells[1]} | {verdict} |")
    lines += ["", *_in_words(winners)]
    return "\n".join(lines) + "\n"


def _in_words(winners: dict[tuple[str, str], str]) -> list[str]:
    """The PEA-vs-SEA table in sentences, counted from it: overall, by cost function, by transmission."""
    if not winners:
        return []

    def count(keys) -> str:
        tally = {a: sum(winners[k] == a for k in keys) for a in ("PEA", "SEA", "equal")}
        return ", ".join(f"{a} {n}" for a, n in tally.items() if n) + f" of {len(keys)}"

    pea = sum(v == "PEA" for v in winners.values())
    sea = sum(v == "SEA" for v in winners.values())
    by_cost = "; ".join(f"C_{c}: {count([k for k in winners if k[1] == c])}" for c in COST_FUNCTIONS)
    by_transmission = "; ".join(f"{t}: {count([k for k in winners if k[0] == t])}" for t in TRANSMISSIONS)
    return [
        f"In words: with the same controller on both, PEA is on target more often in {pea} of the "
        f"{len(winners)} (transmission, cost) pairs and SEA in {sea}; the conjecture that PEA's energy-optimal "
        f"motions are the more fragile holds in the {sea} where SEA is ahead. By cost function ({by_cost}); by "
        f"transmission ({by_transmission})."
    ]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--optima", type=Path, default=Path("models/optima"))
    ap.add_argument("--out", type=Path, default=Path("results/robustness"))
    ap.add_argument("--samples", type=int, default=200)
    ap.add_argument("--hops", type=int, default=20)
    args = ap.parse_args()
    sols = load_dir(args.optima)
    path = args.out / "robustness.json"
    results = json.loads(path.read_text()) if path.exists() else {}
    order = [f"{t}-{a}-{c}" for t in TRANSMISSIONS for a in ACTUATORS for c in COST_FUNCTIONS]
    args.out.mkdir(parents=True, exist_ok=True)
    fingerprints = {mode: rb.controller_fingerprint(mode) for mode in CONTROLLERS}
    for name in [n for n in order if n in sols]:
        row = results.get(name, {})
        if row.get("content_sha256") == sols[name].content_sha256() and row.get("controllers") == fingerprints:
            continue
        t0 = time.perf_counter()
        results[name] = study(sols[name], args.samples, args.hops, row or None)
        results[name]["wall_s"] = time.perf_counter() - t0
        print(name, f"{results[name]['wall_s']:.0f} s", flush=True)
        atomic_write_text(path, dumps(results, indent=1))
    results = {n: results[n] for n in order if n in results and n in sols}
    atomic_write_text(path, dumps(results, indent=1))
    atomic_write_text(args.out / "robustness.md", markdown(results, args.samples, args.hops))
    print(args.out / "robustness.md")


if __name__ == "__main__":
    main()
