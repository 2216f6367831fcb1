"""The cost floor of perturbed hoppers (`mjhop.studies.floor`)."""

from __future__ import annotations

import numpy as np
import pytest

from mjhop.model.params import ParameterError
from mjhop.sim import batch
from mjhop.solution import load
from mjhop.studies import floor
from tests.conftest import OPTIMA


def test_the_floor_of_the_unperturbed_hopper_is_its_optimum():
    """A draw without errors is the optimum's own problem: the polish from its own trajectory returns it, so
    its floor is the optimum's cost (increase 0 to the optimiser's tolerance)."""
    sol = load(OPTIMA / "frictionless-pea-el.json")
    found = floor.floor(sol, np.zeros(len(batch.PARAMETERS)))
    assert found.converged
    assert abs(found.increase) < 1e-5


def test_a_heavier_body_costs_more_to_lift_to_the_same_apex():
    """Energy: a body 10 % heavier falls from the same apex with 10 % more energy, which the damping and the
    touchdown lose in proportion, so its best hop's mechanical work costs more (C_mech rises)."""
    sol = load(OPTIMA / "frictionless-pea-mech.json")
    found = floor.floor(sol, batch.errors_matrix([{"m1": 0.1}])[0])
    assert found.converged
    assert found.increase > 0.02


def test_the_median_counts_only_converged_draws():
    draws = [floor.Floor(True, 0.1, 1.0), floor.Floor(False, float("nan"), 1.0), floor.Floor(True, 0.3, 1.0)]
    assert floor.median_increase(draws) == pytest.approx(0.2)
    assert np.isnan(floor.median_increase([floor.Floor(False, float("nan"), 1.0)]))


def test_a_draw_built_stiffer_than_the_design_bound_has_its_problem():
    """An optimum whose spring sits at the design space's bound (k = 1000, ballscrew SEA C_el) is built 2 %
    stiffer in a draw: the draw's problem holds k = 1020 (the bound widens to the hopper built) and every other
    bound stays the design space's."""
    sol = load(OPTIMA / "ballscrew-sea-el.json")
    assert sol.params.k == pytest.approx(sol.params.bounds.k[1], rel=1e-6)
    problem = floor.perturbed_problem(sol, batch.errors_matrix([{"k": 0.02}])[0])
    assert problem.fix_k == pytest.approx(1.02 * sol.params.k) == problem.params.k
    assert problem.params.bounds.k[1] == problem.params.k and problem.params.bounds.n_r == sol.params.bounds.n_r


def test_the_lqr_along_the_unperturbed_hoppers_own_optimum_costs_the_optimum():
    """A draw without errors is the optimum's own hopper: the LQR along its own optimum in MuJoCo pays that
    optimum's cost per unit of fall energy (the nominal check's 1.02x) on target, every hop made, and its
    floor is the optimum's cost."""
    sol = load(OPTIMA / "frictionless-pea-el.json")
    study = batch.StudyOptions(mode="lqr", hops=5)
    known = floor.known_hopper(sol, np.zeros(len(batch.PARAMETERS)), study)
    assert known.converged and known.hops == 5 and known.on_target
    assert abs(known.floor) < 1e-5
    assert abs(known.increase) < 0.02


def test_the_lqr_along_a_heavier_hoppers_own_optimum_pays_about_its_floor():
    """A body 10 % heavier: the LQR designed along that hopper's own optimum, run on it in MuJoCo, pays about
    what the optimiser's best hop of it costs (its floor, within the nominal check's 2 % of the optimum's
    cost), and more than the unperturbed optimum (the heavier body's fall loses more energy)."""
    sol = load(OPTIMA / "frictionless-pea-mech.json")
    study = batch.StudyOptions(mode="lqr", hops=5)
    known = floor.known_hopper(sol, batch.errors_matrix([{"m1": 0.1}])[0], study)
    assert known.converged and known.hops == 5 and known.on_target
    assert known.floor > 0.02
    assert abs(known.increase - known.floor) < 0.02


def test_the_known_hopper_is_measured_under_the_lqr_only():
    sol = load(OPTIMA / "frictionless-pea-el.json")
    with pytest.raises(ParameterError, match="mode='lqr'"):
        floor.known_hopper(sol, np.zeros(len(batch.PARAMETERS)), batch.StudyOptions(mode="tracking"))


def _draws(values):
    return [floor.Floor(True, float(v), 0.0) for v in values]


def test_the_median_interval_is_the_binomial_order_statistics():
    """Of 20 draws, the draws below the median count Binomial(20, 1/2): P(6 <= B <= 14) = 0.959 >= 95 % while
    P(7 <= B <= 13) = 0.885, so the interval is the 6th and 15th smallest; 5 draws give no pair at 95 %."""
    assert floor.median_interval(_draws(range(1, 21))) == (6.0, 15.0)
    assert all(np.isnan(floor.median_interval(_draws(range(5)))))


def test_the_median_interval_covers_the_median_at_least_as_often_as_it_says():
    """Coverage: over 2000 samples of 20 draws of a known distribution (exponential, median ln 2), the
    interval holds the true median in at least 95 % of them (the order statistics' 95.9 %, less sampling
    noise of 0.4 %)."""
    rng = np.random.default_rng(0)
    covered = [
        low <= np.log(2.0) <= high
        for low, high in (floor.median_interval(_draws(rng.exponential(1.0, 20))) for _ in range(2000))
    ]
    assert np.mean(covered) >= 0.95
