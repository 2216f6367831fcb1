"""Figures: drawn from result objects, unconverged problems marked, output byte-stable."""

from __future__ import annotations

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from mjhop.present import figures
from mjhop.solution import load_dir
from mjhop.studies.summary import published
from tests.conftest import OPTIMA

SOLUTIONS = load_dir(OPTIMA)


def test_cost_bars_draw_every_optimum_and_hatch_the_unconverged():
    fig, ax = plt.subplots()
    figures.cost_bars(ax, SOLUTIONS, "el", published())
    bars = ax.patches
    assert len(bars) == sum(1 for n in SOLUTIONS if n.endswith("-el"))
    heights = sorted(round(b.get_height(), 9) for b in bars)
    assert heights == sorted(round(s.cost, 9) for n, s in SOLUTIONS.items() if n.endswith("-el"))
    unconverged = sum(1 for n, s in SOLUTIONS.items() if n.endswith("-el") and not s.converged)
    assert sum(1 for b in bars if b.get_hatch()) == unconverged
    plt.close(fig)


def test_loss_breakdown_stacks_to_the_total_loss():
    """Per optimum, three stacked bars (damping, friction, impact) whose top is the total loss."""
    fig, ax = plt.subplots()
    figures.loss_breakdown(ax, SOLUTIONS, "mech")
    bars = ax.patches
    shown = [s for n, s in sorted(SOLUTIONS.items(), key=lambda kv: _order(kv[0])) if n.endswith("-mech")]
    assert len(bars) == 3 * len(shown)
    for k, sol in enumerate(shown):
        top = bars[3 * k + 2]
        b = sol.breakdown
        assert abs(top.get_y() + top.get_height() - (b.damping + b.friction + b.impact)) < 1e-12
    plt.close(fig)


def _order(name: str) -> tuple[int, int]:
    from mjhop.model.params import ACTUATORS, TRANSMISSIONS

    t, a, _ = name.split("-")
    return list(TRANSMISSIONS).index(t), ACTUATORS.index(a)


def test_saved_figures_are_byte_stable(tmp_path):
    a = figures.save(figures.figure_motions(SOLUTIONS, "therm"), tmp_path / "a.png")
    b = figures.save(figures.figure_motions(SOLUTIONS, "therm"), tmp_path / "b.png")
    assert a.read_bytes() == b.read_bytes()


def test_robustness_bars_show_each_mode():
    mc = {"open-loop": 0.25, "tracking": 0.5, "lqr": 1.0}
    results = {n: {"monte_carlo": {m: {"on_target_fall_steady": v} for m, v in mc.items()}} for n in ("a", "b")}
    fig, ax = plt.subplots()
    figures.robustness_bars(ax, results)
    assert sorted(b.get_height() for b in ax.patches) == [0.25, 0.25, 0.5, 0.5, 1.0, 1.0]
    plt.close(fig)


def test_sensitivity_figure_draws_one_line_per_parameter_and_marks_failures():
    """k x 0.2 cannot carry the hop: that run is drawn as a failure cross, the others as a line per parameter."""
    import numpy as np

    from mjhop.studies import robustness as rb

    sol = SOLUTIONS["frictionless-sea-el"]
    grid = rb.one_at_a_time({"k": np.array([-0.8, 0.05]), "m1": np.array([-0.05, 0.05])})
    runs = rb.simulate(sol, grid, rb.StudyOptions(mode="open-loop", hops=5))
    fig = figures.figure_sensitivity("test", {"open-loop": runs}, sol, 5)
    apex_ax = fig.axes[0]
    crosses = [line for line in apex_ax.lines if line.get_marker() == "x" and len(line.get_xdata())]
    assert [list(c.get_xdata()) for c in crosses] == [[-0.8]]
    assert {t.get_text() for t in apex_ax.get_legend().get_texts()} == {"k", "m1"}
    plt.close(fig)


def test_sweep_panel_marks_unconverged_points_instead_of_leaving_silent_gaps():
    from types import SimpleNamespace

    from mjhop.studies.sweep import Point

    def solution(cost, converged, feasible=False):
        return SimpleNamespace(cost=cost, converged=converged, feasible=feasible)

    points = [
        Point(2.0, {"pea-el": solution(0.7, True), "sea-el": solution(1.1, False)}),
        Point(20.0, {"pea-el": solution(0.4, True), "sea-el": solution(0.45, True)}),
        Point(50.0, {"pea-el": solution(0.5, False, feasible=True), "sea-el": solution(0.3, True)}),
    ]
    fig, ax = plt.subplots()
    figures.sweep_costs(ax, points, "el", "n_l")
    labels = ax.get_legend_handles_labels()[1]
    assert "SEA unconverged (no optimum)" in labels and "PEA unconverged (no optimum)" not in labels
    sea_line = next(line for line in ax.lines if line.get_label() == "SEA")
    assert np.isnan(sea_line.get_ydata()[0])  # the unconverged attempt is no point of the line
    # a feasible design is drawn at its cost, as a bound, not joined to the line of optima
    bound = next(line for line in ax.lines if line.get_label() == "PEA feasible design (bound)")
    assert list(bound.get_xdata()) == [50.0] and list(bound.get_ydata()) == [0.5]
    assert np.isnan(next(line for line in ax.lines if line.get_label() == "PEA").get_ydata()[2])
    plt.close(fig)
