"""Stability of an optimum's hop: the apex-to-apex return map and its multipliers, measured two ways.

The section is the apex (body velocity yd falling through 0). The map acts on the apex state without yd
(which is 0 there) and on the clock phase theta of the open-loop torque T_m(theta): a hop that starts
late on the clock meets a torque shifted in time, so the phase is part of the state. Coordinates
(`coordinates`): PEA (y, l, ld, theta), SEA (y, l, u, ld, ud, theta), lengths [l0], rates [l0 / time],
theta [time]. The map's eigenvalues are its multipliers; a hop is self-stabilising when all have modulus
below 1. One multiplier per coordinate: for a periodically forced system this spectrum is that of the
stroboscopic time-T map.

- `variational_map`: the optimiser's own hybrid model (`mjhop.model.dynamics`, friction smoothed as optimised),
  its variational equations integrated along the hop by scipy's Radau IIA, with the saltation matrices of
  touchdown and lift-off (reset map and guard, the lift-off guard depending on T_m(theta)) and the apex
  section's projection. Exact up to the integrator's tolerance.
- `mujoco_map`: central finite differences of one open-loop MuJoCo hop (callback actuation: the same
  smoothed friction), from perturbed apex states and clock phases to the next apex, located by linear
  interpolation between steps.

`compare_maps` says whether the two agree and, where they do not at the study's MuJoCo settings, why: MuJoCo's
soft floor, or a hop that is not linear over the difference step (`MapComparison`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cache

import casadi as ca
import numpy as np
from scipy.integrate import solve_ivp

from mjhop.model.dynamics import LAYOUTS, Evaluator, HybridModel, dense, linearisation, param_vector
from mjhop.sim.mjcf import CONTACT_SOLREF
from mjhop.solution import Solution


@dataclass(frozen=True)
class ReturnMap:
    """The linearised apex-to-apex map of one optimum. jacobian: (n x n) on `coordinates`; method says how
    it was measured; multipliers: its eigenvalues, largest modulus first."""

    name: str
    method: str
    coordinates: tuple[str, ...]
    jacobian: np.ndarray

    @property
    def multipliers(self) -> np.ndarray:
        eig = np.linalg.eigvals(self.jacobian)
        return eig[np.argsort(-np.abs(eig), kind="stable")]

    @property
    def largest(self) -> float:
        """The largest multiplier's modulus."""
        return float(np.abs(self.multipliers[0]))


def coordinates(actuator: str) -> tuple[str, ...]:
    """The section's coordinates: the flight state without yd, and the clock phase theta."""
    return (*(n for n in LAYOUTS[actuator].flight if n != "yd"), "theta")


# --- the optimiser's model -------------------------------------------------------------------------------------
@cache
def _variational(actuator: str, phase: str, cols: int) -> tuple[ca.Function, ca.Function]:
    """(rhs, jacobian) of w = (x, theta, vec(Phi)) for one phase, Phi of `cols` columns: x' = f(x, T_m),
    theta' = 1, Phi' = A Phi with A the Jacobian of (f, 1) in (x, theta), T_m = T(theta) of slope s."""
    m = HybridModel(actuator)
    nx = m.nx_flight if phase == "flight" else m.nx_stance
    rhs = m.flight_rhs if phase == "flight" else m.stance_rhs
    n = nx + 1
    w = ca.SX.sym("w", n + n * cols)
    T, slope = ca.SX.sym("T"), ca.SX.sym("s")
    p = ca.SX.sym("p", m.flight_rhs.size1_in(2))
    x = w[:nx]
    f = rhs(x, T, p)
    A = ca.horzcat(ca.jacobian(f, x), ca.jacobian(f, T) * slope)
    A = ca.vertcat(A, ca.DM.zeros(1, n))
    Phi = ca.reshape(w[n:], cols, n).T  # row-major vec, as numpy's ravel
    dPhi = ca.reshape((A @ Phi).T, n * cols, 1) if cols else ca.DM.zeros(0, 1)
    dw = ca.vertcat(f, 1.0, dPhi)
    args = [w, T, slope, p]
    return (
        ca.Function(f"var_{phase}", args, [dw]),
        ca.Function(f"var_jac_{phase}", args, [ca.densify(ca.jacobian(dw, w))]),
    )


class _Clocked:
    """T_m(theta) of an optimum, piecewise linear and periodic, with its slope."""

    def __init__(self, solution: Solution):
        self.t = solution.trajectory.control_t
        self.T = solution.trajectory.control_T
        self.period = solution.period

    def __call__(self, theta: float) -> float:
        return float(np.interp(np.mod(theta, self.period), self.t, self.T))

    def slope(self, theta: float) -> float:
        tau = np.mod(theta, self.period)
        i = int(np.clip(np.searchsorted(self.t, tau, side="right") - 1, 0, len(self.t) - 2))
        return float((self.T[i + 1] - self.T[i]) / (self.t[i + 1] - self.t[i]))

    def knots_between(self, a: float, b: float) -> np.ndarray:
        """Clock values in (a, b) where the slope changes (integration stops there, never steps over one)."""
        first = np.floor(a / self.period)
        knots = np.concatenate([self.t + (first + k) * self.period for k in range(3)])
        return knots[(knots > a + 1e-12) & (knots < b - 1e-12)]


def variational_map(solution: Solution, *, rtol: float = 1e-8, atol: float = 1e-10) -> ReturnMap:
    """The open-loop return map of `solution` from the variational equations of its own model (module doc)."""
    act = solution.problem.actuator
    nf = HybridModel(act).nx_flight
    z0 = np.append(solution.trajectory.phases[0].x[0], 0.0)
    _, Phi = _hop(solution, z0, np.eye(nf + 1), rtol=rtol, atol=atol)
    keep = [i for i in range(nf + 1) if i != nf // 2]
    return ReturnMap(
        solution.name, "variational equations of the optimiser's model", coordinates(act), Phi[np.ix_(keep, keep)]
    )


def _hop(solution: Solution, z0: np.ndarray, Phi0: np.ndarray, *, rtol: float, atol: float):
    """(z, Phi) at the first apex after one hop from the augmented flight state z0 = (x, theta), with the
    variational matrix carried from Phi0 (zero columns: the state alone)."""
    act = solution.problem.actuator
    fns = linearisation(act)
    pv = param_vector(solution.params, solution.alpha)
    clock = _Clocked(solution)
    model = HybridModel(act)
    nf, ns = model.nx_flight, model.nx_stance
    horizon = z0[-1] + 2.0 * solution.period

    def augmented_field(phase: str, x: np.ndarray, theta: float) -> np.ndarray:
        """The field of (x, theta)."""
        f = dense(fns[phase](x, clock(theta), pv)[0])[0]
        return np.append(f[:, 0], 1.0)

    def run(phase: str, z: np.ndarray, Phi: np.ndarray, event, t_max: float):
        n, cols = len(z), Phi.shape[1]
        rhs_fn, jac_fn = (Evaluator(f) for f in _variational(act, phase, cols))

        def rhs(t, w):
            return rhs_fn(w, clock(w[n - 1]), clock.slope(w[n - 1]), pv).ravel()

        def jac(t, w):
            return jac_fn(w, clock(w[n - 1]), clock.slope(w[n - 1]), pv)

        event.terminal = True
        w = np.concatenate([z, Phi.ravel()])
        t = z[-1]
        for t_next in [*clock.knots_between(t, t_max), t_max]:
            sol = solve_ivp(rhs, (t, t_next), w, method="Radau", jac=jac, rtol=rtol, atol=atol, events=event)
            if sol.status < 0:
                raise RuntimeError(f"variational integration failed in {phase}: {sol.message}")
            if sol.status == 1:
                w = sol.y_events[0][0]
                return w[:n], w[n:].reshape(n, cols)
            w, t = sol.y[:, -1], t_next
        raise RuntimeError(f"no {event.__name__} event before t = {t_max:g} in {phase}")

    def touchdown(t, w):
        return w[0] - w[1]

    touchdown.direction = -1

    def liftoff(t, w):
        return float(dense(fns["grf"](w[:ns], clock(w[ns]), pv)[0])[0][0, 0])

    liftoff.direction = -1
    nq = nf // 2

    def apex(t, w):
        return w[nq]

    apex.direction = -1

    # flight down
    z, Phi = run("flight", z0, Phi0, touchdown, horizon)
    F_minus = augmented_field("flight", z[:nf], z[nf])
    x_st, R = dense(*fns["touchdown"](z[:nf], pv))
    z_plus = np.append(x_st[:, 0], z[nf])
    DR = np.zeros((ns + 1, nf + 1))
    DR[:ns, :nf], DR[ns, nf] = R, 1.0
    grad = np.zeros(nf + 1)
    grad[0], grad[1] = 1.0, -1.0
    Phi = _saltation(DR, augmented_field("stance", z_plus[:ns], z_plus[ns]), F_minus, grad) @ Phi
    # stance, to lift-off at zero ground force (a guard that moves with T_m(theta))
    z, Phi = run("stance", z_plus, Phi, liftoff, horizon)
    F_minus = augmented_field("stance", z[:ns], z[ns])
    _, lam_x, lam_T = dense(*fns["grf"](z[:ns], clock(z[ns]), pv))
    x_fl, L = dense(*fns["liftoff"](z[:ns]))
    z_plus = np.append(x_fl[:, 0], z[ns])
    DR = np.zeros((nf + 1, ns + 1))
    DR[:nf, :ns], DR[nf, ns] = L, 1.0
    grad = np.append(lam_x[0], lam_T[0, 0] * clock.slope(z[ns]))
    Phi = _saltation(DR, augmented_field("flight", z_plus[:nf], z_plus[nf]), F_minus, grad) @ Phi
    # flight up, to the apex section yd = 0
    z, Phi = run("flight", z_plus, Phi, apex, horizon)
    F = augmented_field("flight", z[:nf], z[nf])
    section = np.zeros(nf + 1)
    section[nq] = 1.0
    return z, (np.eye(nf + 1) - np.outer(F, section) / (section @ F)) @ Phi


def _saltation(DR: np.ndarray, F_plus: np.ndarray, F_minus: np.ndarray, guard_gradient: np.ndarray) -> np.ndarray:
    """Saltation matrix of a reset DR at a guard with gradient `guard_gradient` (the guard's rate along the
    field before the event, grad . F_minus, in the denominator)."""
    return DR + np.outer(F_plus - DR @ F_minus, guard_gradient) / (guard_gradient @ F_minus)


# --- MuJoCo -----------------------------------------------------------------------------------------------------
def mujoco_map(
    solution: Solution,
    *,
    form: str = "callback",
    timestep: float = 5e-5,
    step: float = 1e-3,
    solref: tuple[float, float] = CONTACT_SOLREF,
) -> ReturnMap:
    """The open-loop return map of `solution` in MuJoCo by central differences of size `step` [l0, l0 / time
    or time] on each coordinate (module doc); `form`: the gear friction's actuation form; `solref`: the
    floor's contact (time constant [time], damping ratio).

    The step is large against the time step on purpose: a smaller perturbation moves touchdown by less than a
    step, where the discrete contact's texture (which step first penetrates) dominates the difference."""
    act = solution.problem.actuator
    names = coordinates(act)
    nf = len(LAYOUTS[act].flight)
    nq = nf // 2
    keep = [i for i in range(nf + 1) if i != nq]
    z0 = np.append(solution.trajectory.phases[0].x[0], 0.0)
    jac = np.zeros((len(keep), len(keep)))
    for col, i in enumerate(keep):
        ends = []
        for sign in (1.0, -1.0):
            z = z0.copy()
            z[i] += sign * step
            ends.append(mujoco_hop(solution, z, form=form, timestep=timestep, solref=solref)[keep])
        jac[:, col] = (ends[0] - ends[1]) / (2 * step)
    return ReturnMap(solution.name, f"MuJoCo finite differences ({form}, dt {timestep:g})", names, jac)


def mujoco_hop(
    solution: Solution,
    z0: np.ndarray,
    *,
    form: str = "callback",
    timestep: float = 1e-4,
    solref: tuple[float, float] = CONTACT_SOLREF,
) -> np.ndarray:
    """One open-loop MuJoCo hop from the apex state and clock phase z0 = (x, theta): the next apex's (x,
    theta - period), interpolated between the two steps around the yd zero crossing after lift-off; `solref`:
    the floor's contact."""
    import mujoco

    from mjhop.sim import actuation
    from mjhop.sim.mjcf import SimOptions, set_state
    from mjhop.sim.trace import record

    act, params, period = solution.problem.actuator, solution.params, solution.period
    dt = actuation.stable_timestep(params, form, timestep, solution.alpha)
    model = actuation.stable_model(act, params, form, SimOptions(timestep=dt, solref=solref), solution.alpha)
    data = mujoco.MjData(model)
    nf = len(z0) - 1
    set_state(model, data, act, z0[:nf])
    steps = int(np.ceil(1.5 * period / model.opt.timestep))
    t_mid = (np.arange(steps) + 0.5) * model.opt.timestep + z0[nf]
    schedule = np.interp(np.mod(t_mid, period), solution.trajectory.control_t, solution.trajectory.control_T)
    with actuation.installed(params, form, solution.alpha):
        trace = record(model, data, act, steps, lambda i, d: schedule[i])
    state = np.hstack([trace.qpos, trace.qvel])
    yd, foot = trace.qvel[:, 0], trace.qpos[:, 0] - trace.qpos[:, 1]
    touched = np.flatnonzero(foot <= 0)
    if not len(touched):
        raise RuntimeError(f"{solution.name}: no touchdown in MuJoCo within 1.5 periods")
    rising = touched[0] + np.flatnonzero(yd[touched[0] :] > 0)
    falling = rising[0] + np.flatnonzero(yd[rising[0] :] <= 0) if len(rising) else []
    if not len(falling):
        raise RuntimeError(f"{solution.name}: no apex after lift-off in MuJoCo within 1.5 periods")
    j = int(falling[0])
    frac = yd[j - 1] / (yd[j - 1] - yd[j])
    x = state[j - 1] + frac * (state[j] - state[j - 1])
    t_apex = trace.t[j - 1] + frac * (trace.t[j] - trace.t[j - 1])
    return np.append(x, t_apex + z0[nf] - period)


def model_difference_map(solution: Solution, step: float) -> ReturnMap:
    """The open-loop return map of `solution` by central differences of size `step` of whole hops of the
    optimiser's own model (integrated with its events, no variational equations): at a step where the hop
    is not linear, the differences leave the variational map, and so do MuJoCo's at that step."""
    act = solution.problem.actuator
    nf = HybridModel(act).nx_flight
    keep = [i for i in range(nf + 1) if i != nf // 2]
    z0 = np.append(solution.trajectory.phases[0].x[0], 0.0)

    def hop(i: int, sign: float) -> np.ndarray:
        z = z0.copy()
        z[i] += sign * step
        end = _hop(solution, z, np.zeros((nf + 1, 0)), rtol=1e-10, atol=1e-12)[0]
        return np.append(end[:nf], end[nf] - solution.period)[keep]

    jac = np.column_stack([(hop(i, 1.0) - hop(i, -1.0)) / (2 * step) for i in keep])
    method = f"central differences of the optimiser's model (step {step:g})"
    return ReturnMap(solution.name, method, coordinates(act), jac)


AGREEMENT = 0.05  # two measurements of the largest multiplier agree within this share of the variational one


def _agree(value: float, exact: float) -> bool:
    return abs(value - exact) <= AGREEMENT * exact


STIFF_FLOOR = (5e-5, 5.0)
"""[time, -] The contact (solref) of `compare_maps`'s MuJoCo floor nearest the optimiser's rigid one, at
STIFF_TIMESTEP: on the study's floor (time constant 1e-3) the foot sinks for some ms while the spring and the
leg move on, where the optimiser's touchdown stops the foot at once. On frictionless-sea-el (k at its bound:
a fast flight oscillation of the foot; its variational map 1.507) the largest multiplier is 1.000 on the
study's floor at dt 5e-5, 1.573 at dt 2.5e-5, and on floors of time constant 1e-4 (dt 2.5e-5) and 5e-5 (dt
1.25e-5) 1.526 and 1.516."""

STIFF_TIMESTEP = 1.25e-5  # [time] a quarter of the stiff floor's time constant (MuJoCo clamps it to 2 dt)

CLOSED_LOOP_TIMESTEP = 1.25e-5
"""[time] The time step of a closed loop's return map in MuJoCo (`closed_loop_map`, under the baseline and the
LQR), STIFF_TIMESTEP's. MuJoCo's one-hop map has a texture: which step first meets the soft floor moves the
apex after the hop, a sawtooth in the starting state about as large as the step, which a central difference
of 1e-3 reads as slope where it is as large as the slope over the difference step. Measured
(`tools/hop_texture.py`, one hop from apexes offset over +-3e-4, the largest residual of a straight line):
under the LQR on ballscrew-sea-el 9.3e-5 / 2.1e-5 / 5.5e-6 l0 at dt 2.5e-4 / 5e-5 / 1.25e-5 against a slope
of 0.05 (5e-5 over a step of 1e-3), open loop 6.4e-4 / 1.2e-4 / 3.3e-5. So at 2.5e-4 the LQR's multiplier
moved with the difference step (`tools/closed_loop_convergence.py`, steps 1e-3 / 3e-3: ballscrew-sea-el
0.480 / 0.299, frictionless-pea-therm 0.678 / 0.642); at 1.25e-5 it holds across steps and against half the
time step (ballscrew-sea-therm at its optimum of cost 0.061692: 0.218 / 0.245 / 0.241 at steps 3e-4 / 1e-3 /
3e-3, 0.240 at dt 6.25e-6; knee-sea-el 0.509 / 0.499 / 0.367, 0.505 at 6.25e-6: its map bends over 3e-3, its
gear's stick-slip)."""

DIFFERENCE_STEPS = (1e-3, 1e-4, 1e-5)
"""[l0, l0 / time or time] The difference steps `compare_maps` tries on the stiff floor, the study's first: where
a hop is not linear over 1e-3 (a grazing touchdown, a stick-slip of the gear friction), a smaller step finds the
linear map. knee-sea-el (variational 1.666): MuJoCo on the stiff floor 1.298 at 1e-3 and 1.595 at 1e-4, the
optimiser's model's own differences 1.288, 1.573 and 1.666 at 1e-3, 1e-4 and 1e-5. The grazing touchdown of
frictionless-pea-therm (variational 0.873) needs the smallest: MuJoCo 1.188, 0.935 and 0.875 at the three."""


@dataclass(frozen=True)
class MapComparison:
    """The open-loop largest multiplier of one optimum measured three ways (`compare_maps`): `variational`
    (the optimiser's model, exact), `mujoco` (MuJoCo at the study's settings: dt 5e-5, contact time
    constant 1e-3, step 1e-3), `stiff` ({difference step: MuJoCo on STIFF_FLOOR}, the steps tried in
    order) and `model_at_study_step` (the optimiser's model's own central differences at the study's step,
    None where not needed)."""

    variational: float
    mujoco: float
    stiff: dict[float, float]
    model_at_study_step: float | None

    def agrees(self, value: float) -> bool:
        """Whether `value` agrees with the variational map's largest multiplier (within AGREEMENT)."""
        return _agree(value, self.variational)

    @property
    def agreed_step(self) -> float | None:
        """The first difference step at which MuJoCo agrees with the variational map (the study's own, 1e-3,
        where it agrees at the study's settings), None where none does."""
        if self.agrees(self.mujoco):
            return DIFFERENCE_STEPS[0]
        return next((s for s, v in self.stiff.items() if self.agrees(v)), None)

    @property
    def reason(self) -> str:
        """Why MuJoCo at the study's settings does not agree ("" where it does): its soft floor, or a hop that
        is not linear over the study's difference step, in both models or in MuJoCo's only."""
        if self.agrees(self.mujoco):
            return ""
        first = DIFFERENCE_STEPS[0]
        if self.agrees(self.stiff[first]):
            return "the floor's softness"
        if self.model_at_study_step is not None and _agree(self.model_at_study_step, self.stiff[first]):
            return f"the hop is not linear over a step of {first:g} (so are the optimiser's model's differences)"
        return f"MuJoCo's hop is not linear over a step of {first:g} (the optimiser's model's differences are)"

    def to_dict(self) -> dict:
        return {
            "variational": self.variational,
            "mujoco": self.mujoco,
            "stiff": {f"{s:g}": v for s, v in self.stiff.items()},
            "model_at_study_step": self.model_at_study_step,
        }

    @classmethod
    def from_dict(cls, d: dict) -> MapComparison:
        """The comparison `to_dict` wrote."""
        stiff = {float(s): float(v) for s, v in d["stiff"].items()}
        return cls(float(d["variational"]), float(d["mujoco"]), stiff, d["model_at_study_step"])


def compare_maps(solution: Solution) -> MapComparison:
    """The open-loop map of `solution` from the variational equations and from MuJoCo at the study's settings;
    where the two largest multipliers differ by more than AGREEMENT, MuJoCo again on STIFF_FLOOR at each of
    DIFFERENCE_STEPS until it agrees, and the optimiser's model's own differences at the study's step, which
    tell a hop that is not linear over that step (both models' differences leave the exact map) from one
    where MuJoCo's alone is not."""
    var = variational_map(solution).largest
    study = mujoco_map(solution).largest
    stiff: dict[float, float] = {}
    model = None
    if not _agree(study, var):
        for step in DIFFERENCE_STEPS:
            stiff[step] = mujoco_map(solution, timestep=STIFF_TIMESTEP, step=step, solref=STIFF_FLOOR).largest
            if _agree(stiff[step], var):
                break
        if not _agree(stiff[DIFFERENCE_STEPS[0]], var):
            model = model_difference_map(solution, DIFFERENCE_STEPS[0]).largest
    return MapComparison(var, study, stiff, model)


def closed_loop_map(solution: Solution, options, *, step: float = 1e-3) -> ReturnMap:
    """The return map of `solution` in MuJoCo under a study's controller (`robustness.StudyOptions`: open
    loop, the baselines or the LQR, at its time step, native friction), by central differences of one hop.

    The coordinates: the apex state without yd, the clock phase theta where the controller runs on the clock
    (open loop, the PEA baseline), and the per-hop controller state c where it has one (the baseline's pump,
    the LQR's correction), stepped by the change that an apex error of `step` [l0] would make to it.

    The LQR's correction raises the hop along one family and lowers it along another, so its closed loop is
    piecewise linear with a kink at c = 0, and central differences across the kink average the two pieces'
    slopes (measured: frictionless-sea-mech 0.87 averaged, 0.43 at its largest piece; knee-sea-therm's
    lowering piece above its average). So the map is measured piece by piece (`one_sided`; a direction
    that the torque limit closes keeps c at 0, the LQR without the correction there) and the piece with the
    largest multiplier is returned, its method naming it. Within a piece the column of c is a one-sided
    difference on the piece's own side (c = +-c_step against c = 0): the other side of a piece is the
    family's mirror image, which the plant does not follow where the torque limit clips it, so a central
    difference there averages the family's response with a clipped one (ballscrew-sea-mech, 75 % of its
    stance at T_mmax, dt 2.5e-4: the lowering piece's apex per unit c 0.195 across the mirror against 0.248
    on its own side, its multiplier 0.578 across and 0.408 one-sided; a run of the study's law from c = -0.01
    takes c to -0.003 in one hop; `tools/closed_loop_pieces.py`)."""
    from mjhop.sim import control

    act, mode = solution.problem.actuator, options.mode
    if mode != "lqr":
        ref = control.reference(solution)
        gains = options.gains
        on_clock = mode == "open-loop" or (mode == "tracking" and not gains.reindexes(act))
        pump = mode == "tracking" and gains.pump_gain(act) > 0
        apex = np.array([solution.problem.params.apex_height + step])
        c_step = abs(float(control.pump_step(ref, apex, gains.pump_gain(act))[0])) if pump else 0.0
        jac, names = _central_differences(solution, options, step, on_clock, c_step, None)
        return ReturnMap(solution.name, f"MuJoCo finite differences under {mode} (dt {options.timestep:g})", names, jac)
    return max(closed_loop_pieces(solution, options, step=step), key=lambda m: m.largest)


C_COLUMNS = ("own side", "across", "whole law")


def closed_loop_pieces(
    solution: Solution, options, *, step: float = 1e-3, c_column: str = "own side"
) -> list[ReturnMap]:
    """The LQR's closed loop in MuJoCo (`closed_loop_map`), one map per piece of its per-hop correction, raise
    then lower (a direction the torque limit closes: the LQR without the correction). c_column says how c's
    column is differenced: "own side" (one-sided on the piece's side of c = 0, as `closed_loop_map`), "across"
    (central across c = 0, on the piece and its mirror image) or "whole law" (central across c = 0 on the
    law itself, which raises on one side and lowers on the other: one map): the last two for comparison only."""
    from mjhop.sim import batch, lqr

    if c_column not in C_COLUMNS:
        raise ValueError(f"c_column = {c_column!r}: use one of {', '.join(C_COLUMNS)}")
    law = batch.lqr_law(solution, options)
    design = lqr.design(solution, options.weights)
    apex = np.array([solution.problem.params.apex_height + step])
    method = f"MuJoCo finite differences under lqr (dt {options.timestep:g})"

    def c_step(piece) -> float:
        return (
            abs(float(piece.correction_step(apex, np.zeros(1), np.zeros((1, 2), bool))[0])) if piece.apex_gain else 0.0
        )

    if c_column == "whole law":
        jac, names = _central_differences(solution, options, step, False, c_step(law), law)
        return [ReturnMap(solution.name, f"{method}, the whole law, c across c = 0", names, jac)]
    pieces = []
    for i, direction in enumerate(("raise", "lower")):
        if law.apex_gain and law.rise[i] * lqr.MAX_CORRECTION >= lqr.REACH:
            piece = one_sided(law, design, solution, direction)
        else:
            piece = law.replaced(apex_gain=0.0)
        side = (1.0 if direction == "raise" else -1.0) if c_column == "own side" else 0.0
        jac, names = _central_differences(solution, options, step, False, c_step(piece), piece, c_side=side)
        across = "" if c_column == "own side" else ", c across c = 0"
        pieces.append(ReturnMap(solution.name, f"{method}, the {direction} piece{across}", names, jac))
    return pieces


def one_sided(law, design, solution: Solution, direction: str):
    """The LQR's batch law `law` (of `design`) on one piece of its closed loop: the per-hop correction c moves
    the reference along `direction`'s family ("raise" or "lower") for either sign of c (c < 0: its mirror
    image), with that direction's rise as `law` measured it, so the hop-to-hop map is linear around c = 0."""
    from mjhop.sim import lqr

    kept = design.raise_ if direction == "raise" else design.lower
    mirror = lqr.Correction(-kept.torque, -kept.stance, -kept.flight_up, kept.rise)
    sides = (kept, mirror) if direction == "raise" else (mirror, kept)
    piece = lqr.BatchLaw(replace(design, raise_=sides[0], lower=sides[1]), solution, latency=law.latency)
    rise = law.rise[0 if direction == "raise" else 1]
    return piece.replaced(rise=(rise, rise), apex_gain=law.apex_gain)


def _central_differences(
    solution: Solution, options, step: float, on_clock: bool, c_step: float, law, *, c_side: float = 0.0
):
    """(Jacobian, coordinate names) of one hop's apex-to-apex map by central differences (`closed_loop_map`);
    c_side +1 or -1 makes c's column a one-sided difference on that side of c = 0 (c = c_side x c_step
    against c = 0: a piece of the LQR's loop, `one_sided`)."""
    from mjhop.studies import robustness as rb

    act = solution.problem.actuator
    nf = len(LAYOUTS[act].flight)
    nq = nf // 2
    state_coords = [i for i in range(nf) if i != nq]
    names = [LAYOUTS[act].flight[i] for i in state_coords] + (["theta"] if on_clock else []) + (["c"] if c_step else [])
    dim = len(names)
    offsets, clocks, cs = np.zeros((2 * dim, nf)), np.zeros(2 * dim), np.zeros(2 * dim)
    steps = [step] * len(state_coords) + ([step] if on_clock else []) + ([c_step] if c_step else [])
    for k in range(dim):
        for r, sign in ((2 * k, 1.0), (2 * k + 1, -1.0)):
            if k < len(state_coords):
                offsets[r, state_coords[k]] = sign * steps[k]
            elif names[k] == "theta":
                clocks[r] = sign * steps[k]
            elif c_side:
                cs[r] = c_side * steps[k] if sign > 0 else 0.0
            else:
                cs[r] = sign * steps[k]
    one_hop = replace(options, hops=1)
    runs = rb.simulate(
        solution,
        rb.errors_matrix([{}] * (2 * dim)),
        one_hop,
        offsets,
        clock_offsets=clocks,
        controller_state=cs,
        law=law,
    )
    if np.any(runs.hops < 1):
        raise RuntimeError(f"{solution.name}: a perturbed hop failed under {options.mode}")
    ends = [runs.apex_state[:, 0, state_coords]]
    if on_clock:
        ends.append((runs.apex_time[:, 0] + clocks - solution.period)[:, None])
    if c_step:
        ends.append(runs.apex_controller[:, 0, None])
    end = np.hstack(ends)
    spans = [2 * h for h in steps[:-1]] + [c_side * steps[-1] if c_side and c_step else 2 * steps[-1]]
    jac = np.column_stack([(end[2 * k] - end[2 * k + 1]) / spans[k] for k in range(dim)])
    return jac, tuple(names)
