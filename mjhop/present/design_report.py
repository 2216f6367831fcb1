"""The answer for a design (`mjhop design`), as a reader looks at it: DIR/design.md in SI units (the
recommendation, each optimum's numbers, where the energy goes) with the MuJoCo media of the recommended optima:
an off-screen video (and its first frame) of each, and a Rerun recording of the first.

Nothing is solved here: the numbers are `studies.recommend`'s, the media fresh MuJoCo replays of its optima.
"""

from __future__ import annotations

import math
from pathlib import Path

from mjhop.fileio import atomic_write_text
from mjhop.studies.recommend import DesignAnswer, OptimumSI
from mjhop.verify import verdicts

COST_NAMES = {"mech": "positive motor work", "therm": "copper loss", "el": "positive electrical energy"}


def write(out: Path, answer: DesignAnswer, *, media: bool = True, hops: int = 3) -> Path:
    """Write OUT/design.md and OUT/figures/motions.png (and, with `media`, OUT/media/: a video of each recommended
    optimum over `hops` hops and a Rerun recording of the first); returns its path."""
    out = Path(out)
    lines = [_motions(out, answer)]
    lines += _media(out, answer, hops) if media else []
    path = out / "design.md"
    atomic_write_text(path, markdown(answer, lines))
    return path


def recommended(answer: DesignAnswer) -> list[str]:
    """The keys ("<actuator>-<cost>") of the recommended optimum of each cost function that has one."""
    return [f"{r.actuator.lower()}-{r.cost_fn}" for r in answer.recommendations if r.actuator is not None]


def _motions(out: Path, answer: DesignAnswer) -> str:
    """OUT/figures/motions.png: y, l, u and T_m over one hop of PEA and SEA, a column per cost function."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from mjhop.present import figures

    by_name = {s.name: s for s in answer.solutions.values()}
    costs = answer.design.cost_functions
    quantities = ("y", "l", "u", "T_m")
    fig, axes = plt.subplots(len(quantities), len(costs), figsize=(4 * len(costs), 9), sharex="col", squeeze=False)
    for j, c in enumerate(costs):
        for i, q in enumerate(quantities):
            figures.motion(axes[i, j], by_name, c, answer.design.name, q)
        axes[0, j].set_title(f"{COST_NAMES[c]}")
        axes[-1, j].set_xlabel("time from apex [sqrt(l0/g)]")
    labelled = [ax for ax in axes[0] if ax.get_legend_handles_labels()[0]]
    if labelled:
        labelled[0].legend(fontsize=8)
    fig.tight_layout()
    path = figures.save(fig, out / "figures" / "motions.png")
    scale = f"normalised units: l0 = {answer.design.leg_length_m:g} m"
    return f"- The optimal hops, PEA and SEA ({scale}): ![motions](figures/{path.name})"


def _media(out: Path, answer: DesignAnswer, hops: int) -> list[str]:
    from mjhop.present import video
    from mjhop.present.report import first_frame
    from mjhop.present.viz import log_replay
    from mjhop.sim.replay import ReplayOptions, replay

    lines = []
    for i, key in enumerate(recommended(answer)):
        sol = answer.solutions[key]
        result = replay(sol, ReplayOptions(hops=hops, form="native"))
        if i == 0:
            rrd = log_replay(result, sol, out / "media" / f"{sol.name}.rrd")
            lines.append(f"- Rerun recording [{rrd.name}](media/{rrd.name}) (`rerun {rrd.name}`)")
        try:
            mp4 = video.write(result, sol, out / "media" / f"{sol.name}.mp4")
            first_frame(result, sol, out / "media" / f"{sol.name}.png")
        except video.RenderingError as exc:
            lines.append(f"- videos skipped: {exc}")
            break
        lines.append(
            f"- {key} ({hops} hops in MuJoCo): [{mp4.name}](media/{mp4.name}) ![{sol.name}](media/{sol.name}.png)"
        )
    return lines


def markdown(answer: DesignAnswer, media_lines: list[str] = ()) -> str:
    """design.md: the recommendation, then each optimum's numbers, in SI units."""
    d = answer.design
    lines = [
        f"# PEA or SEA for {d.name}",
        "",
        f"{d.body_mass_kg:g} kg body, {d.foot_mass_kg:g} kg foot, leg {d.leg_length_m:g} m, apex {d.apex_height_m:g} m;"
        f" motor K = {d.motor_constant_nm2_per_w:.4g} N^2 m^2/W, peak torque {d.peak_torque_nm:g} N m, speed limit "
        f"{d.max_speed_rad_s:.4g} rad/s ({d.motor_source or 'no source given'}); leg ratio "
        f"{d.leg_ratio_rad_per_m:g} rad/m, gear ratios {d.gear_ratio_range[0]:g}-{d.gear_ratio_range[1]:g}, "
        f"friction: {d.friction}.",
        "",
        "## Recommendation",
        "",
        "| cost function | cheaper | margin | on the basis of |",
        "|---|---|---|---|",
    ]
    for r in answer.recommendations:
        side = r.actuator or "undecided"
        margin = f"{r.margin:+.1%}" if math.isfinite(r.margin) else "-"
        lines.append(f"| {r.cost_fn} ({COST_NAMES[r.cost_fn]}) | {side} | {margin} | {r.basis or '-'} |")
    lines += [
        "",
        "Margin: the other actuator's optimal energy per hop over the cheaper one's, minus 1.",
        "",
        "## The optima",
        "",
        "| optimum | converged | accurate | MuJoCo apex err | energy/hop [J] | mean power [W] | period [s] | k [N/m] "
        "| gear ratio | n [rad/m] | peak torque / limit [N m] | peak speed / limit [rad/s] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for o in answer.optima.values():
        lines.append(
            f"| {o.problem} | {'yes' if o.converged else '**no**'} | {'yes' if o.accurate else '**no**'} | "
            f"{o.mujoco_apex_error:+.2%} | {o.energy_per_hop_j:.4g} | {o.mean_power_w:.4g} | {o.period_s:.3f} | "
            f"{o.k_n_per_m:.4g}{_bound_mark(o, 'k')} | {o.gear_ratio:.4g}{_bound_mark(o, 'gear ratio')} | "
            f"{o.overall_ratio_rad_per_m:.4g} | "
            f"{o.peak_torque_nm:.3g} / {o.torque_limit_nm:.3g} | {o.peak_speed_rad_s:.4g} / {o.speed_limit_rad_s:.4g} |"
        )
    lines += [
        "",
        "## Where the energy goes (per hop) [J]",
        "",
        "| optimum | damping | gear friction | impact | copper loss |",
    ]
    lines.append("|---|---|---|---|---|")
    for o in answer.optima.values():
        lj = o.losses_j
        lines.append(
            f"| {o.problem} | {lj['damping']:.4g} | {lj['friction']:.4g} | {lj['impact']:.4g} | {lj['thermal']:.4g} |"
        )
    limit = verdicts.REINTEGRATION
    lines += [
        "",
        f"Accurate: the optimum's re-integration meets apex {limit['apex']:.0e} and cost {limit['cost']:.0e} "
        "(`mjhop.verify.verdicts.REINTEGRATION`). MuJoCo apex err: one open-loop hop of the MJCF model "
        "(models/) against the optimum's apex. An optimum that did not converge is never an optimum: its row is "
        "the best design found, and a recommendation resting on it says so. (bound): the value sits at an end of "
        "the design file's range, which then chose it; widen the range to see the optimum.",
        "",
        "## Robustness under the LQR",
        "",
        *_robustness_lines(answer),
        "",
        "## Which input to measure carefully",
        "",
        *_sensitivity_lines(answer),
        "",
        "## Media",
        "",
        *(media_lines or ["- (none: `mjhop design` writes them unless --no-media)"]),
        "",
    ]
    return "\n".join(lines)


def _bound_mark(o: OptimumSI, name: str) -> str:
    return " (bound)" if name in o.at_bound else ""


def _bound_mark(o: OptimumSI, name: str) -> str:
    return " (bound)" if name in o.at_bound else ""


def _sensitivity_lines(answer: DesignAnswer) -> list[str]:
    """Per cost function, the inputs by the relative error that would flip its recommendation (first order)."""
    from mjhop.studies.recommend import FLIP

    lines = [
        f"The relative error of each input that would close the gap between PEA and SEA, to first order (the "
        f"optimiser's multipliers, `mjhop.studies.recommend`); **bold**: within {FLIP:.0%}, so measure that "
        "number carefully. The sign says the direction of the error; past a few per cent the optima can move to "
        "other basins, which a re-solve would show.",
        "",
    ]
    for c, effects in answer.sensitivity.items():
        if isinstance(effects, str):
            lines.append(f"- {c}: not known ({effects})")
            continue
        shown = [
            (f"**{e.input} {e.flip_at:+.1%}**" if e.could_flip else f"{e.input} {e.flip_at:+.0%}")
            for e in effects[:5]
            if math.isfinite(e.flip_at) and abs(e.flip_at) < 10
        ]
        lines.append(f"- {c}: " + (", ".join(shown) if shown else "no input within 1000 % flips it"))
    return lines


def _robustness_lines(answer: DesignAnswer) -> list[str]:
    """Each optimum's Monte Carlo under the periodic hybrid LQR, against the requirement `verdicts.ROBUSTNESS`."""
    if not answer.robustness:
        return ["(not measured: `mjhop design --robustness-samples 0`)"]
    b = verdicts.ROBUSTNESS
    runs = next(iter(answer.robustness.values()))["runs"]
    lines = [
        f"{runs} draws of 5 % normal errors on k, zeta, m1, m2, j_rot and T_f (seed 0), 20 hops each, in MuJoCo under "
        "the periodic hybrid LQR (`mjhop.sim.lqr`), at the time step dt that resolves the optimum's hop "
        "(`robustness.at_monte_carlo_step`). Survival: every hop made; on target: every apex of hops 3-20 "
        "within 5 % of the fall height; steady p95: the 95th percentile of the apex error over hops 3-20; cost: "
        "the median cost per unit of fall energy against the optimum's. Requirement (`verdicts.ROBUSTNESS`): "
        f"survival {b['survival']:.0%}, on target {b['on_target']:.0%}, steady p95 {b['steady_p95']:.0%}.",
        "",
        "| optimum | dt | survival | on target | steady p95 | cost | meets the requirement |",
        "|---|---|---|---|---|---|---|",
    ]
    for key, r in answer.robustness.items():
        if "error" in r:
            lines.append(f"| {answer.optima[key].problem} | | not measured: {r['error']} | | | | |")
            continue
        meets = (
            r["survival"] >= b["survival"]
            and r["on_target_fall_steady"] >= b["on_target"]
            and r["apex_error_p95_steady"] <= b["steady_p95"]
        )
        lines.append(
            f"| {answer.optima[key].problem} | {r['timestep']:g} | {r['survival']:.0%} | "
            f"{r['on_target_fall_steady']:.0%} | "
            f"{r['apex_error_p95_steady']:.2%} | {r['cost_per_energy_increase_median']:+.1%} | "
            f"{'yes' if meets else '**no**'} |"
        )
    return lines
