"""A periodic, event-indexed LQR along an optimum: one feedback design for PEA and SEA from the optimiser's model.

The design model is the optimiser's hybrid model (`mjhop.model.dynamics`, gear friction smoothed as optimised),
linearised along the optimum on a uniform grid of each phase (flight down, stance, flight up) and
discretised exactly (matrix exponential, zero-order hold on T_m). The reference is indexed by phase, not
by the clock: stance by the time since touchdown, flight up by the time since lift-off, flight down by the
predicted time to touchdown (a ballistic fall of the centre of mass to its touchdown height, recomputed as
it falls). A flight that lasts longer in the simulation than in the optimum holds its reference at the
phase's end state until the next event. A stance that outlasts the optimum's with the body at or above its
lift-off height is over in all but the floor's say (the soft floor sees the foot leave some ms late), so
from the stance reference's end on the flight-up law acts, on the clock run on from the stance's; held at
its end state there, the stance law pushed the leg against the floor and kept the foot down (ballscrew-pea-
mech's nominal hop: 1.084x the optimiser's cost at dt 1e-3, 1.62x at 5e-4, with the rule 1.033x and 1.013x).
A stance that outlasts it below that height (a heavier or softer hopper, still rising) keeps the stance law
held at its end: switching there regardless of the height retracted such legs early, 200 draws of 5 %
errors (seed 1, 20 hops) on target 98.5 -> 88.5 % for frictionless-pea-mech and 97.5 -> 86.5 % for
knee-pea-el. Running the reference on past the end along the phase's own dynamics brought ballscrew-pea-mech
to 1.035x but cost frictionless-pea-mech its target (96 % on target).

With the reference re-indexed at each event, the deviation jumps at touchdown and lift-off by the reset
map's Jacobian applied to the deviation slid along the flow onto the guard,

    J = DR (I - f- grad(g)^T / (grad(g) . f- + dg/dt)),

(the saltation matrix of a re-indexed reference: the timing error is absorbed, not carried), the lift-off
guard being the ground force, which moves with T_m(t). The periodic Riccati equation is solved backwards
over `cycles` periods with these jumps, until the gains repeat.

Weights: R = 1/K per unit time (the thermal cost's own weight on torque); Q = scale x the flow-projected
diag(1 / position_scale^2, 1 / velocity_scale^2) per unit time, projected off the flow direction so that
the gains do not fight a timing error the re-indexing already absorbs. `scale` trades cost against
robustness (larger: stiffer tracking, more torque). In the PEA's flight phases the leg's rows and columns
(l, ld) of that projected weight are then scaled by `Weights.pea_leg_flight` (`_state_weight`).

The per-hop correction c (integral action on the apex height, `BatchLaw.correction_step`) moves the whole
reference, not only the torque: per unit c a stance torque along the motor's own motion (T_mmax
omega_ref / max |omega_ref|, left out where the feed-forward already sits at the limit in that direction),
together with the state this torque produces in the design model (stance and flight up, from the apex of
the nominal hop). The reference stays a solution of the model, so the LQR carries the correction out
instead of cancelling it. Raising (c > 0) and lowering (c < 0) the hop are two such families, since the
torque limit can close one direction and not the other. The correction is on for both actuators but where
the optimum's touchdown grazes (`DEFAULT_APEX_GAIN`, `GRAZING`).

Frames and units: states in each phase's layout (`dynamics.LAYOUTS`), lengths [l0], velocities [l0 / time],
T_m [m0 g l0 / rad]; the gains K [T_m per state unit] give T_m = T_ref - K (x - x_ref), clamped to +-T_mmax
by the motor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import expm

from mjhop.model.dynamics import LAYOUTS, HybridModel, dense, linearisation, param_vector
from mjhop.model.params import ParameterError
from mjhop.solution import Solution

SATURATED = 0.99  # a feed-forward at this share of T_mmax leaves no room for more torque that way


@dataclass(frozen=True)
class Weights:
    """scale [-] of the state weight; position_scale [l0] and velocity_scale [l0 / time]: the deviations that
    weigh as much as a torque of sqrt(K) [m0 g l0 / rad] (R = 1 / K); pea_leg_flight [-]: the factor on the
    leg's rows and columns of a PEA flight phase's weight, applied after the flow projection
    (`_state_weight`)."""

    scale: float = 0.1
    position_scale: float = 0.01
    velocity_scale: float = 0.1
    pea_leg_flight: float = 0.3

    def __post_init__(self) -> None:
        for name in ("scale", "position_scale", "velocity_scale", "pea_leg_flight"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ParameterError(f"Weights.{name} = {value!r}: give a positive number")


@dataclass(frozen=True)
class PhaseTable:
    """One phase on its grid of the optimum's clock: tau (N,) [time], reference states x (N, nx) in the phase's
    layout, feed-forward T (N,), gains K (N, nx)."""

    tau: np.ndarray
    x: np.ndarray
    T: np.ndarray
    K: np.ndarray


@dataclass(frozen=True)
class Correction:
    """One direction of the per-hop correction, per unit |c|: the stance torque [m0 g l0 / rad] on the stance
    grid, the reference's state change in stance (stance layout) and flight up (flight layout), and the
    apex's change per unit of signed c [l0] in the design model (positive when the direction works)."""

    torque: np.ndarray = field(repr=False)
    stance: np.ndarray = field(repr=False)
    flight_up: np.ndarray = field(repr=False)
    rise: float


@dataclass(frozen=True)
class HybridLQR:
    """The design: per phase its table, the optimum's event times [0, t_td, t_lo, period], the weights, the
    closed loop's linear apex-to-apex multipliers (the design model's prediction, largest first), and the
    per-hop correction's two directions (raise: c > 0, lower: c < 0; module doc)."""

    name: str
    actuator: str
    phases: tuple[PhaseTable, PhaseTable, PhaseTable]
    events: np.ndarray
    weights: Weights
    multipliers: np.ndarray = field(repr=False)
    raise_: Correction
    lower: Correction

    @property
    def largest_multiplier(self) -> float:
        return float(np.abs(self.multipliers[0]))


def design(solution: Solution, weights: Weights | None = None, *, step: float = 2e-3, cycles: int = 8) -> HybridLQR:
    """The periodic event-indexed LQR of `solution` on grids of about `step` [time] (module doc)."""
    w = weights or Weights()
    act = solution.problem.actuator
    model = HybridModel(act)
    fns = linearisation(act)
    pv = param_vector(solution.params, solution.alpha)
    events = solution.phase_bounds()
    grids = [
        np.linspace(events[ph], events[ph + 1], max(8, math.ceil((events[ph + 1] - events[ph]) / step)) + 1)
        for ph in range(3)
    ]
    refs = [_reference(solution, ph, grids[ph]) for ph in range(3)]
    names = ("flight", "stance", "flight")
    steps = []  # per phase: [(A_d, B_d, Q_d)] for each interval
    for ph in range(3):
        tau, x = grids[ph], refs[ph]
        h = np.diff(tau)
        phase_steps = []
        for k in range(len(h)):
            f, A, B = dense(*fns[names[ph]](x[k], solution.torque(tau[k]), pv))
            phase_steps.append((*_discretise(A, B, h[k]), _state_weight(act, names[ph], f[:, 0], w) * h[k]))
        steps.append(phase_steps)
    R = 1.0 / solution.params.K
    jumps = _jumps(solution, refs, grids, fns, pv, model)  # jumps[ph]: from the end of phase ph to the next
    gains, P = [None, None, None], None
    for _ in range(cycles):
        for ph in (2, 1, 0):
            nx = refs[ph].shape[1]
            P = np.zeros((nx, nx)) if P is None else jumps[ph].T @ P @ jumps[ph]
            K = np.zeros((len(steps[ph]) + 1, nx))
            for k in range(len(steps[ph]) - 1, -1, -1):
                A, B, Q = steps[ph][k]
                S = R * (grids[ph][k + 1] - grids[ph][k]) + (B.T @ P @ B).item()
                K[k] = (B.T @ P @ A)[0] / S
                P = Q + A.T @ P @ (A - B @ K[k : k + 1])
                P = 0.5 * (P + P.T)
            K[-1] = K[-2]
            gains[ph] = K
    tables = tuple(PhaseTable(grids[ph], refs[ph], solution.torque(grids[ph]), gains[ph]) for ph in range(3))
    mult = _closed_loop_multipliers(steps, gains, jumps, model.nx_flight)
    corrections = [_correction(solution, tables[1], steps, jumps, sign) for sign in (1.0, -1.0)]
    return HybridLQR(solution.name, act, tables, events, w, mult, *corrections)  # type: ignore[arg-type]


def _reference(solution: Solution, phase: int, tau: np.ndarray) -> np.ndarray:
    """The optimum's state on the clock values `tau` of one phase, in that phase's layout (linear between
    collocation points)."""
    arr = solution.trajectory.phases[phase]
    start = solution.phase_bounds()[phase]
    s = (tau - start) / solution.trajectory.durations[phase]
    return np.column_stack([np.interp(s, arr.tau, arr.x[:, j]) for j in range(arr.x.shape[1])])


def _discretise(A: np.ndarray, B: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation over h: (expm(A h), int_0^h expm(A s) ds B)."""
    n = A.shape[0]
    M = np.zeros((n + 1, n + 1))
    M[:n, :n], M[:n, n:] = A, B
    E = expm(M * h)
    return E[:n, :n], E[:n, n:]


def _state_weight(actuator: str, phase: str, f: np.ndarray, w: Weights) -> np.ndarray:
    """Q per unit time: scale x diag(1/s^2) with the flow direction projected out (in scaled coordinates); in a
    PEA flight phase the leg's rows and columns then scaled by `w.pea_leg_flight`.

    Why the PEA leg's factor: on the grazing PEA C_therm optima (`GRAZING`) the LQR at the full leg weight
    tracks the leg's flight oscillation, which a detuned spring no longer makes, and misses the apex. The
    factor scales the projected weight, so part of the weight lies on the flow direction of a PEA flight phase.
    Measured (the robustness study, `tools/robustness_study.py`, 1000 draws of seed 0, factor 1 / 0.3):
    ballscrew-pea-therm on target (5 % of the fall height, hops 3-20) 91.0 / 100 %, steady p95 1.21 / 0.36 %,
    median cost increase +57 / +49 %; frictionless-pea-therm 14.0 / 24.3 %, cost +2670 / +1577 %; the other
    seven PEA optima within 0.5 point on target and 1.6 points of cost. The SEA keeps the full weight."""
    layout = LAYOUTS[actuator]
    names = layout.flight if phase == "flight" else layout.stance
    s = np.array([w.velocity_scale if n.endswith("d") else w.position_scale for n in names])
    fs = f / s
    proj = np.eye(len(s)) - np.outer(fs, fs) / max(fs @ fs, 1e-300)
    Q = w.scale * np.diag(1 / s) @ proj @ np.diag(1 / s)
    if actuator == "pea" and phase == "flight":
        d = np.array([math.sqrt(w.pea_leg_flight) if n in ("l", "ld") else 1.0 for n in names])
        Q = d[:, None] * Q * d[None, :]
    return Q


def _jumps(solution, refs, grids, fns, pv, model) -> list[np.ndarray]:
    """Re-indexed jump matrices: touchdown (end of flight down), lift-off (end of stance), apex (identity)."""
    nf, ns = model.nx_flight, model.nx_stance
    x_td, t_td = refs[0][-1], grids[0][-1]
    f_minus = dense(fns["flight"](x_td, solution.torque(t_td), pv)[0])[0][:, 0]
    DR = dense(fns["touchdown"](x_td, pv)[1])[0]
    grad = np.zeros(nf)
    grad[0], grad[1] = 1.0, -1.0
    J_td = DR @ (np.eye(nf) - np.outer(f_minus, grad) / (grad @ f_minus))
    x_lo, t_lo = refs[1][-1], grids[1][-1]
    f_minus = dense(fns["stance"](x_lo, solution.torque(t_lo), pv)[0])[0][:, 0]
    _, lam_x, lam_T = dense(*fns["grf"](x_lo, solution.torque(t_lo), pv))
    eps = 1e-6
    slope = (solution.torque(t_lo) - solution.torque(t_lo - eps)) / eps
    grad = lam_x[0]
    DL = dense(fns["liftoff"](x_lo)[1])[0]
    J_lo = DL @ (np.eye(ns) - np.outer(f_minus, grad) / (grad @ f_minus + lam_T[0, 0] * slope))
    return [J_td, J_lo, np.eye(nf)]


def _correction(solution: Solution, stance: PhaseTable, steps, jumps, sign: float) -> Correction:
    """The correction's direction `sign` (+1 raise, -1 lower; module doc): the torque sign T_mmax omega_ref /
    max |omega_ref| on the stance grid, zero where the feed-forward sits at the limit in that torque's
    direction, and its open-loop response through the design model's stance ZOH steps and lift-off jump
    (the deviation is zero at touchdown: the correction starts there)."""
    act = solution.problem.actuator
    tmax = solution.params.T_mmax
    omega = stance.x[:, LAYOUTS[act].stance.index("ud" if act == "sea" else "yd")]
    push = sign * tmax * omega / max(np.abs(omega).max(), 1e-12)
    at_limit = (np.abs(stance.T) >= SATURATED * tmax) & (np.sign(stance.T) == np.sign(push))
    torque = np.where(at_limit, 0.0, push)
    dx = np.zeros(stance.x.shape[1])
    in_stance = [dx]
    for k, (A, B, _) in enumerate(steps[1]):
        dx = A @ dx + B[:, 0] * torque[k]
        in_stance.append(dx)
    dx = jumps[1] @ dx
    up = [dx]
    for A, _, _ in steps[2]:
        dx = A @ dx
        up.append(dx)
    return Correction(torque, np.array(in_stance), np.array(up), float(sign * dx[0]))


def _closed_loop_multipliers(steps, gains, jumps, nf: int) -> np.ndarray:
    """Eigenvalues of the closed loop's linear map over one cycle from the apex, largest modulus first."""
    M = np.eye(nf)
    for ph in range(3):
        for k, (A, B, _) in enumerate(steps[ph]):
            M = (A - B @ gains[ph][k : k + 1]) @ M
        M = jumps[ph] @ M
    eig = np.linalg.eigvals(M)
    return eig[np.argsort(-np.abs(eig), kind="stable")]


# --- the law, for many simulations at once -----------------------------------------------------------------------
MOTOR_COORDINATE = {"pea": "l", "sea": "u"}  # the coordinate the motor drives (MuJoCo's actuated joint)
MAX_CORRECTION = 1.0  # |c| at most: T_mmax at the motor's fastest point on top of the feed-forward (anti-windup)
CORRECTION_RATE = 0.7
"""The share of an apex error the correction removes per hop (in the linear model). Measured (MuJoCo closed-loop
return map at dt 2.5e-4, largest multiplier, `stability.closed_loop_map`): 0.7 puts it at 0.19-0.43 on the 16
optima with the correction on; at 0.5 / 0.7 / 0.8 / 1.0, ballscrew-sea-mech (75 % of its stance at T_mmax,
raising closed) 0.528 / 0.408 / 0.361 / 0.299 and frictionless-sea-mech (room both ways) 0.508 / 0.283 /
0.152 / 0.147. The faster rates are not measured on the Monte Carlo, so the rate stays at 0.7."""
REACH = 0.005  # [l0]: a direction whose bounded correction moves the apex less than this is not used
DEFAULT_APEX_GAIN = {"pea": 1.0, "sea": 1.0}
"""On for both actuators, but where the optimum's touchdown is grazing (`GRAZING`). The SEA's proportional LQR leaves
the apex off target under a parameter error and the correction brings it back. On the seven PEA optima whose touchdown
does not graze, the robustness study (1000 draws of 5 % errors, seed 0, 20 hops, dt 1e-3, the leg's full flight weight;
on target within 5 % of the fall height over hops 3-20) measured, without / with it: on target 94-100 % -> 99-100 % on
six (knee-pea-el 94 -> 98 %) and 71 % either way on knee-pea-mech, whose raising the torque limit closes; steady apex
p95 0.4-1.3 % -> 0.1-0.7 % on the six; the median cost increase within 0.2 points; the largest closed-loop multiplier
(measured at dt 2.5e-4) up from 0.004-0.14 to 0.19-0.48, the correction's own hop-to-hop mode."""
GRAZING = 0.1
"""A touchdown whose foot arrives at less than this share of the body's speed (`touchdown_foot_speed`) is
grazing: its time is ill-conditioned in every error that moves the foot, and the per-hop correction there
excites a hop-to-hop alternation instead of removing the apex error (frictionless-pea-therm, foot at 0.3 %
of the body's speed: its nominal hop under the LQR 38x the optimiser's cost at dt 2.5e-4 with the correction,
1.054x without; ballscrew-pea-therm, 6.1 %: steady p95 4.8 -> 13 %), so there it is off. A smaller gain does
not help (200 draws of seed 1, dt 1e-3, gain 0 / 0.2 / 0.5: ballscrew-pea-therm on target 59.5 / 57.5 / 54.5 %,
frictionless-pea-therm's nominal hop at dt 2.5e-4 1.055x / 1.20x / 5.05x the optimiser's cost). The other
optima's feet arrive at 13-149 % of the body's speed.
What moves a grazing optimum's apex is the leg's flight oscillation (the foot on the spring against the reflected rotor
inertia), timed to bring the foot to rest at touchdown: on frictionless-pea-therm (20 hops, dt 1e-3, weight scale 0.1,
the leg's full flight weight: `Weights.pea_leg_flight` 1) an error of +-5 % in k or j_rot alone puts the apexes 1-4 %
high and the per-hop cost at 28-36x the optimiser's (0.0128: the optimum barely uses its motor), while +-5 % in zeta,
m1, m2 or T_f stays within 0.3 % at 1.4-2.4x. A stiffer LQR holds those apexes (scale 100: within 0.4 %). At the
leg's full flight weight its nominal hop cost 22x the optimiser's at dt 2.5e-4; at `Weights.pea_leg_flight` 0.3
and judged at the step that resolves it (3.125e-5 there), 1.019x at scale 50, where 95.5 % of the weight
tuning's draws are on target (`tuning.WeightTuning`)."""


def touchdown_foot_speed(solution: Solution) -> float:
    """The foot's speed at the optimum's touchdown as a share of the body's, |yd - ld| / |yd| [-]: the rate at
    which the touchdown guard (foot height y - l = 0) is crossed, against the body's fall. The touchdown's
    saltation matrix divides by it, so near 0 (a grazing touchdown: the leg pulls the foot up to rest as
    it arrives, which spares the impact loss) the touchdown time, and the hop after it, is ill-conditioned
    in every parameter that moves the foot's height."""
    x = solution.trajectory.phases[0].x[-1]
    names = LAYOUTS[solution.problem.actuator].flight
    yd, ld = x[names.index("yd")], x[names.index("ld")]
    return float(abs(yd - ld) / max(abs(yd), 1e-12))


class BatchLaw:
    """The design applied to a batch of MuJoCo hoppers (states in MuJoCo's flight layout, one row per run).

    Per chunk of steps: the phase time of each run (`clock`), then T_m = T_ref - K (x - x_ref) with the
    reference moved by the per-hop correction c (`control`; the module doc). The gains on the motor
    coordinate and its rate go into MuJoCo's affine actuator bias and act at every step; the others act on
    the state at the chunk's start. A stance chunk that starts past the stance reference's end with the body
    at or above its lift-off height runs on the flight-up law (the module doc). After each apex c moves so
    that the apex offset it holds changes by -apex_gain x CORRECTION_RATE x (apex error), through the rise
    per unit c of each direction (the design's, or as measured in the simulation it runs in); a direction
    whose rise at MAX_CORRECTION is below REACH is not used (the torque limit closes it), |c| <=
    MAX_CORRECTION, and c does not grow in a direction while the stance torque sits at its limit that way."""

    def __init__(
        self,
        lqr: HybridLQR,
        solution: Solution,
        *,
        apex_gain: float | None = None,
        latency: tuple[float, float] = (0.0, 0.0),
    ):
        act = solution.problem.actuator
        model = HybridModel(act)
        layout = LAYOUTS[act]
        self.nq = model.nx_flight // 2
        self.motor = layout.flight.index(MOTOR_COORDINATE[act])
        self.events = lqr.events
        self.g = solution.params.g
        self.mass = solution.params.m1 + solution.params.m2
        self.foot_share = solution.params.m2 / self.mass
        self.apex_height = solution.params.apex_height
        if apex_gain is None:
            apex_gain = DEFAULT_APEX_GAIN[act] if touchdown_foot_speed(solution) >= GRAZING else 0.0
        self.apex_gain = apex_gain
        self.latency = latency  # how late the simulation sees touchdown and lift-off [time]
        self.rise = (lqr.raise_.rise, lqr.lower.rise)  # apex change per unit c, raising and lowering [l0]
        self.tau, self.X, self.T, self.K = [], [], [], []
        for ph, table in enumerate(lqr.phases):
            X, K = (table.x, table.K) if ph != 1 else self._embed_stance(act, model, table)
            self.tau.append(table.tau)
            self.X.append(X)
            self.T.append(table.T)
            self.K.append(K)
        x_td = lqr.phases[0].x[-1]
        self.com_td = x_td[0] - self.foot_share * x_td[1]
        m, mv, nf = self.motor, self.motor + self.nq, 2 * self.nq
        self._others = [j for j in range(nf) if j not in (m, mv)]
        moves = [self._moves(model, lqr, ph) for ph in range(3)]  # per phase: (raise, lower) x (torque, state)
        # Per step the law needs only the feed-forward and the motor coordinate's reference and rate, each
        # with the two directions' changes: one table per phase, interpolated once; the whole state only at
        # a chunk's start.
        self._motor_table = [
            np.column_stack(
                [self.T[ph], self.X[ph][:, m], self.X[ph][:, mv]]
                + [col for T, dX in moves[ph] for col in (T, dX[:, m], dX[:, mv])]
            )
            for ph in range(3)
        ]
        self._start_table = [np.hstack([self.X[ph], self.K[ph], moves[ph][0][1], moves[ph][1][1]]) for ph in range(3)]

    def _moves(self, model: HybridModel, lqr: HybridLQR, ph: int) -> list[tuple[np.ndarray, np.ndarray]]:
        """Phase ph's reference changes per unit c, raising and lowering: (torque (N,), state (N, nf))."""
        n, nf = len(self.tau[ph]), 2 * self.nq
        out = []
        for corr in (lqr.raise_, lqr.lower):
            if ph == 0:
                out.append((np.zeros(n), np.zeros((n, nf))))
            elif ph == 1:
                lift = model.liftoff.map(n)
                x = lqr.phases[1].x
                dX = np.asarray(lift((x + corr.stance).T)).T - np.asarray(lift(x.T)).T
                out.append((corr.torque, dX))
            else:
                out.append((np.zeros(n), corr.flight_up))
        return out

    def replaced(self, **changes) -> BatchLaw:
        """A copy with some attributes changed (apex_gain, rise, latency)."""
        import copy

        other = copy.copy(self)
        for name, value in changes.items():
            if not hasattr(other, name):
                raise AttributeError(f"BatchLaw has no {name!r}")
            setattr(other, name, value)
        return other

    def _embed_stance(self, act: str, model: HybridModel, table: PhaseTable) -> tuple[np.ndarray, np.ndarray]:
        """Stance reference and gains in the flight layout. The reference: the lift-off map (l = y, ld = yd).
        The gains act on the stance coordinates themselves (for PEA the body's (y, yd), not the leg's (l, ld),
        which a soft floor lets differ by the foot's sink under load)."""
        X = np.asarray(model.liftoff.map(len(table.tau))(table.x.T)).T
        stance, flight = LAYOUTS[act].stance, LAYOUTS[act].flight
        K = np.zeros((len(table.tau), len(flight)))
        for j, name in enumerate(stance):
            K[:, flight.index(name)] = table.K[:, j]
        return X, K

    def clock(self, phase: np.ndarray, sim_t: np.ndarray, t_event: np.ndarray, x: np.ndarray) -> np.ndarray:
        """Phase time on the optimum's clock (n x steps): since the last event in stance and flight up (plus the
        simulation's detection latency; held at the apex, where a stance runs on into flight up's time, which
        `control` reads on the flight-up law); in flight down the predicted time to
        touchdown from the centre of mass's height and velocity (x at the chunk's start, at sim_t[:, 0])."""
        ev = self.events
        since = sim_t - t_event[:, None]
        tau = np.where(
            phase[:, None] == 1,
            np.clip(ev[1] + self.latency[0] + since, ev[1], ev[3]),
            np.clip(ev[2] + self.latency[1] + since, ev[2], ev[3]),
        )
        down = phase == 0
        if down.any():
            nq = self.nq
            yc = x[down, 0] - self.foot_share * x[down, 1]
            vc = x[down, nq] - self.foot_share * x[down, nq + 1]
            fall = (vc + np.sqrt(np.maximum(vc**2 + 2 * self.g * (yc - self.com_td), 0.0))) / self.g
            start = ev[1] - fall
            tau[down] = np.clip(start[:, None] + (sim_t[down] - sim_t[down, :1]), 0.0, ev[1])
        return tau

    def control(self, phase: np.ndarray, tau: np.ndarray, x: np.ndarray, correction: np.ndarray):
        """(ctrl (n x steps), kq (n,), kv (n,)): the affine actuator's ctrl per step and the gains on the motor
        coordinate and rate [T_m per l0, per l0 / time] for its bias (module doc of `BatchLaw`)."""
        n, steps = tau.shape
        nf = 2 * self.nq
        ctrl = np.empty((n, steps))
        kq, kv = np.empty(n), np.empty(n)
        m, mv = self.motor, self.motor + self.nq
        up, down = np.maximum(correction, 0.0), np.maximum(-correction, 0.0)
        past = (phase == 1) & (tau[:, 0] >= self.events[2]) & (x[:, 0] >= self.X[1][-1, 0])
        acting = np.where(past, 2, phase)
        for ph in range(3):
            rows = np.flatnonzero(acting == ph)
            if not len(rows):
                continue
            at_start = _interp_rows(self.tau[ph], self._start_table[ph], tau[rows, 0])
            X0, K0, dX_up, dX_down = (at_start[:, i * nf : (i + 1) * nf] for i in range(4))
            x_ref0 = X0 + up[rows, None] * dX_up + down[rows, None] * dX_down
            held = -np.sum(K0[:, self._others] * (x[rows][:, self._others] - x_ref0[:, self._others]), axis=1)
            along = _interp_rows(self.tau[ph], self._motor_table[ph], tau[rows].ravel()).reshape(len(rows), steps, 9)
            u, d = up[rows, None, None], down[rows, None, None]
            ref = along[..., 0:3] + u * along[..., 3:6] + d * along[..., 6:9]  # T, motor position, motor rate
            ctrl[rows] = ref[..., 0] + K0[:, m, None] * ref[..., 1] + K0[:, mv, None] * ref[..., 2] + held[:, None]
            kq[rows], kv[rows] = K0[:, m], K0[:, mv]
        return ctrl, kq, kv

    def correction_step(self, apex: np.ndarray, correction: np.ndarray, saturated: np.ndarray) -> np.ndarray:
        """The per-hop correction after apexes at heights `apex` [l0]. `saturated` (n, 2): per run, whether its
        last stance sat at the torque limit for more than half its time doing positive work, and braking; c
        does not grow in a direction whose torque sat there (anti-windup): raising (c > 0) adds torque along
        the motor's motion, lowering against it (`_correction`), so only the limit on its own side closes a
        direction. Measured (200 draws of seed 1, dt 1e-3), against the limit on either side closing both:
        on target ballscrew-sea-mech 73.0 -> 76.0 %, knee-sea-therm 86 -> 93 %, knee-sea-mech 36.5 -> 40 %
        (their stances at the limit pushing for 59-94 % of their time, so a high hop could not be lowered),
        every miss left a low hop."""
        rise_up, rise_down = self.rise
        usable_up, usable_down = rise_up * MAX_CORRECTION >= REACH, rise_down * MAX_CORRECTION >= REACH
        if not self.apex_gain or not (usable_up or usable_down):
            return correction
        held = np.where(correction >= 0, correction * rise_up, correction * rise_down)  # apex offset [l0]
        wanted = held - self.apex_gain * CORRECTION_RATE * (apex - self.apex_height)
        with np.errstate(divide="ignore", invalid="ignore"):
            new = np.where(
                wanted >= 0, wanted / rise_up if usable_up else 0.0, wanted / rise_down if usable_down else 0.0
            )
        grows = np.abs(new) > np.abs(correction)
        closed = np.where(new >= 0, saturated[:, 0], saturated[:, 1])
        new = np.where(closed & grows, correction, new)
        return np.clip(new, -MAX_CORRECTION, MAX_CORRECTION)


def _interp_rows(grid: np.ndarray, values: np.ndarray, t: np.ndarray) -> np.ndarray:
    """values (N, d) on a uniform grid, linearly interpolated at t (m,) -> (m, d); held at the ends."""
    idx = np.clip((t - grid[0]) / (grid[1] - grid[0]), 0.0, len(grid) - 1.000001)
    i = idx.astype(int)
    w = (idx - i)[:, None]
    return (1 - w) * values[i] + w * values[i + 1]
