"""The apex-to-apex return map of an optimum: the optimiser's variational equations against MuJoCo's
finite differences, and the laws the map must obey."""

from __future__ import annotations

import numpy as np
import pytest

from mjhop.solution import load
from mjhop.studies import stability
from tests.conftest import OPTIMA


@pytest.mark.parametrize("name", ["frictionless-pea-el", pytest.param("ballscrew-pea-mech", marks=pytest.mark.slow)])
def test_variational_and_mujoco_multipliers_agree(name):
    """Two independent measurements of one map: the largest multiplier within 5 % (one optimum that
    self-stabilises open loop, |mu| < 1, and one that does not)."""
    sol = load(OPTIMA / f"{name}.json")
    exact, simulated = stability.variational_map(sol), stability.mujoco_map(sol)
    assert exact.coordinates == simulated.coordinates == ("y", "l", "ld", "theta")
    assert simulated.largest == pytest.approx(exact.largest, rel=0.05)


def test_on_a_stiff_floor_mujoco_meets_the_rigid_touchdown():
    """The optimiser's touchdown stops the foot at once; MuJoCo's floor lets it sink for some ms while the stiff
    spring (k at its bound) and the leg move on. The rigid touchdown is the stiff-floor limit of MuJoCo's
    contact: on the study's floor the largest multipliers differ by a third, on the stiff one they agree."""
    sol = load(OPTIMA / "frictionless-sea-el.json")
    got = stability.compare_maps(sol)
    assert not got.agrees(got.mujoco)
    assert got.agreed_step == stability.DIFFERENCE_STEPS[0]
    assert got.reason == "the floor's softness"
    assert got.model_at_study_step is None  # not needed: the stiff floor agrees at the study's step


@pytest.mark.slow
def test_a_hop_not_linear_over_the_difference_step_agrees_at_a_smaller_one():
    """knee-pea-therm's stick-slip makes its hop not linear over a perturbation of 1e-3: the optimiser's model's
    own central differences at 1e-3 leave its exact (variational) map as MuJoCo's do, and both come back to
    it as the step shrinks."""
    sol = load(OPTIMA / "knee-pea-therm.json")
    got = stability.compare_maps(sol)
    assert not got.agrees(got.model_at_study_step)
    assert got.model_at_study_step == pytest.approx(got.stiff[1e-3], rel=0.01)
    assert got.agreed_step is not None and got.agreed_step < 1e-3
    assert stability.model_difference_map(sol, 1e-5).largest == pytest.approx(got.variational, rel=0.01)


def _comparison(mujoco, stiff, model=None):
    return stability.MapComparison(1.0, mujoco, dict(zip(stability.DIFFERENCE_STEPS, stiff, strict=False)), model)


def test_a_comparison_names_the_step_that_agrees_and_why_the_study_s_does_not():
    """The rules of `MapComparison`: agreement within 5 % of the variational multiplier; the first step that
    agrees; the reason from the stiff floor at the study's step and the model's own differences there."""
    agreed = _comparison(1.04, [])
    assert (agreed.agreed_step, agreed.reason) == (1e-3, "")
    soft = _comparison(1.3, [1.01])
    assert (soft.agreed_step, soft.reason) == (1e-3, "the floor's softness")
    both = _comparison(0.7, [0.75, 0.98], model=0.76)
    assert both.agreed_step == 1e-4 and "so are the optimiser's model's" in both.reason
    mujoco_only = _comparison(1.3, [1.3, 1.1, 1.02], model=1.0)
    assert mujoco_only.agreed_step == 1e-5 and "the optimiser's model's differences are" in mujoco_only.reason
    assert _comparison(1.3, [1.3, 1.2, 1.1], model=1.0).agreed_step is None
    assert stability.MapComparison.from_dict(both.to_dict()) == both


@pytest.mark.slow
def test_the_variational_map_matches_finite_differences_of_its_own_model():
    """The saltation matrices and the section's projection are right: differences of whole hops of the same
    model (integrated with events, no variational equations) give the same map. The optimum's events sit
    on knots of its piecewise-linear torque and its apex where the clock wraps, so the map has one-sided
    derivatives: along the state the variational equations give the forward one (to 1e-4 here); along the
    clock phase the two sides differ by 2 %, so there the test compares the multipliers of the central
    differences (to 1 %)."""
    sol = load(OPTIMA / "frictionless-pea-el.json")
    exact = stability.variational_map(sol)
    nf = len(sol.trajectory.phases[0].x[0])
    keep = [i for i in range(nf + 1) if i != nf // 2]
    z0 = np.append(sol.trajectory.phases[0].x[0], 0.0)

    def hop(dz):
        end = stability._hop(sol, z0 + dz, np.zeros((nf + 1, 0)), rtol=1e-12, atol=1e-14)[0]
        return end[keep]

    h, base = 1e-6, hop(0.0)
    forward = np.column_stack([(hop(h * np.eye(nf + 1)[i]) - base) / h for i in keep])
    central = np.column_stack([(hop(h * np.eye(nf + 1)[i]) - hop(-h * np.eye(nf + 1)[i])) / (2 * h) for i in keep])
    np.testing.assert_allclose(exact.jacobian[:, :-1], forward[:, :-1], atol=1e-4 * np.abs(forward).max())
    fd = stability.ReturnMap(sol.name, "central differences", exact.coordinates, central)
    assert exact.largest == pytest.approx(fd.largest, rel=0.01)


def test_the_free_motor_of_a_frictionless_sea_is_a_neutral_pair():
    """Without gear friction the SEA's motor side coasts in flight with no force on it: a shift of its
    position or speed is carried from hop to hop, two multipliers of modulus 1. The inelastic touchdown
    stops the foot, so the map loses a dimension there: at least one multiplier is 0."""
    sol = load(OPTIMA / "frictionless-sea-el.json")
    mult = np.abs(stability.variational_map(sol).multipliers)
    assert np.sum(np.abs(mult - 1.0) < 2e-3) >= 2
    assert mult[-1] < 1e-6


def test_a_piece_of_the_lqr_loop_is_linear_in_its_correction():
    """`one_sided`: on one piece the correction moves the reference along one family for either sign of c, so
    the law's torque command is odd in c about c = 0 (T(c) - T(0) = -(T(-c) - T(0))), while the law itself
    raises along one family and lowers along another (not odd: the kink the pieces are measured apart for)."""
    from mjhop.sim import batch, lqr

    sol = load(OPTIMA / "knee-sea-el.json")
    options = batch.StudyOptions(mode="lqr", hops=1)
    law = batch.lqr_law(sol, options)
    piece = stability.one_sided(law, lqr.design(sol, options.weights), sol, "lower")
    x = np.tile(law.X[1][5], (3, 1))  # on the stance reference, the flight layout
    phase, tau = np.ones(3, int), np.full((3, 4), law.tau[1][5])

    def command(lw):
        return lw.control(phase, tau, x, np.array([0.2, 0.0, -0.2]))[0][:, 0]

    up, mid, down = command(piece)
    assert abs(up - mid) > 1e-6
    assert (up - mid) == pytest.approx(-(down - mid), rel=1e-9, abs=1e-12)
    up, mid, down = command(law)
    assert (up - mid) != pytest.approx(-(down - mid), rel=1e-3)


def test_a_pieces_correction_column_is_the_response_on_its_own_side():
    """Within a piece of the LQR's loop the apex moves per unit c as the law's rise on that side says (its
    gain is set on that rise), measured by a one-sided difference: on ballscrew-sea-mech, whose stance sits
    at T_mmax for 75 % of its time, the family's mirror image is clipped by the torque limit, and a central
    difference across c = 0 would average the family's response with the clipped one (0.195 against 0.28)."""
    from dataclasses import replace

    from mjhop.sim import batch, lqr

    sol = load(OPTIMA / "ballscrew-sea-mech.json")
    options = batch.StudyOptions(mode="lqr", hops=1, timestep=2.5e-4, weights=replace(lqr.Weights(), scale=0.1))
    law = batch.lqr_law(sol, options)
    piece = stability.one_sided(law, lqr.design(sol, options.weights), sol, "lower")
    c_step = 0.01
    one_sided, names = stability._central_differences(sol, options, 1e-3, False, c_step, piece, c_side=-1.0)
    central, _ = stability._central_differences(sol, options, 1e-3, False, c_step, piece)
    y, c = names.index("y"), names.index("c")
    assert one_sided[y, c] == pytest.approx(law.rise[1], rel=0.1)
    assert central[y, c] < 0.85 * law.rise[1]
