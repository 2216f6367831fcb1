"""HopperParams: Table 1, derived quantities, validation at the boundary, SI and the motor regressions."""

import math

import pytest

from mjhop.model.params import (
    TRANSMISSIONS,
    HopperParams,
    ParameterError,
    Units,
    motor_regression,
    regression_mismatch,
    to_si,
    transmission,
)


def test_table1_defaults():
    p = HopperParams()
    assert (p.m1, p.m2, p.zeta, p.K, p.j_rot, p.T_mmax, p.omega_mmax) == (0.95, 0.05, 0.2, 2.3e-4, 1.48e-5, 0.0157, 748)
    assert p.bounds.u == (-0.15, 0.15) and p.bounds.l == (0.5, 1.15)
    assert p.bounds.k == (1e-4, 1000) and p.bounds.n_r == (1, 6285)


def test_transmission_cases():
    assert TRANSMISSIONS["frictionless"].n_l == 1 and not TRANSMISSIONS["frictionless"].friction
    assert TRANSMISSIONS["ballscrew"].n_l == 200 and TRANSMISSIONS["ballscrew"].friction
    assert TRANSMISSIONS["knee"].n_l == 2 and TRANSMISSIONS["knee"].friction


def test_derived_quantities_follow_the_spec():
    p = HopperParams(k=20.0, n_r=50.0, transmission=transmission("knee"))
    n = 50.0 * 2.0
    assert p.n == n
    assert p.j_o == pytest.approx(n**2 * 1.48e-5)
    assert p.b == pytest.approx(2 * 0.2 * math.sqrt(20.0 * 0.05))
    eps = 50.0**-0.0952
    assert p.eps_max == pytest.approx(eps)
    T_omax = 50.0 * 2.0 * 0.0157
    assert p.T_omax == pytest.approx(T_omax)
    assert p.T_f == pytest.approx(T_omax * (1 - eps) / (2.0 * eps))


def test_frictionless_and_unit_ratio_have_no_friction():
    assert HopperParams(n_r=300.0).T_f == 0.0
    assert HopperParams(n_r=1.0, transmission=transmission("ballscrew")).T_f == pytest.approx(0.0, abs=1e-15)


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"k": -1.0}, "k"),
        ({"n_r": 0.5}, "n_r"),
        ({"m2": 0.0}, "m2"),
        ({"zeta": -0.1}, "zeta"),
        ({"k": float("nan")}, "k"),
        ({"K": -2e-4}, "K"),
        ({"apex_height": 0.9}, "apex_height"),
    ],
)
def test_bad_values_name_the_field_and_range(changes, field):
    with pytest.raises(ParameterError, match=rf"HopperParams\.{field}"):
        HopperParams(**changes)


def test_the_issue_apex_range_is_allowed():
    """The apex sweep runs from 1.1 l0: below the longest leg (1.15 l0), so the leg is shorter at apex."""
    assert HopperParams(apex_height=1.1).apex_height == 1.1


def test_unknown_transmission_lists_the_choices():
    with pytest.raises(ParameterError, match="frictionless, ballscrew, knee"):
        transmission("harmonic")


def test_si_conversion_of_the_paper_robot():
    si = to_si(HopperParams(k=27.5))
    assert si["m1_kg"] == pytest.approx(4.75)
    assert si["k_n_per_m"] == pytest.approx(27.5 * 5 * 9.81 / 0.4)
    assert si["T_mmax_n_m"] == pytest.approx(0.0157 * 5 * 9.81 * 0.4)
    assert Units().time_s == pytest.approx(math.sqrt(0.4 / 9.81))


def test_regressions_reproduce_table1_inertia_and_torque_but_not_K_and_speed():
    mm = regression_mismatch()
    assert mm["j_rot"]["ratio"] == pytest.approx(1.0, abs=0.005)
    assert mm["T_mmax"]["ratio"] == pytest.approx(1.0, abs=0.005)
    # the documented inconsistency of the paper: these two do not match Table 1
    assert abs(mm["K"]["ratio"] - 1) > 0.5
    assert abs(mm["omega_mmax"]["ratio"] - 1) > 0.5
    with pytest.raises(ParameterError):
        motor_regression(-0.6)


def test_the_friction_law_covers_a_constant_efficiency_and_a_given_coulomb_torque():
    """eps_max = eta0 n_r^gamma and T_f = n_r T_mmax (1 - eps_max) / eps_max + T_c: a constant efficiency (gamma 0,
    eta0 = eta) gives a friction torque in proportion to n_r; a Coulomb torque T_c given outright adds to it;
    a frictionless transmission has none whatever the law."""
    ball = transmission("ballscrew")
    flat = HopperParams(n_r=4.0, transmission=ball, gamma=0.0, eta0=0.8)
    assert flat.eps_max == 0.8 and flat.T_f == pytest.approx(4.0 * flat.T_mmax * 0.2 / 0.8)
    assert flat.with_design(flat.k, 8.0).T_f == pytest.approx(2 * flat.T_f)
    given = HopperParams(n_r=4.0, transmission=ball, gamma=0.0, T_c=0.003)
    assert given.T_f == pytest.approx(0.003)
    assert HopperParams(n_r=4.0, T_c=0.003, eta0=0.5).T_f == 0.0  # frictionless
    for bad in ({"eta0": 0.0}, {"eta0": 1.2}, {"T_c": -1e-3}):
        with pytest.raises(ParameterError, match=rf"HopperParams\.{next(iter(bad))}"):
            HopperParams(**bad)


def test_the_papers_friction_law_writes_the_dict_it_always_wrote():
    """eta0 and T_c at the paper's values are left out of `to_dict` (the shipped solutions' parameters and content
    hashes stay what they are); any other value is written and read back."""
    assert {"eta0", "T_c"}.isdisjoint(HopperParams().to_dict())
    other = HopperParams(eta0=0.9, T_c=1e-3, transmission=transmission("knee"))
    assert other.to_dict()["eta0"] == 0.9 and HopperParams.from_dict(other.to_dict()) == other


def test_round_trip_through_dict():
    p = HopperParams(k=12.0, n_r=7.0, transmission=transmission("ballscrew"))
    assert HopperParams.from_dict(p.to_dict()) == p
    with pytest.raises(ParameterError, match="unknown HopperParams fields"):
        HopperParams.from_dict({**p.to_dict(), "mass": 1.0})


def test_the_named_choices_are_the_paper_s():
    """The enums the CLI offers as choices name exactly the actuators, cost functions and transmissions that
    files, tables and problem names carry, in the paper's order."""
    from mjhop.model.params import (
        ACTUATORS,
        COST_FUNCTIONS,
        TRANSMISSIONS,
        Actuator,
        CostFunction,
        TransmissionName,
    )

    assert tuple(Actuator) == ACTUATORS == ("pea", "sea")
    assert tuple(CostFunction) == COST_FUNCTIONS == ("mech", "therm", "el")
    assert tuple(TransmissionName) == tuple(TRANSMISSIONS) == ("frictionless", "ballscrew", "knee")


def test_a_hopper_built_stiffer_than_the_design_bound_widens_the_bound_to_hold_it():
    """The bound on k is the optimiser's design space: `built_with_k` accepts a spring beyond it (the bound
    widened to hold it), while `replace` keeps refusing it, and a spring of no stiffness stays refused."""
    p = HopperParams(k=1000.0)
    built = p.built_with_k(1100.0)
    assert built.k == 1100.0 and built.bounds.k == (p.bounds.k[0], 1100.0)
    assert p.built_with_k(500.0).bounds.k == p.bounds.k
    with pytest.raises(ParameterError, match="k"):
        p.replace(k=1100.0)
    with pytest.raises(ParameterError):
        p.built_with_k(0.0)
