"""How an optimum's cost moves with the hopper's parameters, to first order, from the optimiser's own multipliers.

At a local optimum x* of min f(x, p) s.t. g(x, p) in [lbg, ubg] with multipliers lambda*, the optimal cost J*(p)
changes as dJ*/dp = dL/dp (x*, lambda*), L = f + lambda^T g (the envelope theorem): the optimum re-adjusts the
hop, but to first order only the explicit dependence on p counts. p is the NLP's parameter vector
(`Transcription.parameters`: the hopper's masses, damping ratio, motor constant, rotor inertia, torque limit,
friction law, n_l, apex height and speed limit); the box bounds (the ranges of k and n_r, the leg's travel) are
held. The multipliers come from one IPOPT call at the paper's smoothing started at the optimum, on its own grid.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from mjhop.model.dynamics import PARAM_NAMES
from mjhop.ocp.collocation import COST_WEIGHTS
from mjhop.ocp.options import Budget, SolverOptions
from mjhop.ocp.solver import ipopt_solver, transcription
from mjhop.solution import Solution, Status

NLP_PARAMETERS = (*PARAM_NAMES, "sigma", *(f"weight_{c}" for c in COST_WEIGHTS), "apex_height", "omega_mmax")
"""The names of the NLP's parameter vector, in order (`Transcription.parameters`)."""

MULTIPLIER_CALLS = (("near", Budget(800, 15.0)), ("cold", Budget(3000, 60.0)))
"""The IPOPT calls tried, in order, for the multipliers. From the optimum the small fixed barrier of a near call
usually stays at it in a few iterations, but can stall in MUMPS's factorisations (small-leg PEA C_therm: 31
iterations in 60 s of CPU, unconverged), where the adaptive barrier of a cold call took 8 iterations (1 s); a cold
call can also leave for another optimum (small-leg SEA C_therm on a 2-start search: 6 % cheaper), which is then
reported instead of differentiated."""

SAME_OPTIMUM_RTOL = 1e-4
"""A re-solve whose cost differs from the optimum's by more (relative) reached another optimum: its multipliers are
not the optimum's."""

_GRADIENTS: dict[tuple, ca.Function] = {}


class SensitivityError(RuntimeError):
    """The optimum could not be re-solved for its multipliers (IPOPT did not converge from it)."""


def cost_gradient(solution: Solution, options: SolverOptions | None = None) -> dict[str, float]:
    """{NLP parameter name: dJ*/dp} at a converged optimum [cost units per parameter unit, normalised]."""
    if not solution.converged:
        raise SensitivityError(f"{solution.name}: not an optimum (not converged); it has no multipliers")
    options = options or SolverOptions()
    p = solution.problem
    tc = transcription(p.actuator, solution.grid)
    nlp = tc.nlp
    lbx, ubx = tc.bounds(p.params, fix_k=p.fix_k, fix_nr=p.fix_nr)
    x0 = np.clip(tc.pack(solution.trajectory, p.params.T_mmax), lbx, ubx)
    par = tc.parameters(p.params, p.cost_fn, sigma=solution.sigma, alpha=solution.alpha)
    for kind, budget in MULTIPLIER_CALLS:
        solver = ipopt_solver(p.actuator, solution.grid, kind, budget, options)
        res = solver(x0=x0, p=par, lbx=lbx, ubx=ubx, lbg=nlp["lbg"], ubg=nlp["ubg"])
        status = Status.of(solver.stats().get("return_status"))
        if status.converged:
            break
    else:
        raise SensitivityError(f"{solution.name}: re-solving at the optimum for its multipliers ended {status}")
    cost = float(res["f"])
    if abs(cost / solution.cost - 1) > SAME_OPTIMUM_RTOL:
        raise SensitivityError(
            f"{solution.name}: re-solved from the optimum, IPOPT reached another one ({cost:.6g} against "
            f"{solution.cost:.6g}{': cheaper, so the search missed it' if cost < solution.cost else ''})"
        )
    grad = _gradient(p.actuator, solution.grid)(res["x"], par, res["lam_g"])
    return dict(zip(NLP_PARAMETERS, np.asarray(grad).ravel().tolist(), strict=True))


def _gradient(actuator: str, grid) -> ca.Function:
    """dL/dp (x, p, lambda) of one transcription's NLP, built once per process."""
    key = (actuator, grid)
    if key not in _GRADIENTS:
        nlp = transcription(actuator, grid).nlp["nlp"]
        lam = ca.SX.sym("lam", nlp["g"].shape[0])
        lagrangian = nlp["f"] + ca.dot(lam, nlp["g"])
        _GRADIENTS[key] = ca.Function("dL_dp", [nlp["x"], nlp["p"], lam], [ca.jacobian(lagrangian, nlp["p"])])
    return _GRADIENTS[key]


def parameter_vector(solution: Solution) -> np.ndarray:
    """The NLP parameter vector of an optimum (the point `cost_gradient` differentiates at)."""
    p = solution.problem
    tc = transcription(p.actuator, solution.grid)
    return tc.parameters(p.params, p.cost_fn, sigma=solution.sigma, alpha=solution.alpha)
