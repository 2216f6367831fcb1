"""The paper's figures, regenerated from saved results (matplotlib; one function per panel, each drawing
on a given axes from result objects), and the MuJoCo-vs-optimiser overlay.

    cost_bars       Fig. 3: the cost of PEA and SEA per transmission (paper's values as markers)
    loss_breakdown  Figs. 4/6/8: damping, gear friction and impact loss per transmission and actuator
    motion          Figs. 5/7/9: y, l, u or T_m over one hop, PEA and SEA, one transmission
    overlay         MuJoCo replay against the optimiser's trajectory
`save` writes PNGs with fixed metadata, so regenerated figures are byte-identical and diff cleanly.
Unconverged problems are drawn hatched / dashed and labelled, never as optima.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mjhop.model.params import ACTUATORS, TRANSMISSIONS
from mjhop.solution import Solution

COLORS = {"pea": "#1f77b4", "sea": "#d62728"}
COST_LABELS = {"mech": "C_mech", "therm": "C_therm", "el": "C_el"}
LOSS_COLORS = {"damping": "#4c72b0", "friction": "#dd8452", "impact": "#55a868"}


def cost_bars(ax, solutions: dict[str, Solution], cost_fn: str, published: dict | None = None) -> None:
    """Optimal cost per transmission, PEA and SEA side by side [m0 g l0]."""
    x = np.arange(len(TRANSMISSIONS))
    labelled: set[str] = set()
    for i, act in enumerate(ACTUATORS):
        for j, tr in enumerate(TRANSMISSIONS):
            sol = solutions.get(f"{tr}-{act}-{cost_fn}")
            if sol is None:
                continue
            ax.bar(
                x[j] + (i - 0.5) * 0.38,
                sol.cost,
                0.36,
                color=COLORS[act],
                alpha=1.0 if sol.converged else 0.45,
                hatch=None if sol.converged else "//",
                label=_once(labelled, act.upper()),
            )
            paper = (published or {}).get(tr, {}).get(act, {}).get(cost_fn)
            if paper:
                ax.plot(
                    x[j] + (i - 0.5) * 0.38,
                    paper["cost"],
                    "k_",
                    markersize=18,
                    markeredgewidth=2,
                    label=_once(labelled, "paper"),
                )
    ax.set_xticks(x, TRANSMISSIONS)
    ax.set_ylabel(f"{COST_LABELS[cost_fn]} [m0 g l0]")
    _legend(ax)


def _once(labelled: set[str], label: str) -> str | None:
    """`label` the first time it is asked for, None after (one legend entry per kind)."""
    if label in labelled:
        return None
    labelled.add(label)
    return label


def _legend(ax, **kwargs) -> None:
    """A legend with one entry per label (none if nothing is labelled)."""
    handles, labels = ax.get_legend_handles_labels()
    unique = dict(zip(labels, handles, strict=True))
    if unique:
        ax.legend(unique.values(), unique.keys(), frameon=False, **kwargs)


def loss_breakdown(ax, solutions: dict[str, Solution], cost_fn: str) -> None:
    """Stacked mechanical losses of each optimum of `cost_fn` [m0 g l0]."""
    labels, x = [], 0
    labelled: set[str] = set()
    for tr in TRANSMISSIONS:
        for act in ACTUATORS:
            sol = solutions.get(f"{tr}-{act}-{cost_fn}")
            if sol is None:
                continue
            bottom = 0.0
            for term, color in LOSS_COLORS.items():
                value = getattr(sol.breakdown, term)
                ax.bar(
                    x,
                    value,
                    0.7,
                    bottom=bottom,
                    color=color,
                    hatch=None if sol.converged else "//",
                    label=_once(labelled, term),
                )
                bottom += value
            labels.append(f"{tr}\n{act.upper()}" + ("" if sol.converged else "\n(unconv.)"))
            x += 1
    ax.set_xticks(range(len(labels)), labels, fontsize=7)
    ax.set_ylabel(f"losses at the {COST_LABELS[cost_fn]} optimum [m0 g l0]")
    _legend(ax, fontsize=8)


def motion(ax, solutions: dict[str, Solution], cost_fn: str, transmission: str, quantity: str) -> None:
    """One quantity (y, l, u or T_m) over one hop against time from apex, PEA and SEA."""
    index = {"y": 0, "l": 1, "u": 2}
    for act in ACTUATORS:
        sol = solutions.get(f"{transmission}-{act}-{cost_fn}")
        if sol is None or (quantity == "u" and act == "pea"):
            continue
        u = sol.unified()
        values = u["T_m"] if quantity == "T_m" else u["x"][:, index[quantity]]
        ax.plot(
            u["t"],
            values,
            color=COLORS[act],
            linestyle="-" if sol.converged else "--",
            label=act.upper() + ("" if sol.converged else " (unconverged)"),
        )
        for tb in u["phase_bounds"][1:3]:
            ax.axvline(tb, color=COLORS[act], linewidth=0.5, alpha=0.5)
    ax.set_ylabel({"y": "y [l0]", "l": "l [l0]", "u": "u [l0]", "T_m": "T_m [m0 g l0/rad]"}[quantity])


def overlay(ax, result, solution: Solution, quantity: str = "y") -> None:
    """MuJoCo's replay against the optimiser's trajectory (repeated with its period)."""
    trace, u = result.trace, solution.unified()
    col = {"y": 0, "l": 1, "u": 2}[quantity]
    hops = max(len(result.hops), 1)
    shown = trace.t <= hops * solution.period  # the replayed hops, not the margin simulated after them
    stride = max(1, int(shown.sum()) // 4000)
    ax.plot(
        trace.t[shown][::stride],
        trace.qpos[shown][::stride, col],
        color="k",
        linewidth=1.2,
        label=f"MuJoCo ({result.form})",
    )
    for h in range(hops):
        ax.plot(
            u["t"] + h * solution.period,
            u["x"][:, col],
            color="#ff7f0e",
            linestyle="--",
            linewidth=1.0,
            label="optimiser" if h == 0 else None,
        )
    ax.set_ylabel(f"{quantity} [l0]")
    _legend(ax, fontsize=8)


# --- whole figures ------------------------------------------------------------------------------------
def figure_costs(solutions, published):
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6))
    for ax, c in zip(axes, COST_LABELS, strict=True):
        cost_bars(ax, solutions, c, published)
        ax.set_title(f"optimal {COST_LABELS[c]}")
    fig.tight_layout()
    return fig


def figure_losses(solutions, cost_fn):
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 3.6))
    loss_breakdown(ax, solutions, cost_fn)
    ax.set_title(f"where the energy goes at the {COST_LABELS[cost_fn]} optima")
    fig.tight_layout()
    return fig


def figure_motions(solutions, cost_fn):
    import matplotlib.pyplot as plt

    quantities = ("y", "l", "u", "T_m")
    fig, axes = plt.subplots(len(quantities), len(TRANSMISSIONS), figsize=(12, 9), sharex="col")
    for j, tr in enumerate(TRANSMISSIONS):
        for i, q in enumerate(quantities):
            motion(axes[i, j], solutions, cost_fn, tr, q)
        axes[0, j].set_title(f"{tr}, {COST_LABELS[cost_fn]}")
        axes[-1, j].set_xlabel("time from apex [sqrt(l0/g)]")
    _legend(axes[0, 0], fontsize=8)
    fig.tight_layout()
    return fig


def figure_overlay(result, solution):
    import matplotlib.pyplot as plt

    quantities = ("y", "l", "u") if solution.problem.actuator == "sea" else ("y", "l")
    fig, axes = plt.subplots(len(quantities), 1, figsize=(8, 2.4 * len(quantities)), sharex=True)
    for ax, q in zip(axes, quantities, strict=True):
        overlay(ax, result, solution, q)
    axes[0].set_title(f"{solution.name}: MuJoCo open loop vs optimiser")
    axes[-1].set_xlabel("time [sqrt(l0/g)]")
    fig.tight_layout()
    return fig


def save(fig, path: str | Path) -> Path:
    """PNG with fixed metadata (byte-stable), written atomically; closes the figure."""
    import matplotlib.pyplot as plt

    from mjhop.fileio import atomic_path

    path = Path(path)
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=110, metadata={"Software": None}, format="png")
    finally:
        plt.close(fig)
    return path


def sweep_costs(
    ax,
    points,
    cost_fn: str,
    quantity: str,
    crossover=None,
    agreement: list[dict] | None = None,
    published: dict | None = None,
) -> None:
    """Optimal cost of PEA and SEA against the swept quantity (log-log), the crossover marked; the paper's
    cases on the line as hollow squares (`mjhop reproduce`'s optima, from `agreement` rows) and crosses
    (`published`: {case: (value or None, {actuator: cost})}); a case off the line (value None, the
    frictionless one on n_l) as dotted lines. A point solved but unconverged is a gap in its line: a hollow
    triangle at its feasible design's cost (an upper bound on the optimum) if it has one, else at the foot of
    the panel; a point solved for other cost functions only (a bisection's) is skipped. A crossover is a
    shaded band (its refined bracket) and, where both ends are optima, a dotted line at the interpolated
    value."""
    for act in ACTUATORS:
        solved = [p for p in points if f"{act}-{cost_fn}" in p.solutions]  # not another cost's bisection point
        ax.plot(
            [p.value for p in solved],
            [p.cost(act, cost_fn) for p in solved],
            "o-",
            color=COLORS[act],
            label=act.upper(),
            markersize=3,
        )
        unconverged = [
            (p.value, s) for p in points if (s := p.solutions.get(f"{act}-{cost_fn}")) is not None and not s.converged
        ]
        bounds = [(v, s.cost) for v, s in unconverged if s.feasible]
        failed = [v for v, s in unconverged if not s.feasible]
        style = {"color": COLORS[act], "markerfacecolor": "none", "markersize": 6, "linestyle": "none"}
        if bounds:
            ax.plot(*zip(*bounds, strict=True), "v", label=f"{act.upper()} feasible design (bound)", **style)
        if failed:  # a gap in the line: say why, at the foot of the panel
            ax.plot(
                failed,
                [0.03] * len(failed),
                "v",
                transform=ax.get_xaxis_transform(),
                label=f"{act.upper()} unconverged (no optimum)",
                **style,
            )
    if crossover is not None and crossover.value is not None:
        if crossover.basis == "optima":
            ax.axvline(crossover.value, color="k", linestyle=":", label=f"crossover {crossover.value:.3g}")
        lo, hi = crossover.bracket
        ax.axvspan(lo, hi, color="k", alpha=0.08, linewidth=0, label=f"crossover in {lo:.3g} - {hi:.3g}")
    for r in agreement or []:
        act, c = r["problem"].split("-")
        if c == cost_fn and r["converged"]:
            ax.plot(
                r["value"],
                r["reproduce"],
                "s",
                color=COLORS[act],
                markerfacecolor="none",
                markersize=8,
                label="reproduce",
            )
            ax.annotate(r["case"], (r["value"], r["reproduce"]), fontsize=7, xytext=(4, 4), textcoords="offset points")
    for case, (value, costs) in (published or {}).items():
        for act, cost in costs.items():
            if value is None:
                ax.axhline(cost, color=COLORS[act], linestyle=":", linewidth=0.8, label=f"paper, {case}")
            else:
                ax.plot(value, cost, "x", color=COLORS[act], markersize=7, label="paper")
    ax.set_xscale("log")
    ax.set_yscale("log")  # the costs span two decades along n_l
    for axis in (ax.xaxis, ax.yaxis):
        _plain_log_labels(axis)
    ax.set_xlabel(quantity)
    ax.set_ylabel(f"optimal {COST_LABELS[cost_fn]} [m0 g l0]")
    _legend(ax, fontsize=7)


def _plain_log_labels(axis) -> None:
    """Tick labels as plain numbers (1.2, not 1.2 x 10^0) on a log axis that spans less than two decades."""
    from matplotlib.ticker import FormatStrFormatter, NullFormatter

    lo, hi = axis.get_view_interval()
    if lo > 0 and hi / lo < 100:
        axis.set_major_formatter(FormatStrFormatter("%g"))
        axis.set_minor_formatter(FormatStrFormatter("%g") if hi / lo < 3 else NullFormatter())


def figure_sweep(
    points,
    cost_fns,
    quantity: str,
    crossovers,
    agreement: list[dict],
    published: dict | None = None,
    positions: dict[str, float | None] | None = None,
):
    """One panel per cost function (`sweep_costs`). published: the paper's costs by case, actuator and cost
    function (`summary.published()`); positions: each case's value on the swept line (None: off the line)."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(cost_fns), figsize=(5 * len(cost_fns), 3.8), squeeze=False)
    for ax, c, x in zip(axes[0], cost_fns, crossovers, strict=True):
        paper = {
            case: (positions.get(case), {a: e[a][c]["cost"] for a in ACTUATORS if c in e.get(a, {})})
            for case, e in (published or {}).items()
            if positions and case in positions
        }
        sweep_costs(ax, points, c, quantity, x, agreement, paper)
        ax.set_title(f"{COST_LABELS[c]}: PEA vs SEA along {quantity}")
    fig.tight_layout()
    return fig


def robustness_bars(ax, results: dict[str, dict]) -> None:
    """Monte Carlo share of runs on target (every apex of hops 3-H within 5 % of the fall height) per optimum,
    for each controller (from tools/robustness_study.py's json)."""
    names = list(results)
    x = np.arange(len(names))
    modes = (("open-loop", "#8c8c8c"), ("tracking", "#2ca02c"), ("lqr", "#1f77b4"))
    for i, (mode, color) in enumerate(modes):
        values = [results[n]["monte_carlo"][mode]["on_target_fall_steady"] for n in names]
        ax.bar(x + (i - 1) * 0.27, values, 0.26, color=color, label={"tracking": "baseline"}.get(mode, mode))
    ax.set_xticks(x, names, rotation=70, fontsize=7, ha="right")
    ax.set_ylabel("Monte Carlo: on target")
    ax.set_ylim(0, 1.05)
    _legend(ax, fontsize=8)


def figure_sensitivity(title: str, runs_by_mode: dict, solution, hops: int):
    """One optimum's one-at-a-time study: for each parameter, the worst apex error and the mean cost change
    against the relative error, one column per mode (open loop, tracking). A run that did not sustain all
    `hops` hops is drawn as a cross at the top of the apex panel. runs_by_mode: {mode: batch.Runs}."""
    import matplotlib.pyplot as plt

    from mjhop.studies.robustness import PARAMETERS, table

    fig, axes = plt.subplots(
        2, len(runs_by_mode), figsize=(5.2 * len(runs_by_mode), 6.4), squeeze=False, sharex=True, sharey="row"
    )
    cmap = plt.get_cmap("tab10")
    for col, (mode, runs) in enumerate(runs_by_mode.items()):
        rows = table(runs, solution, hops)
        single = np.count_nonzero(runs.errors, axis=1) <= 1
        for j, name in enumerate(PARAMETERS):
            idx = [i for i in range(len(rows)) if single[i] and runs.errors[i, j] != 0]
            if not idx:
                continue
            x = np.array([runs.errors[i, j] for i in idx])
            apex = np.maximum([rows[i]["apex_error_max"] for i in idx], 1e-6)  # log axis
            cost = np.array([rows[i]["cost_increase"] for i in idx])
            failed = np.array([rows[i]["hops"] < hops for i in idx])
            order = np.argsort(x)
            kw = {"color": cmap(j % 10), "markersize": 3}
            axes[0, col].plot(x[order], np.where(failed, np.nan, apex)[order], "o-", label=name, **kw)
            axes[0, col].plot(x[failed], np.full(failed.sum(), 1.0), "x", **kw)
            axes[1, col].plot(x[order], np.where(failed, np.nan, cost)[order] * 100, "o-", **kw)
        axes[0, col].set_title(f"{mode}: x = failed before {hops} hops", fontsize=9)
        axes[0, col].set_yscale("log")
        axes[0, col].axhline(0.05, color="k", linestyle=":", linewidth=0.8)
        axes[1, col].set_xlabel("relative parameter error")
    axes[0, 0].set_ylabel("worst apex error (relative)")
    axes[1, 0].set_ylabel("mean cost change [%]")
    _legend(axes[0, -1], fontsize=7, ncol=2)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def figure_robustness(results: dict[str, dict]):
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(10, 4))
    robustness_bars(ax, results)
    ax.set_title("robustness to 5 % parameter errors (20 hops, MuJoCo)")
    fig.tight_layout()
    return fig
