"""The transcription: a shipped optimum is feasible in its own NLP, its quadrature gives back the costs it
records, and the Radau rule integrates what it should exactly."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from mjhop.model.params import HopperParams
from mjhop.model.trajectory import Grid, PhaseArrays
from mjhop.ocp.collocation import Transcription
from mjhop.ocp.guesses import GuessSpec, build
from mjhop.solution import FEASIBILITY_TOL, load
from tests.conftest import OPTIMA


@pytest.fixture(scope="module")
def optimum_and_nlp():
    sol = load(OPTIMA / "frictionless-sea-el.json")
    return sol, Transcription(sol.problem.actuator, sol.grid)


def test_an_optimum_is_feasible_in_its_own_nlp(optimum_and_nlp):
    """Every defect, event condition, periodicity and bound holds at the optimum to FEASIBILITY_TOL; the
    same trajectory with the body 1 % higher at the apex does not (periodicity and the apex height)."""
    sol, nlp = optimum_and_nlp
    traj = sol.trajectory
    assert nlp.violation(traj, sol.params, alpha=sol.alpha) <= FEASIBILITY_TOL
    x0 = traj.phases[0].x.copy()
    x0[0, 0] *= 1.01
    phases = (PhaseArrays(traj.phases[0].tau, x0), *traj.phases[1:])
    moved = replace(traj, phases=phases)
    assert nlp.violation(moved, sol.params, alpha=sol.alpha) > 100 * FEASIBILITY_TOL


def test_the_quadrature_gives_back_the_recorded_costs(optimum_and_nlp):
    """The smoothed and exact costs of the optimum, by the transcription's own quadrature, are the ones its
    file records; the energy books close (net motor work = damping + friction + impact loss)."""
    sol, nlp = optimum_and_nlp
    smoothed, exact, books = nlp.evaluate(sol.trajectory, sol.params, alpha=sol.alpha, sigma=sol.sigma)
    for name in smoothed:
        assert np.isclose(smoothed[name], sol.costs_smoothed[name], rtol=1e-9)
        assert np.isclose(exact[name], sol.costs_exact[name], rtol=1e-9)
    assert abs(books.residual_rel) < 1e-4


def test_radau_quadrature_is_exact_for_polynomials_of_degree_2s_minus_2(optimum_and_nlp):
    """Radau IIA with s = 3 points integrates polynomials up to degree 2s - 2 = 4 exactly over an interval
    (the weights B on the points tau_j of [0, 1]); degree 5 it does not."""
    _, nlp = optimum_and_nlp
    tau, weights = nlp.tau[1:], nlp.B[1:]
    for degree in range(5):
        assert np.isclose(weights @ tau**degree, 1.0 / (degree + 1), rtol=1e-12)
    assert not np.isclose(weights @ tau**5, 1.0 / 6, rtol=1e-6)


def test_pack_unpack_round_trip():
    tc = Transcription("sea", Grid((6, 5, 6)))
    p = HopperParams()
    g = build("sea", p, GuessSpec("clamp", 50.0, 300.0))
    w = tc.pack(g, p.T_mmax)
    traj = tc.unpack_numeric(w, p.T_mmax)
    np.testing.assert_allclose(tc.pack(traj, p.T_mmax), w, atol=1e-12)


def test_motor_velocity_scaling_changes_variables_not_the_problem():
    """The SEA's NLP variable for ud is 100 ud; the costs, constraints and bounds in physical units are
    those of the unscaled transcription (scale 1), so the same trajectory is equally feasible and costly."""
    grid = Grid((6, 5, 6))
    tc = Transcription("sea", grid)
    plain = Transcription("sea", grid)
    plain.scale = np.ones(plain.nw)
    p = HopperParams(transmission="knee")
    g = build("sea", p, GuessSpec("clamp", 50.0, 150.0))
    x, w = tc.pack(g, p.T_mmax), plain.pack(g, p.T_mmax)
    ud = tc.model.layout.flight.index("ud")
    first_flight = slice(tc.slices[2].start, tc.slices[2].stop)
    np.testing.assert_allclose(x[first_flight][ud :: tc.nx[0]], 100.0 * w[first_flight][ud :: tc.nx[0]])
    par = tc.parameters(p, "mech", sigma=1e-3, alpha=100.0)
    tc.nlp, plain.nlp  # noqa: B018 (builds the constraint and cost functions)
    for fn in ("constraint_function", "cost_function"):
        np.testing.assert_allclose(np.asarray(getattr(tc, fn)(x, par)), np.asarray(getattr(plain, fn)(w, par)))
    (lb, ub), (lb0, ub0) = tc.bounds(p), plain.bounds(p)
    np.testing.assert_allclose(lb * tc.scale, lb0)
    np.testing.assert_allclose(ub * tc.scale, ub0)
    assert tc.violation(g, p, alpha=100.0) == pytest.approx(plain.violation(g, p, alpha=100.0))
    assert np.all(Transcription("pea", grid).scale == 1.0)
