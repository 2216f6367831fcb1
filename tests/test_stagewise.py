"""The stage-wise form of the hop NLP is the Transcription's NLP, in FATROP's structure."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from mjhop.model.trajectory import Grid
from mjhop.ocp.options import Budget, SolverOptions
from mjhop.ocp.solver import ipopt_solver, transcription
from mjhop.ocp.stagewise import Stagewise, fatrop_solver
from mjhop.solution import load as load_solution
from tests.conftest import OPTIMA

SMALL = Grid((10, 8, 10))


def _evaluate(nlp: dict, x: np.ndarray, par: np.ndarray) -> tuple[float, float]:
    """(objective, largest constraint violation) of an NLP dict at x."""
    fn = ca.Function("fg", [nlp["nlp"]["x"], nlp["nlp"]["p"]], [nlp["nlp"]["f"], nlp["nlp"]["g"]])
    f, g = (np.asarray(v).ravel() for v in fn(x, par))
    return float(f[0]), float(max(0.0, np.max(nlp["lbg"] - g), np.max(g - nlp["ubg"])))


def _staged_inputs(sw: Stagewise, x, par, lbx, ubx) -> dict:
    """A solver call's inputs for the stage-wise form, from the Transcription's start and bounds."""
    return {
        "x0": sw.from_transcription(x),
        "p": par,
        "lbx": sw.from_transcription(lbx),
        "ubx": sw.from_transcription(ubx),
        "lbg": sw.nlp["lbg"],
        "ubg": sw.nlp["ubg"],
    }


def _start(name: str, grid: Grid):
    sol = load_solution(OPTIMA / f"{name}.json")
    tc = transcription(sol.problem.actuator, grid)
    params = sol.problem.params
    lbx, ubx = tc.bounds(params)
    x = np.clip(tc.pack(sol.trajectory, params.T_mmax), lbx, ubx)
    par = tc.parameters(params, sol.problem.cost_fn, sigma=sol.sigma, alpha=sol.alpha)
    return sol, tc, Stagewise(tc), x, par, (lbx, ubx)


@pytest.mark.parametrize("name", ["frictionless-pea-mech", "knee-sea-el"])
def test_same_objective_and_constraints_at_an_optimum(name):
    """At a shipped optimum on its own grid the stage-wise NLP has the Transcription's objective and is as
    feasible: the two are one NLP, variable for variable."""
    sol = load_solution(OPTIMA / f"{name}.json")
    _, tc, sw, x, par, _ = _start(name, sol.grid)
    xs = sw.from_transcription(x)
    assert np.array_equal(sw.to_transcription(xs), x)
    f_ref, v_ref = _evaluate(tc.nlp, x, par)
    f, v = _evaluate(sw.nlp, xs, par)
    assert f == pytest.approx(f_ref, rel=1e-12)
    assert v_ref < 1e-6
    assert v <= v_ref * (1 + 1e-9) + 1e-12


def test_a_point_off_the_dynamics_violates_both_alike():
    """A state moved off the collocated dynamics breaks a constraint of both forms (the stage-wise form does
    not lose a defect)."""
    sol = load_solution(OPTIMA / "frictionless-pea-mech.json")
    _, tc, sw, x, par, _ = _start("frictionless-pea-mech", sol.grid)
    moved = x.copy()
    moved[tc.slices[3].start + 5 * tc.nx[1]] += 0.01  # a stance state at one Radau point
    _, v_ref = _evaluate(tc.nlp, moved, par)
    _, v = _evaluate(sw.nlp, sw.from_transcription(moved), par)
    assert v_ref > 1e-3 and v > 1e-3


def test_stages_partition_the_variables_and_constraints():
    """FATROP's structure: per stage nx + nu variables in order, gap-closing rows of the next stage's size,
    then the stage's own rows; nothing left over."""
    sw = Stagewise(transcription("sea", SMALL))
    assert len(sw.nx) == len(sw.nu) == len(sw.nlp["ng"]) == sw.N + 1 == sum(SMALL.intervals) + 1
    assert sum(sw.nx) + sum(sw.nu) == sw.nw
    assert sum(sw.nx[1:]) + sum(sw.nlp["ng"]) == len(sw.nlp["lbg"])
    assert sw.nu[-1] == 0


def test_fatrop_reaches_ipopts_optimum_on_a_pea_problem():
    """From a shipped optimum on the polish mesh interpolated onto the coarse grid, FATROP on the stage-wise form
    and IPOPT on the Transcription converge to the same objective. The start decides the basin: from the
    frictionless PEA C_mech optimum on 10/8/10 they part (FATROP 0.16915, IPOPT 0.16940), and from its locally
    refined optimum on 24/20/24 too (0.13642, 0.13594)."""
    grid = SolverOptions().grid
    sol, tc, sw, x, par, (lbx, ubx) = _start("frictionless-pea-el", grid)
    options = SolverOptions()
    ref = ipopt_solver("pea", grid, "near", Budget(3000, 120.0), options)
    r_ref = ref(x0=x, p=par, lbx=lbx, ubx=ubx, lbg=tc.nlp["lbg"], ubg=tc.nlp["ubg"])
    assert ref.stats()["success"]
    fat = fatrop_solver(sw, tol=options.tol, max_iter=3000)
    r = fat(**_staged_inputs(sw, x, par, lbx, ubx))
    assert fat.stats()["success"]
    assert float(r["f"]) == pytest.approx(float(r_ref["f"]), rel=1e-6)
    traj = tc.unpack_numeric(sw.to_transcription(np.asarray(r["x"]).ravel()), sol.params.T_mmax)
    assert tc.violation(traj, sol.problem.params, alpha=sol.alpha) < 1e-6


def test_fatrop_accepts_the_sea_structure():
    """The SEA's scaled motor velocity keeps the gap-closing rows at a unit coefficient on x_k+1, which FATROP
    requires (it raises "Structure mismatch" otherwise): the call runs and iterates."""
    _, _, sw, x, par, (lbx, ubx) = _start("knee-sea-el", SMALL)
    fat = fatrop_solver(sw, tol=1e-8, max_iter=1)
    fat(**_staged_inputs(sw, x, par, lbx, ubx))
    assert fat.stats()["iter_count"] >= 1
