"""Independent re-integration of an optimum: the optimiser's own hybrid equations, stepped by an
adaptive stiff integrator (scipy's Radau IIA order 5 with error control) that shares nothing with the
collocation mesh, with touchdown, lift-off and apex located by root finding.

Starting from the optimum's apex state and applying its T_m(t) on the clock (time from apex), it
reports the apex height and the cost reached, against the optimiser's values.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import casadi as ca
import numpy as np
from scipy.integrate import solve_ivp

from mjhop.model.dynamics import PARAM_NAMES, Evaluator, HybridModel, param_vector, smooth_max0
from mjhop.solution import Solution
from mjhop.verify import verdicts

COSTS = ("mech", "therm", "el")


@dataclass(frozen=True)
class Reintegration:
    """Result of re-integrating one hop.

    apex_height [l0] and apex_time [time] at the first apex after lift-off; apex_error: relative to the
    optimiser's apex height; costs_smoothed / costs_exact: {cost fn: value} [m0 g l0] up to that apex;
    cost_rel_error: of the problem's smoothed cost against the optimiser's; events: touchdown and
    lift-off times; state_error: max |x(apex) - x(0)| over the flight state (periodicity).
    """

    apex_height: float
    apex_time: float
    apex_error: float
    costs_smoothed: dict[str, float]
    costs_exact: dict[str, float]
    cost_rel_error: float
    events: dict[str, float]
    state_error: float

    @property
    def miss(self) -> float:
        """`verdicts.reintegration_miss` of this re-integration: below 1 the optimum meets the accuracy
        requirement."""
        return verdicts.reintegration_miss(self.apex_error, self.cost_rel_error)


@cache
def _augmented(actuator: str, phase: str):
    """CasADi Functions (rhs, jacobian) of the state augmented with the cost and loss integrals."""
    m = HybridModel(actuator)
    nx = m.nx_flight if phase == "flight" else m.nx_stance
    x = ca.SX.sym("x", nx)
    T = ca.SX.sym("T")
    p = ca.SX.sym("p", len(PARAM_NAMES))
    sigma = ca.SX.sym("sigma")
    rhs = m.flight_rhs if phase == "flight" else m.stance_rhs
    power = m.power_flight if phase == "flight" else m.power_stance
    pw = power(x, T, p)
    mech, therm = pw[0], pw[1]
    rates = ca.vertcat(
        smooth_max0(mech, sigma),
        therm,
        smooth_max0(mech + therm, sigma),  # smoothed costs
        ca.fmax(mech, 0),
        ca.fmax(mech + therm, 0),  # exact mech, el
    )
    z = ca.SX.sym("z", rates.shape[0])
    f = ca.vertcat(rhs(x, T, p), rates)
    xz = ca.vertcat(x, z)
    fn = ca.Function("f", [xz, T, p, sigma], [f])
    jac = ca.Function("J", [xz, T, p, sigma], [ca.densify(ca.jacobian(f, xz))])
    return fn, jac, nx


def reintegrate(solution: Solution, *, rtol: float = 1e-10, atol: float = 1e-12) -> Reintegration:
    """Re-integrate one hop of `solution` from its apex state (see module docstring)."""
    act = solution.problem.actuator
    model = HybridModel(act)
    pv = param_vector(solution.params, solution.alpha)
    sigma = solution.sigma
    torque = solution.torque
    knots = solution.trajectory.control_t
    x0 = solution.trajectory.phases[0].x[0]
    nz = 5

    def run(phase, t0, state, event, t_max):
        fn, jac = (Evaluator(g) for g in _augmented(act, phase)[:2])

        def f(t, s):
            return fn(s, torque(t), pv, sigma).ravel()

        def J(t, s):
            return jac(s, torque(t), pv, sigma)

        event.terminal = True
        # integrate knot to knot so the kinks of the piecewise-linear torque are never stepped over
        t = t0
        for t_next in [*knots[(knots > t0 + 1e-12) & (knots < t_max)], t_max]:
            sol = solve_ivp(f, (t, t_next), state, method="Radau", jac=J, rtol=rtol, atol=atol, events=event)
            state = sol.y[:, -1]
            if sol.status == 1:
                return sol.t_events[0][0], sol.y_events[0][0]
            if sol.status < 0:
                raise RuntimeError(f"re-integration failed in {phase}: {sol.message}")
            t = t_next
        raise RuntimeError(f"no {event.__name__} event before t = {t_max:g} in {phase}")

    nxf = model.nx_flight
    nq = nxf // 2

    def touchdown(t, s):
        return s[0] - s[1]

    touchdown.direction = -1

    grf = Evaluator(model.grf)

    def liftoff(t, s):
        return float(grf(s[: model.nx_stance], torque(t), pv)[0, 0])

    liftoff.direction = -1

    def apex(t, s):
        return s[nq]

    apex.direction = -1

    horizon = 3.0 * solution.period + 1.0
    t_td, s = run("flight", 0.0, np.concatenate([x0, np.zeros(nz)]), touchdown, horizon)
    x_st, _ = model.touchdown(s[:nxf], pv)
    s = np.concatenate([np.asarray(x_st).ravel(), s[nxf:]])
    t_lo, s = run("stance", t_td, s, liftoff, horizon)
    xf = np.asarray(model.liftoff(s[: model.nx_stance])).ravel()
    s = np.concatenate([xf, s[model.nx_stance :]])
    # the apex event (yd falling through 0) cannot fire at lift-off itself, where yd > 0
    t_ap, s = run("flight", t_lo, s, apex, horizon)
    z = s[nxf:]
    smoothed = dict(zip(COSTS, z[:3], strict=True))
    exact = {"mech": z[3], "therm": z[1], "el": z[4]}
    target = solution.problem.params.apex_height
    cost_fn = solution.problem.cost_fn
    return Reintegration(
        apex_height=float(s[0]),
        apex_time=float(t_ap),
        apex_error=float(s[0] / target - 1.0),
        costs_smoothed={k: float(v) for k, v in smoothed.items()},
        costs_exact={k: float(v) for k, v in exact.items()},
        cost_rel_error=float(smoothed[cost_fn] / solution.cost - 1.0),
        events={"touchdown": float(t_td), "liftoff": float(t_lo)},
        state_error=float(np.max(np.abs(s[:nxf] - x0))),
    )
