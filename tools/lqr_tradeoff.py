"""The LQR's one weight: what a stiffer state weight buys in robustness and costs in energy, per optimum.

python tools/lqr_tradeoff.py [NAME ...] [--scales 0.01 0.1 1 10] [--samples 50] [--seed 0] [--multipliers]
                             [--out docs/robustness]

For each optimum (default: the PEA and SEA oscillation/clamping extremes frictionless-pea-therm,
frictionless-pea-mech, frictionless-sea-el) and each `lqr.Weights.scale`: the nominal per-hop cost over 20 hops
(at `robustness.NOMINAL_TIMESTEP`) against the optimiser's, and the Monte Carlo (SAMPLES draws, 5 % errors,
seed SEED, 20 hops, dt 1e-3) share of runs on target over hops 3-20 and median cost increase, per run and per unit
of fall energy (the study's measure); with --multipliers, the closed loop's largest return-map multiplier at
`stability.CLOSED_LOOP_TIMESTEP` (`tuning.largest_multiplier`, as the weight tuning measures it). Writes
OUT/lqr_tradeoff.png (cost ratio against on target, one line per optimum) and OUT/lqr_tradeoff.md (the table).
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

from mjhop.fileio import atomic_write_text
from mjhop.sim import lqr
from mjhop.solution import load
from mjhop.studies import robustness as rb
from mjhop.studies import stability
from mjhop.studies.tuning import largest_multiplier

DEFAULT = ("frictionless-pea-therm", "frictionless-pea-mech", "frictionless-sea-el")


def point(sol, scale: float, samples: int, seed: int, multiplier: bool) -> dict:
    """One scale's nominal hop (20 hops at `robustness.NOMINAL_TIMESTEP`, where a grazing touchdown is
    resolved as the study checks it), Monte Carlo (at the study's dt 1e-3) and, if `multiplier`, the closed
    loop's largest multiplier at `stability.CLOSED_LOOP_TIMESTEP` (None where not measured or a perturbed hop
    fails)."""
    opts = rb.StudyOptions(mode="lqr", hops=20, weights=lqr.Weights(scale=scale))
    checked = replace(opts, timestep=rb.NOMINAL_TIMESTEP)
    nominal = rb.nominal(sol, checked)
    mc = rb.summary(rb.simulate(sol, rb.monte_carlo(samples, seed, rb.DEFAULT_SPREAD), opts), sol, 20)
    return {
        "scale": scale,
        "hops": nominal["hops"],
        "cost_ratio": nominal["cost_ratio"],
        "on_target": mc["on_target_fall_steady"],
        "cost_increase": mc["cost_increase_median"],
        "cost_per_energy_increase": mc["cost_per_energy_increase_median"],
        "multiplier": largest_multiplier(sol, replace(opts, timestep=stability.CLOSED_LOOP_TIMESTEP))
        if multiplier
        else None,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="*", default=list(DEFAULT))
    ap.add_argument("--optima", type=Path, default=Path("models/optima"))
    ap.add_argument("--scales", type=float, nargs="+", default=[0.01, 0.1, 1.0, 10.0])
    ap.add_argument("--samples", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0, help="the Monte Carlo's seed (the weight tuning's is 1)")
    ap.add_argument("--multipliers", action="store_true", help="measure each closed loop's largest multiplier")
    ap.add_argument("--out", type=Path, default=Path("docs/robustness"))
    args = ap.parse_args()
    if args.samples < 1:
        ap.error(f"--samples {args.samples}: need at least 1")
    if not all(scale > 0 for scale in args.scales):
        ap.error(f"--scales {' '.join(f'{s:g}' for s in args.scales)}: give positive weight scales")
    missing = [name for name in args.names if not (args.optima / f"{name}.json").exists()]
    if missing:
        ap.error(f"no optimum {', '.join(missing)} in {args.optima}")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from mjhop.present import figures

    sols = {name: load(args.optima / f"{name}.json") for name in args.names}
    lines = [
        "# The LQR's weight: cost against robustness",
        "",
        f"`python tools/lqr_tradeoff.py {' '.join(args.names)} --samples {args.samples} --seed {args.seed}"
        f"{' --multipliers' if args.multipliers else ''}`: nominal per-hop cost over 20 hops against the "
        "optimiser's, the Monte Carlo share on target (hops 3-20, 5 % of the fall height) and median cost increase "
        "(per run, and per unit of fall energy as the study measures it), and the closed loop's largest "
        f"multiplier where measured, per `lqr.Weights.scale` (MuJoCo: the nominal hop at dt "
        f"{rb.NOMINAL_TIMESTEP:g}, "
        "`robustness.NOMINAL_TIMESTEP`, where the study checks it, the multiplier at dt "
        f"{stability.CLOSED_LOOP_TIMESTEP:g}, `stability.CLOSED_LOOP_TIMESTEP`, the Monte Carlo at 1e-3; "
        "frictionless-pea-therm's nominal hop is resolved only at finer steps, `robustness.RESOLUTION`).",
        "",
        f"LQR code: `{rb.controller_fingerprint('lqr')}` (`robustness.controller_fingerprint`).",
        "",
        "Optima (content hashes, `Solution.content_sha256`): "
        + ", ".join(f"{name} `{sols[name].content_sha256()}`" for name in args.names)
        + ".",
        "",
        "| optimum | scale | nominal hops | nominal cost ratio | MC on target | MC median cost increase | "
        "per unit of fall energy | multiplier |",
        "|---|---|---|---|---|---|---|---|",
    ]
    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    for name in args.names:
        sol = sols[name]
        points = [point(sol, s, args.samples, args.seed, args.multipliers) for s in args.scales]
        for p in points:
            mult = "–" if p["multiplier"] is None else f"{p['multiplier']:.3f}"
            lines.append(
                f"| {name} | {p['scale']:g} | {p['hops']} | {p['cost_ratio']:.3f} | {p['on_target']:.0%} | "
                f"{p['cost_increase']:+.1%} | {p['cost_per_energy_increase']:+.1%} | {mult} |"
            )
            print(name, p, flush=True)
        ax.plot([p["on_target"] for p in points], [p["cost_ratio"] for p in points], "o-", label=name)
        for p in points:
            ax.annotate(f"{p['scale']:g}", (p["on_target"], p["cost_ratio"]), fontsize=7)
    ax.set_xlabel("Monte Carlo: share of runs on target (hops 3-20)")
    ax.set_ylabel("nominal per-hop cost / optimiser's")
    ax.set_yscale("log")
    ax.legend(fontsize=8)
    ax.set_title("LQR weight scale (labels): robustness against cost")
    fig.tight_layout()
    figures.save(fig, args.out / "lqr_tradeoff.png")
    atomic_write_text(args.out / "lqr_tradeoff.md", "\n".join(lines) + "\n\n![trade-off](lqr_tradeoff.png)\n")


if __name__ == "__main__":
    main()
