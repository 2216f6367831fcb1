"""Hybrid dynamics of the 1-D PEA and SEA hoppers (MODEL.md section 2-3), as CasADi expressions.

Frames: y is the main body height above the ground [l0], l the leg length [l0] (foot at y - l), u the
SEA motor-side spring end [l0] (u = 0 and l = l0: unloaded spring). Velocities are time derivatives in
normalised time. States:

    PEA flight (y, l, yd, ld)              PEA stance (y, yd)        (l = y, ld = yd)
    SEA flight (y, l, u, yd, ld, ud)       SEA stance (y, u, yd, ud)

The control is the motor torque T_m [m0 g l0 / rad]. All parameters enter through one vector `p`
laid out as `PARAM_NAMES` (see `param_vector`), so one CasADi function serves every parameter set:
the optimiser makes k and n_r decision variables, the numeric code passes a HopperParams.

`HybridModel(actuator)` exposes CasADi Functions (numpy in, numpy out via `.numeric`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache, cached_property

import casadi as ca
import numpy as np

from mjhop.model.params import (
    ACTUATORS,
    HopperParams,
    check_choice,
    damping,
    friction_torque,
    overall_ratio,
    reflected_inertia,
)

PARAM_NAMES = (
    "k",
    "n_r",
    "n_l",
    "friction",
    "m1",
    "m2",
    "zeta",
    "K",
    "j_rot",
    "T_mmax",
    "gamma",
    "eta0",
    "T_c",
    "g",
    "l0",
    "alpha",
)
"""Layout of the parameter vector p. alpha is the sharpness of the smoothed sign of the motor speed."""

PAPER_ALPHA = 100.0
PAPER_SIGMA = 0.001


def param_vector(params: HopperParams, alpha: float = PAPER_ALPHA) -> np.ndarray:
    """The numeric parameter vector p of `params` (layout `PARAM_NAMES`)."""
    values = {
        "k": params.k,
        "n_r": params.n_r,
        "n_l": params.transmission.n_l,
        "friction": float(params.transmission.friction),
        "alpha": alpha,
    }
    return np.array([values[n] if n in values else getattr(params, n) for n in PARAM_NAMES], dtype=float)


@dataclass(frozen=True)
class P:
    """Named view of a parameter vector (floats or CasADi symbols), with the derived quantities."""

    k: object
    n_r: object
    n_l: object
    friction: object
    m1: object
    m2: object
    zeta: object
    K: object
    j_rot: object
    T_mmax: object
    gamma: object
    eta0: object
    T_c: object
    g: object
    l0: object
    alpha: object

    @classmethod
    def of(cls, p) -> P:
        return cls(*[p[i] for i in range(len(PARAM_NAMES))])

    @property
    def n(self):
        return overall_ratio(self.n_r, self.n_l)

    @property
    def j_o(self):
        return reflected_inertia(self.n_r, self.n_l, self.j_rot)

    @property
    def b(self):
        return damping(self.k, self.m2, self.zeta)

    @property
    def T_f(self):
        return friction_torque(self.n_r, self.T_mmax, self.gamma, self.friction, self.eta0, self.T_c)


def smooth_sign(w, alpha):
    """Paper's sign(w) ~ 2 / (1 + exp(-alpha w)) - 1, written as tanh(alpha w / 2) (no overflow)."""
    return ca.tanh(alpha * w / 2.0)


def smooth_max0(x, sigma):
    """Paper's max(x, 0) ~ sigma log(1 + exp(x / sigma)), in the overflow-free form."""
    return ca.fmax(x, 0) + sigma * ca.log1p(ca.exp(-ca.fabs(x) / sigma))


def output_force(T_m, omega_m, q: P):
    """Linear output force of the transmission T_o = n_l (n_r T_m - s(omega_m) T_f) [m0 g]."""
    return q.n_l * (q.n_r * T_m - smooth_sign(omega_m, q.alpha) * q.T_f)


@dataclass(frozen=True)
class Layout:
    """Index layout of one actuator's flight and stance states."""

    flight: tuple[str, ...]
    stance: tuple[str, ...]

    def fi(self, name: str) -> int:
        return self.flight.index(name)

    def si(self, name: str) -> int:
        return self.stance.index(name)

    @property
    def nq(self) -> int:
        """Generalised coordinates in flight (the flight state is those positions, then their velocities)."""
        return len(self.flight) // 2


LAYOUTS = {
    "pea": Layout(flight=("y", "l", "yd", "ld"), stance=("y", "yd")),
    "sea": Layout(flight=("y", "l", "u", "yd", "ld", "ud"), stance=("y", "u", "yd", "ud")),
}


class HybridModel:
    """Symbolic hybrid model of one actuator. All Functions take (x, T_m, p) unless stated.

    Functions (CasADi, SX-expanded):
      flight_rhs, stance_rhs : state derivative [state / time]
      grf                     : stance ground reaction force lambda [m0 g]
      omega_flight, omega_stance : motor speed [rad / time]
      power_flight, power_stance : dict of instantaneous powers (see `powers`), output as a vector
      mass_matrix(p)          : flight mass matrix M of q (PEA (y, l); SEA (y, l, u))
      touchdown(x_flight, p)  : stance state just after the inelastic impact, and the energy lost
      liftoff(x_stance)       : flight state at lift-off (l = y, ld = yd)
      foot_height(x_flight), foot_velocity(x_flight)
    """

    POWER_NAMES = ("motor", "thermal", "damping", "friction")

    def __init__(self, actuator: str):
        self.actuator = check_choice("actuator", actuator, ACTUATORS)
        self.layout = LAYOUTS[actuator]
        self.nx_flight = len(self.layout.flight)
        self.nx_stance = len(self.layout.stance)
        self._p = ca.SX.sym("p", len(PARAM_NAMES))
        self._T = ca.SX.sym("T_m")

    # --- the equations --------------------------------------------------------------------------
    def _flight(self, x, T_m, q: P):
        """Generalised coordinates, velocities, mass matrix, forces and motor speed in flight."""
        if self.actuator == "pea":
            _, l, yd, ld = (x[i] for i in range(4))
            qd = ca.vertcat(yd, ld)
            M = ca.blockcat([[q.m1 + q.m2, -q.m2], [-q.m2, q.m2 + q.j_o]])
            omega = q.n * ld
            F = q.k * (q.l0 - l) - q.b * ld + output_force(T_m, omega, q)
            gen = ca.vertcat(-(q.m1 + q.m2) * q.g, F + q.m2 * q.g)
            rel_vel = ld
        else:
            _, l, u, yd, ld, ud = (x[i] for i in range(6))
            qd = ca.vertcat(yd, ld, ud)
            M = ca.blockcat([[q.m1 + q.m2, -q.m2, 0], [-q.m2, q.m2, 0], [0, 0, q.j_o]])
            omega = q.n * ud
            F = q.k * (u + q.l0 - l) + q.b * (ud - ld)
            gen = ca.vertcat(-(q.m1 + q.m2) * q.g, F + q.m2 * q.g, output_force(T_m, omega, q) - F)
            rel_vel = ud - ld
        return qd, M, gen, omega, rel_vel

    def _stance(self, x, T_m, q: P):
        """Stance: foot fixed, l = y. Returns (xdot, lambda, omega, rel_vel)."""
        if self.actuator == "pea":
            y, yd = x[0], x[1]
            omega = q.n * yd
            F = q.k * (q.l0 - y) - q.b * yd + output_force(T_m, omega, q)
            ydd = (F - q.m1 * q.g) / (q.m1 + q.j_o)
            xdot = ca.vertcat(yd, ydd)
            rel_vel = yd
        else:
            y, u, yd, ud = (x[i] for i in range(4))
            omega = q.n * ud
            F = q.k * (u + q.l0 - y) + q.b * (ud - yd)
            ydd = F / q.m1 - q.g
            udd = (output_force(T_m, omega, q) - F) / q.j_o
            xdot = ca.vertcat(yd, ud, ydd, udd)
            rel_vel = ud - yd
        lam = q.m1 * ydd + (q.m1 + q.m2) * q.g
        return xdot, lam, omega, rel_vel

    def _powers(self, T_m, omega, rel_vel, q: P):
        """Motor mechanical power T_m omega_m, thermal T_m^2/K, damping b v^2, friction loss."""
        friction = q.n_l * q.T_f * smooth_sign(omega, q.alpha) * omega / q.n
        return ca.vertcat(T_m * omega, T_m**2 / q.K, q.b * rel_vel**2, friction)

    # --- CasADi functions -----------------------------------------------------------------------
    def _fn(self, name, nx, builder, out_names):
        x = ca.SX.sym("x", nx)
        outs = builder(x, self._T, P.of(self._p))
        return ca.Function(name, [x, self._T, self._p], list(outs), ["x", "T_m", "p"], list(out_names))

    @cached_property
    def flight_rhs(self) -> ca.Function:
        def build(x, T, q):
            qd, M, gen, *_ = self._flight(x, T, q)
            return (ca.vertcat(qd, ca.solve(M, gen)),)

        return self._fn("flight_rhs", self.nx_flight, build, ["xdot"])

    @cached_property
    def stance_rhs(self) -> ca.Function:
        return self._fn("stance_rhs", self.nx_stance, lambda x, T, q: (self._stance(x, T, q)[0],), ["xdot"])

    @cached_property
    def grf(self) -> ca.Function:
        return self._fn("grf", self.nx_stance, lambda x, T, q: (self._stance(x, T, q)[1],), ["lambda"])

    @cached_property
    def omega_flight(self) -> ca.Function:
        return self._fn("omega_flight", self.nx_flight, lambda x, T, q: (self._flight(x, T, q)[3],), ["omega"])

    @cached_property
    def omega_stance(self) -> ca.Function:
        return self._fn("omega_stance", self.nx_stance, lambda x, T, q: (self._stance(x, T, q)[2],), ["omega"])

    @cached_property
    def power_flight(self) -> ca.Function:
        def build(x, T, q):
            _, _, _, omega, rel = self._flight(x, T, q)
            return (self._powers(T, omega, rel, q),)

        return self._fn("power_flight", self.nx_flight, build, ["powers"])

    @cached_property
    def power_stance(self) -> ca.Function:
        def build(x, T, q):
            _, _, omega, rel = self._stance(x, T, q)
            return (self._powers(T, omega, rel, q),)

        return self._fn("power_stance", self.nx_stance, build, ["powers"])

    @cached_property
    def mass_matrix(self) -> ca.Function:
        x = ca.SX.sym("x", self.nx_flight)
        M = self._flight(x, 0, P.of(self._p))[1]
        return ca.Function("mass_matrix", [self._p], [M], ["p"], ["M"])

    @cached_property
    def touchdown(self) -> ca.Function:
        """Inelastic impact along J = d(y - l)/dq: qd+ = qd- - M^-1 J^T (J M^-1 J^T)^-1 J qd-."""
        x = ca.SX.sym("x", self.nx_flight)
        q = P.of(self._p)
        qd, M, *_ = self._flight(x, 0, q)
        J = ca.DM([[1, -1] + [0] * (qd.numel() - 2)])
        Minv_JT = ca.solve(M, J.T)
        v_foot = J @ qd
        qd_plus = qd - Minv_JT * (v_foot / (J @ Minv_JT))
        loss = 0.5 * qd.T @ M @ qd - 0.5 * qd_plus.T @ M @ qd_plus
        if self.actuator == "pea":
            x_stance = ca.vertcat(x[0], qd_plus[0])
        else:
            x_stance = ca.vertcat(x[0], x[2], qd_plus[0], qd_plus[2])
        return ca.Function("touchdown", [x, self._p], [x_stance, loss], ["x", "p"], ["x_stance", "loss"])

    @cached_property
    def liftoff(self) -> ca.Function:
        x = ca.SX.sym("x", self.nx_stance)
        if self.actuator == "pea":
            xf = ca.vertcat(x[0], x[0], x[1], x[1])
        else:
            xf = ca.vertcat(x[0], x[0], x[1], x[2], x[2], x[3])
        return ca.Function("liftoff", [x], [xf], ["x"], ["x_flight"])

    @cached_property
    def foot_height(self) -> ca.Function:
        x = ca.SX.sym("x", self.nx_flight)
        return ca.Function("foot_height", [x], [x[0] - x[1]], ["x"], ["h"])

    @cached_property
    def foot_velocity(self) -> ca.Function:
        x = ca.SX.sym("x", self.nx_flight)
        nq = self.nx_flight // 2
        return ca.Function("foot_velocity", [x], [x[nq] - x[nq + 1]], ["x"], ["v"])

    @cached_property
    def energy_flight(self) -> ca.Function:
        """Kinetic + gravitational + spring energy in flight [m0 g l0] (ground at height 0)."""
        x = ca.SX.sym("x", self.nx_flight)
        q = P.of(self._p)
        qd, M, *_ = self._flight(x, 0, q)
        y, l = x[0], x[1]
        spring = self._spring_stretch_flight(x, q)
        E = 0.5 * qd.T @ M @ qd + q.g * (q.m1 * y + q.m2 * (y - l)) + 0.5 * q.k * spring**2
        return ca.Function("energy_flight", [x, self._p], [E], ["x", "p"], ["E"])

    @cached_property
    def energy_stance(self) -> ca.Function:
        return ca.Function(
            "energy_stance",
            [xs := ca.SX.sym("x", self.nx_stance), self._p],
            [self.energy_flight(self.liftoff(xs), self._p)],
            ["x", "p"],
            ["E"],
        )

    def _spring_stretch_flight(self, x, q: P):
        return (q.l0 - x[1]) if self.actuator == "pea" else (x[2] + q.l0 - x[1])

    # --- numeric convenience ----------------------------------------------------------------------
    @staticmethod
    def numeric(fn: ca.Function, *args) -> np.ndarray | tuple[np.ndarray, ...]:
        """Call a CasADi Function on numpy arrays; returns numpy arrays (squeezed)."""
        out = fn(*args)
        if isinstance(out, tuple | list):
            return tuple(np.asarray(o, dtype=float).squeeze() for o in out)
        return np.asarray(out, dtype=float).squeeze()


class Evaluator:
    """A CasADi Function of dense inputs and one dense output, called through its buffer: about 1 us a call,
    where the Python call spends about 80 us converting numpy to DM and back (half of a re-integration's time
    through the Python call: 9.3 s against 4.8 s for knee SEA C_therm). Returns a fresh array (the integrator
    keeps what it gets)."""

    def __init__(self, fn: ca.Function):
        if fn.n_out() != 1 or not fn.sparsity_out(0).is_dense():
            raise ValueError(f"Evaluator: {fn.name()} needs one dense output")
        self._args = [np.zeros(fn.nnz_in(i)) for i in range(fn.n_in())]
        self._res = np.zeros(fn.nnz_out(0))
        self._shape = fn.size_out(0)
        self._buffer, self._eval = fn.buffer()
        for i, arg in enumerate(self._args):
            self._buffer.set_arg(i, memoryview(arg))
        self._buffer.set_res(0, memoryview(self._res))

    def __call__(self, *args) -> np.ndarray:
        for slot, value in zip(self._args, args, strict=True):
            slot[:] = value
        self._eval()
        return self._res.reshape(self._shape, order="F").copy()


@cache
def linearisation(actuator: str) -> dict[str, ca.Function]:
    """CasADi functions of the hybrid model and their Jacobians, by name: "flight" and "stance" (x, T_m, p ->
    f, df/dx, df/dT_m), "touchdown" (x, p -> x_stance, its Jacobian), "grf" (x, T_m, p -> ground force and its
    Jacobians), "liftoff" (x -> x_flight, its Jacobian); for the variational equations and the LQR."""
    m = HybridModel(actuator)
    p = ca.SX.sym("p", m.flight_rhs.size1_in(2))
    T = ca.SX.sym("T")
    out = {}
    for phase, nx, rhs in (("flight", m.nx_flight, m.flight_rhs), ("stance", m.nx_stance, m.stance_rhs)):
        x = ca.SX.sym("x", nx)
        f = rhs(x, T, p)
        out[phase] = ca.Function(phase, [x, T, p], [f, ca.jacobian(f, x), ca.jacobian(f, T)])
    xf = ca.SX.sym("x", m.nx_flight)
    x_stance = m.touchdown(xf, p)[0]
    out["touchdown"] = ca.Function("touchdown", [xf, p], [x_stance, ca.jacobian(x_stance, xf)])
    xs = ca.SX.sym("x", m.nx_stance)
    lam = m.grf(xs, T, p)
    out["grf"] = ca.Function("grf", [xs, T, p], [lam, ca.jacobian(lam, xs), ca.jacobian(lam, T)])
    x_lift = m.liftoff(xs)
    out["liftoff"] = ca.Function("liftoff", [xs], [x_lift, ca.jacobian(x_lift, xs)])
    return out


def dense(*values) -> list[np.ndarray]:
    """CasADi values as float numpy arrays."""
    return [np.asarray(ca.DM(v)).astype(float) for v in values]
