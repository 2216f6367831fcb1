"""The study's report, rebuilt from saved results alone (`mjhop report DIR`; `mjhop reproduce` ends with it).

Writes into DIR:
    report.md                   the verdict in plain words with its numbers, the figures, the videos' first
                                frames, and the tables of summary.md (optimum vs paper, winners, MuJoCo)
    report.html                 the same, if the `markdown` package is installed
    figures/*.png               Fig. 3 (costs), Figs. 4/6/8 (losses), Figs. 5/7/9 (motions), MuJoCo overlays,
                                and the robustness survival plot when DIR/robustness/robustness.json exists;
                                the sweeps of DIR/sweep/<quantity>/ (tables and plot) when they exist
    media/<name>.mp4, .png      off-screen video of a few optima and its first frame
    media/<name>.rrd            a Rerun recording of one replay
Nothing is re-optimised; videos and recordings come from fresh MuJoCo replays of the saved optima.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from mjhop.fileio import atomic_path, atomic_write_text, read_json_record
from mjhop.model.params import COST_FUNCTIONS
from mjhop.model.problem import all_problems
from mjhop.present import figures
from mjhop.solution import Solution, load_dir
from mjhop.studies.summary import (
    TOLERANCE,
    published,
    summary_markdown,
    summary_rows,
    validation_markdown,
    winners,
)
from mjhop.verify import verdicts

MEDIA = ("frictionless-pea-el", "frictionless-sea-el")  # optima shown as video (the paper's headline case)
RECORDING = "frictionless-sea-el"


@dataclass(frozen=True)
class ReportFiles:
    report: Path
    figures: tuple[Path, ...]
    videos: tuple[Path, ...]
    recordings: tuple[Path, ...]
    notes: tuple[str, ...] = field(default=())  # what could not be made, and why


def build(directory: str | Path, *, media: bool = True, hops: int = 2) -> ReportFiles:
    """Rebuild the report of the study saved in `directory` (see module doc)."""
    directory = Path(directory)
    names = {p.name for p in all_problems()}
    solutions = {n: s for n, s in load_dir(directory).items() if n in names}
    if not solutions:
        raise FileNotFoundError(f"{directory}: no solutions; run `mjhop reproduce --out {directory}` first")
    fixed = _fixed_by_free_name(directory / "fixed", solutions)
    checks = read_json_record(directory / "checks.json")
    validation = read_json_record(directory / "validation.json")
    pub = published()
    rows = summary_rows(solutions, fixed, checks, pub)

    figs = _figures(directory / "figures", solutions, pub)
    robustness = read_json_record(directory / "robustness" / "robustness.json")
    if robustness:
        figs.append(figures.save(figures.figure_robustness(robustness), directory / "figures" / "robustness.png"))
    videos, recordings, notes = [], [], []
    if media:
        v, r, n, overlays = _media(directory, solutions, hops)
        videos, recordings, notes = v, r, n
        figs += overlays
    text = "\n".join(
        [
            "# mjhop report: energy-optimal hopping with PEA and SEA",
            "",
            f"Rebuilt from the saved results in `{directory}` by `mjhop report {directory}`; nothing here was typed "
            "by hand. Costs in m0 g l0, k in m0 g/l0, n in rad/l0.",
            "",
            "## Where we agree with the paper and where not",
            "",
            *_verdict(rows, solutions, validation, pub),
            "",
            "## Figures",
            "",
            *[f"![{p.stem}](figures/{p.name})" for p in figs],
            "",
            "## Videos and recordings",
            "",
            *_media_lines(videos, recordings, notes),
            "",
            summary_markdown(rows, solutions, pub).replace("# mjhop reproduce: summary", "## Tables", 1),
            validation_markdown(solutions, validation),
            _robustness_section(directory),
            _sweep_section(directory),
        ]
    )
    report = directory / "report.md"
    atomic_write_text(report, text)
    _html(report, text)
    return ReportFiles(report, tuple(figs), tuple(videos), tuple(recordings), tuple(notes))


def _robustness_section(directory: Path) -> str:
    path = directory / "robustness" / "robustness.md"
    if not path.exists():
        return "\n## Robustness\n\nNot run for this folder: `python tools/robustness_study.py --out DIR/robustness`.\n"
    text = "\n" + path.read_text().replace("\n## ", "\n### ").replace("# Robustness", "## Robustness", 1)
    pages = sorted((directory / "robustness" / "sensitivity").glob("*.md"))
    if pages:
        links = ", ".join(f"[{p.stem}](robustness/sensitivity/{p.name})" for p in pages)
        text += f"\nOne parameter wrong at a time, -20 % to +20 %, open loop and tracking, per optimum: {links}.\n"
    return text


def _sweep_section(directory: Path) -> str:
    """Each sweep under DIR/sweep/<quantity>/ (`mjhop sweep QUANTITY --out DIR/sweep/QUANTITY`)."""
    found = sorted((directory / "sweep").glob("*/sweep.md"))
    if not found:
        return (
            "\n## Sweeps\n\nNot run for this folder: `mjhop sweep n_l --out DIR/sweep/n_l` (optimal PEA and "
            "SEA costs along the transmission ratio, and the crossover).\n"
        )
    parts = []
    for md in found:
        rel = md.parent.relative_to(directory)
        body = md.read_text().replace("\n## ", "\n### ").replace("## ", "### ", 1)
        parts.append(f"\n## Sweep along {md.parent.name}\n\n![sweep {md.parent.name}]({rel}/sweep.png)\n\n{body}")
    return "".join(parts)


def _fixed_by_free_name(directory: Path, solutions: dict[str, Solution]) -> dict[str, Solution]:
    if not directory.exists():
        return {}
    fixed = load_dir(directory)
    out = {}
    for name in solutions:
        matches = [s for n, s in fixed.items() if n.startswith(f"{name}-k")]
        if matches:
            out[name] = matches[0]
    return out


def _verdict(rows: list[dict], solutions: dict[str, Solution], validation: dict, pub: dict) -> list[str]:
    lines = []
    unconverged = [r["problem"] for r in rows if not r.get("converged")]
    lines.append(
        f"- **Optima**: {len(rows) - len(unconverged)} of {len(rows)} converged"
        + (f"; not converged (shown, never reported as optima): {', '.join(unconverged)}." if unconverged else ".")
    )
    compared = [r for r in rows if "paper_cost" in r and r.get("converged")]
    above = [r for r in compared if r["cost_ratio"] > TOLERANCE]
    lower = [r for r in compared if r["cost_ratio"] < 1.0]
    lines.append(
        f"- **Costs against the paper** ({len(compared)} converged published problems): "
        f"{len(compared) - len(above)} within 10 % or below the paper's, {len(lower)} of them below"
        + (
            "; above 1.10x: " + ", ".join(f"{r['problem']} {r['cost']:.4g} vs {r['paper_cost']}" for r in above)
            if above
            else ""
        )
        + ". Lower costs are better optima of the same model: at the paper's own k and n our cost is "
        + _design_range(rows)
        + " the paper's."
    )
    decided = [w for w in winners(solutions, pub) if w["ours"] and w["paper"]]
    disagree = [w for w in decided if w["ours"] != w["paper"]]
    by_design = [f"{w['transmission']} {w['cost_fn']}" for w in decided if w["basis"] == "feasible design"]
    lines.append(
        f"- **Which actuator wins**: we agree with the paper on {len(decided) - len(disagree)} of "
        f"{len(decided)} decidable comparisons"
        + (": we differ on " + ", ".join(f"{w['transmission']} {w['cost_fn']}" for w in disagree) if disagree else "")
        + (
            f" ({', '.join(by_design)}: decided by a feasible design of the winner, whose own optimum did "
            "not converge, costing less than the other side's optimum)"
            if by_design
            else ""
        )
        + "."
    )
    knee = [w for w in winners(solutions, pub) if w["transmission"] == "knee"]
    lines.append(
        "- **Knee (n_l = 2), not published**: "
        + "; ".join(
            f"{w['cost_fn']}: "
            + (
                f"{w['ours']} ({w['pea']:.4g} PEA vs {w['sea']:.4g} SEA"
                + (", by a feasible design)" if w["basis"] == "feasible design" else ")")
                if w["ours"]
                else "undecided (an optimum did not converge)"
            )
            for w in knee
        )
        + "."
    )
    run = [(n, f) for n in solutions for f in ("callback", "native") if validation.get(n, {}).get(f)]
    if not run:
        lines.append(
            "- **MuJoCo**: not run for this folder (no validation.json: `mjhop reproduce --out DIR` "
            "replays every optimum)."
        )
        return lines
    verdicts_run = {(n, f): verdicts.replay(validation[n][f], converged=solutions[n].converged) for n, f in run}
    passed = [key for key, v in verdicts_run.items() if v.passes]
    misses = [f"{n} ({f}: {'; '.join(v.reasons())})" for (n, f), v in verdicts_run.items() if not v.passes]
    not_run = 2 * len(solutions) - len(run)
    lines.append(
        f"- **MuJoCo**: {len(passed)} of {len(run)} one-hop open-loop replays pass (apex within "
        f"{verdicts.REPLAY['apex']:.1%}, every cost within {verdicts.REPLAY['cost']:.0%}, energy books "
        f"closed to {verdicts.REPLAY['energy_residual']:g}, converged optimum)"
        + (f", {not_run} not run" if not_run else "")
        + (": misses " + "; ".join(misses) if misses else "")
        + ". See the validation table for every number."
    )
    return lines


def _design_range(rows: list[dict]) -> str:
    ratios = {r["problem"]: r["paper_design_ratio"] for r in rows if r.get("paper_design_ratio")}
    if not ratios:
        return "(no fixed-design check saved)"
    inside = [v for v in ratios.values() if v <= TOLERANCE]
    outside = {k: v for k, v in ratios.items() if v > TOLERANCE}
    text = f"{min(inside):.3f}-{max(inside):.3f}x on {len(inside)} of {len(ratios)} problems" if inside else ""
    if outside:
        text += " (above 1.10x on " + ", ".join(f"{k}: {v:.3f}x" for k, v in outside.items()) + ")"
    return text + " of"


def _figures(directory: Path, solutions: dict[str, Solution], pub: dict) -> list[Path]:
    out = [figures.save(figures.figure_costs(solutions, pub), directory / "fig3_costs.png")]
    for i, c in enumerate(COST_FUNCTIONS):
        out.append(figures.save(figures.figure_losses(solutions, c), directory / f"fig{4 + 2 * i}_losses_{c}.png"))
        out.append(figures.save(figures.figure_motions(solutions, c), directory / f"fig{5 + 2 * i}_motions_{c}.png"))
    return out


def _media(directory: Path, solutions: dict[str, Solution], hops: int):
    from mjhop.present import video
    from mjhop.present.viz import log_replay
    from mjhop.sim.replay import ReplayOptions, replay

    videos, recordings, notes, overlays = [], [], [], []
    for name in MEDIA:
        sol = solutions.get(name)
        if sol is None:
            notes.append(f"{name}: no solution saved")
            continue
        result = replay(sol, ReplayOptions(hops=hops, form="native"))
        overlays.append(
            figures.save(figures.figure_overlay(result, sol), directory / "figures" / f"overlay_{name}.png")
        )
        if name == RECORDING:
            recordings.append(log_replay(result, sol, directory / "media" / f"{name}.rrd"))
        try:
            videos.append(video.write(result, sol, directory / "media" / f"{name}.mp4"))
            first_frame(result, sol, directory / "media" / f"{name}.png")
        except video.RenderingError as exc:
            notes.append(f"videos skipped: {exc}")
            break
    return videos, recordings, notes, overlays


def first_frame(result, solution, path: Path) -> None:
    """The first frame of a replay's video as a PNG at `path` (written atomically)."""
    import mediapy

    from mjhop.present.video import frames

    gen = frames(result, solution)
    try:
        with atomic_path(path) as tmp:
            mediapy.write_image(tmp, next(gen))
    finally:
        gen.close()


def _media_lines(videos, recordings, notes) -> list[str]:
    lines = [f"- [{p.name}](media/{p.name}): ![{p.stem}](media/{p.stem}.png)" for p in videos]
    lines += [f"- Rerun recording [{p.name}](media/{p.name}) (`rerun {p.name}`)" for p in recordings]
    lines += [f"- {n}" for n in notes]
    return lines or ["- (no media: run `mjhop report DIR` with media)"]


def _html(report: Path, text: str) -> None:
    try:
        import markdown
    except ImportError:
        return
    body = markdown.markdown(text, extensions=["tables"])
    atomic_write_text(
        report.with_suffix(".html"),
        f"<!doctype html><meta charset='utf-8'><title>mjhop report</title>"
        f"<body style='max-width:70em;margin:auto;font-family:sans-serif'>"
        f"{body}</body>",
    )
