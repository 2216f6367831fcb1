"""The batch simulation's parameter errors as a hopper: `batch.perturbed_params` against MuJoCo's model."""

from __future__ import annotations

import numpy as np
import pytest

from mjhop.model.params import ParameterError
from mjhop.sim import batch, mjcf
from mjhop.solution import load
from tests.conftest import OPTIMA


@pytest.mark.parametrize("name", ["ballscrew-pea-therm", "knee-sea-el"])
def test_perturbed_params_build_the_model_the_batch_simulates(name):
    """A run scales MuJoCo's spring stiffness, spring damping, body and foot masses, the motor's armature and
    its gear friction by (1 + e) each (`batch._perturb`): the model built from `perturbed_params` has exactly
    those values, so the optimiser can be run on the hopper a Monte Carlo run simulated."""
    sol = load(OPTIMA / f"{name}.json")
    e = {"k": 0.06, "zeta": -0.04, "m1": 0.03, "m2": -0.05, "j_rot": 0.08, "T_f": -0.07}
    row = batch.errors_matrix([e])[0]
    nominal = mjcf.build_spec(sol.problem.actuator, sol.params, mjcf.SimOptions(), friction="native").compile()
    params = batch.perturbed_params(sol.params, row)
    model = mjcf.build_spec(sol.problem.actuator, params, mjcf.SimOptions(), friction="native").compile()
    dof = mjcf.motor_dof(model)
    body, foot = model.body("body").id, model.body("foot").id
    pairs = [
        (model.tendon_stiffness[0], nominal.tendon_stiffness[0] * (1 + e["k"])),
        (model.tendon_damping[0], nominal.tendon_damping[0] * (1 + e["zeta"])),
        (model.body_mass[body], nominal.body_mass[body] * (1 + e["m1"])),
        (model.body_mass[foot], nominal.body_mass[foot] * (1 + e["m2"])),
        (model.dof_armature[dof], nominal.dof_armature[dof] * (1 + e["j_rot"])),
        (model.dof_frictionloss[dof], nominal.dof_frictionloss[dof] * (1 + e["T_f"])),
    ]
    for got, want in pairs:
        assert got == pytest.approx(want, rel=1e-12)
    assert params.n_r == sol.params.n_r and params.T_mmax == sol.params.T_mmax


def test_errors_that_are_not_the_hoppers_are_refused():
    sol = load(OPTIMA / "frictionless-pea-el.json")
    with pytest.raises(ParameterError, match="not the hopper's"):
        batch.perturbed_params(sol.params, batch.errors_matrix([{"timestep": 0.1}])[0])
    same = batch.perturbed_params(sol.params, np.zeros(len(batch.PARAMETERS)))
    assert same.zeta == pytest.approx(sol.params.zeta, rel=1e-14)
    assert same.replace(zeta=sol.params.zeta) == sol.params


def test_a_friction_error_on_a_gearbox_without_friction_changes_nothing():
    """At n_r = 1 the paper's law gives eps_max = 1 and no gear friction (ballscrew-pea-mech): a T_f error scales
    zero, in MuJoCo (frictionloss 0) and in the parameters alike."""
    sol = load(OPTIMA / "ballscrew-pea-mech.json")
    assert sol.params.T_f == 0.0
    params = batch.perturbed_params(sol.params, batch.errors_matrix([{"T_f": 0.05}])[0])
    assert params.T_f == 0.0 and params.gamma == sol.params.gamma
