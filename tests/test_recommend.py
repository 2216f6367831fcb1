"""PEA or SEA for a design: the answer in SI units is the normalised result times its units, and the study runs
end to end on a small grid, resuming from its folder."""

import itertools
import json
import math
from dataclasses import replace

import pytest

from mjhop.model.design import Design
from mjhop.model.params import TRANSMISSIONS, HopperParams, Units
from mjhop.present import design_report
from mjhop.studies import recommend
from mjhop.studies import robustness as rb
from tests.conftest import COARSE


def test_the_energy_per_hop_in_joules_is_the_cost_times_m0_g_l0(coarse_solution):
    """Recomputed by hand: a 5 kg robot with a 0.4 m leg on Earth has an energy unit of 5 x 9.81 x 0.4 = 19.62 J
    and a time unit of sqrt(0.4 / 9.81) s; the mean power is the energy over the period in seconds."""
    units = Units(5.0, 0.4, 9.81)
    si = recommend.optimum_si(coarse_solution, units, accurate=True, mujoco_apex_error=0.0)
    assert si.energy_per_hop_j == pytest.approx(coarse_solution.cost * 5.0 * 9.81 * 0.4, rel=1e-12)
    period_s = coarse_solution.period * math.sqrt(0.4 / 9.81)
    assert si.period_s == pytest.approx(period_s) and si.mean_power_w == pytest.approx(si.energy_per_hop_j / period_s)
    assert si.k_n_per_m == pytest.approx(coarse_solution.k * 5.0 * 9.81 / 0.4)
    assert si.peak_torque_nm <= si.torque_limit_nm * (1 + 1e-9)
    assert 0 < si.peak_speed_rad_s <= si.speed_limit_rad_s


def test_a_design_is_solved_validated_and_answered_in_si(tmp_path):
    """The frictionless paper hopper in SI, C_el only, on the coarse test grid: both actuators solved, checked,
    replayed in MuJoCo, answered (design.md, design.json, an MJCF per optimum) with each input's effect on the
    recommendation, the soonest to flip it first; a second run solves nothing."""
    design = Design.from_params(HopperParams(transmission=TRANSMISSIONS["frictionless"]), Units(5.0, 0.5, 9.81))
    design = replace(design, cost_functions=("el",))
    answer = recommend.run(design, tmp_path, options=COARSE, robustness_samples=4)
    assert set(answer.optima) == {"pea-el", "sea-el"} and all(o.converged for o in answer.optima.values())
    (rec,) = answer.recommendations
    assert rec.actuator in ("PEA", "SEA") and rec.margin > 0
    effects = answer.sensitivity["el"]
    assert {e.input for e in effects} == set(recommend.INPUTS)  # frictionless: no friction law's number
    assert all(abs(a.flip_at) <= abs(b.flip_at) for a, b in itertools.pairwise(effects))
    assert set(answer.robustness) == {"pea-el", "sea-el"}
    # a coarse optimum whose k sits at the top of its range, where a draw's +0.2 % is refused: said, not hidden
    assert all(("error" in r or 0 <= r["survival"] <= 1) and r["runs"] == 4 for r in answer.robustness.values())
    steps = {rb.MONTE_CARLO_TIMESTEP} | {rb.NOMINAL_TIMESTEP / 2**j for j in range(rb.MAX_HALVINGS + 1)}
    assert all(r["timestep"] in steps for r in answer.robustness.values() if "error" not in r)  # the rule's
    picked = json.loads((tmp_path / "robustness-steps.json").read_text())  # kept for a resumed design
    assert all(picked[k]["timestep"] == r["timestep"] for k, r in answer.robustness.items() if "error" not in r)
    saved = json.loads((tmp_path / "design.json").read_text())
    assert saved["recommendations"][0]["actuator"] == rec.actuator
    assert {p.name for p in (tmp_path / "models").glob("*.xml")} == {
        "frictionless-pea-el.xml",
        "frictionless-sea-el.xml",
    }
    report = design_report.write(tmp_path, answer, media=False).read_text()
    assert "PEA or SEA for frictionless" in report and f"| el (positive electrical energy) | {rec.actuator} |" in report
    for key, r in answer.robustness.items():
        assert (f"| {answer.optima[key].problem} | | not measured: " in report) == ("error" in r)
    stamp = (tmp_path / "frictionless-pea-el.json").stat().st_mtime_ns
    recommend.run(design, tmp_path, options=COARSE, robustness_samples=4)
    assert (tmp_path / "frictionless-pea-el.json").stat().st_mtime_ns == stamp


def test_a_design_inputs_first_order_effect_in_joules_matches_the_re_solved_optimum(coarse_solution):
    """Through the SI conversion too: a body 2 % heavier changes m0, hence every normalised parameter and the energy
    unit m0 g l0; the predicted J per hop matches the optimum re-solved for the heavier design (within 5 % of the
    change), and an input that maps onto one parameter (the damping ratio) is E dJ*/dzeta zeta exactly."""
    from mjhop.model.design import Design
    from mjhop.model.params import Units
    from mjhop.model.problem import Problem
    from mjhop.ocp.sensitivity import cost_gradient
    from mjhop.ocp.solver import solve_start
    from mjhop.studies.recommend import energy_gradient

    sol = coarse_solution
    design = Design.from_params(sol.problem.params, Units(5.0, 0.5, 9.81))
    grad = cost_gradient(sol, COARSE)
    e = design.units.energy_j
    assert energy_gradient(design, sol, "damping_ratio", grad) == pytest.approx(e * grad["zeta"] * 0.2, rel=1e-6)
    heavier = replace(design, body_mass_kg=design.body_mass_kg * 1.02)
    moved = Problem("pea", "el", heavier.params())
    out = solve_start(
        moved, sol.trajectory, COARSE, COARSE.polish, grid=sol.grid, schedule=[(sol.sigma, sol.alpha)], near=True
    )
    assert out.record.converged
    actual = out.record.cost * heavier.units.energy_j - sol.cost * e
    predicted = energy_gradient(design, sol, "body_mass_kg", grad) * 0.02
    assert abs(predicted) > 1e-3 and actual == pytest.approx(predicted, rel=0.05)


def test_a_library_optimum_starts_the_search_with_its_motion(coarse_solution):
    """Every converged library optimum of the problem's actuator and cost function becomes one guess, adapted to
    the problem (same overall ratio n where the range allows), named after where it came from."""
    from mjhop.model.problem import Problem

    design = Design.from_params(HopperParams(transmission=TRANSMISSIONS["knee"]), Units(5.0, 0.5, 9.81))
    problem = Problem("pea", "el", design.params())
    other = Problem("sea", "el", design.params())
    library = {"frictionless-pea-el": coarse_solution, "unconverged": replace(coarse_solution, converged=False)}
    (guess,) = recommend.library_guesses(problem, library)
    assert guess.label == "warm[library:frictionless-pea-el]"
    assert guess.n_r * problem.params.transmission.n_l == pytest.approx(coarse_solution.n)
    assert recommend.library_guesses(other, library) == []
