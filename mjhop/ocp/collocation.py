"""Three-phase Radau direct collocation of one apex-to-apex hop (flight down, stance, flight up).

Decision vector w, in this order:

    log k, log n_r                     design, log-scaled
    T_1, T_2, T_3                      phase durations [sqrt(l0/g)]
    X_1 (nx_f x (N_1 d + 1)), X_2 (nx_s x (N_2 d + 1)), X_3 (nx_f x (N_3 d + 1))
                                       states at each phase's mesh start and its Radau points,
                                       column-major (time runs along columns)
    U (N_1 + N_2 + N_3 + 1)            T_m / T_mmax at the mesh nodes, shared at phase boundaries:
                                       T_m is piecewise linear in time over the whole hop

The NLP's variables are w scaled by `Transcription.scale` (w = scale * x): the SEA motor-side velocity
ud enters as MOTOR_VELOCITY_SCALE * ud (see there). `pack`, `unpack_numeric` and `bounds` work in the
scaled variables; the expressions inside `nlp` in w.

NLP parameters (`nlp_parameters`): the model parameter vector p (its k and n_r entries are ignored:
the decision variables replace them), sigma (smooth max), the cost weights (w_mech, w_therm, w_el),
the apex height [l0] and the motor speed limit omega_mmax [rad / time].
Because the transmission, smoothing and cost choice are all parameters, one solver per (actuator,
grid) serves every problem and every continuation stage.

Constraints: collocation defects; apex start (y = apex, yd = 0); touchdown (foot height 0) with the
inelastic impact map; lift-off (ground force 0); full-state periodicity; in flight the foot stays above
the ground; in stance the ground force stays >= 0; |omega_m| <= omega_mmax everywhere; box bounds
on l, u, T_m, k, n_r.
"""

from __future__ import annotations

from functools import cached_property

import casadi as ca
import numpy as np

from mjhop.model.costs import EnergyBooks, integrand
from mjhop.model.dynamics import PARAM_NAMES, HybridModel, P, param_vector, smooth_max0
from mjhop.model.params import Bounds, HopperParams
from mjhop.model.trajectory import Grid, Origin, PhaseArrays, Trajectory

COST_WEIGHTS = {"mech": (1.0, 0.0, 0.0), "therm": (0.0, 1.0, 0.0), "el": (0.0, 0.0, 1.0)}
DURATION_BOUNDS = (0.02, 4.0)
VELOCITY_BOUND = 30.0
MOTOR_VELOCITY_SCALE = {"sea": ("ud", 100.0)}
"""The NLP variable of the SEA's motor-side velocity is 100 ud. Why: the gear friction's sign
tanh(alpha n ud / 2) has a curvature of order (alpha n / 2)^2 ~ 1e8 in ud (alpha 100, n ~ 300), which
makes IPOPT regularise its Hessian by 1e6-1e12 where the motor sticks; in 100 ud that curvature is 1e4
times smaller. Measured on knee SEA C_mech from the knee SEA C_el optimum at the paper's smoothing on
48/40/48, k and n held at that design: unscaled, the CPU limit after 2165 iterations (60 s); scaled,
converged in 386 iterations (10 s); with k and n free, scaled: 490 iterations (14 s). The PEA's motor
speed is n ld, with ld the leg's velocity too: left unscaled."""
IDX_K, IDX_NR = PARAM_NAMES.index("k"), PARAM_NAMES.index("n_r")


DEFAULT_GRID = Grid()


class Transcription:
    """The collocation NLP of one actuator on one grid (see module docstring for the layout)."""

    def __init__(self, actuator: str, grid: Grid = DEFAULT_GRID):
        self.model = HybridModel(actuator)
        self.actuator = actuator
        self.grid = grid
        self.nx = (self.model.nx_flight, self.model.nx_stance, self.model.nx_flight)
        self.N = grid.intervals
        tau = np.asarray(ca.collocation_points(grid.degree, "radau"))
        self.tau = np.concatenate([[0.0], tau])
        self.C, self.B = _radau_matrices(self.tau)
        self._offsets()
        self.scale = self._scale()

    # --- layout -----------------------------------------------------------------------------------
    def _offsets(self) -> None:
        d = self.grid.degree
        self.ncols = tuple(n * d + 1 for n in self.N)
        sizes = [2, 3] + [nx * nc for nx, nc in zip(self.nx, self.ncols, strict=True)] + [sum(self.N) + 1]
        self.slices = []
        start = 0
        for s in sizes:
            self.slices.append(slice(start, start + s))
            start += s
        self.nw = start

    def _scale(self) -> np.ndarray:
        """w = scale * x: 1 / MOTOR_VELOCITY_SCALE on the scaled state's entries, 1 elsewhere."""
        scale = np.ones(self.nw)
        if self.actuator not in MOTOR_VELOCITY_SCALE:
            return scale
        name, factor = MOTOR_VELOCITY_SCALE[self.actuator]
        layouts = (self.model.layout.flight, self.model.layout.stance, self.model.layout.flight)
        for ph in range(3):
            sl = self.slices[2 + ph]
            rows = np.arange(sl.start, sl.stop).reshape(self.ncols[ph], self.nx[ph])
            scale[rows[:, layouts[ph].index(name)]] = 1.0 / factor
        return scale

    def phase_tau(self, phase: int) -> np.ndarray:
        """Normalised times [0, 1] of a phase's state columns."""
        N = self.N[phase]
        if self.grid.widths is None:  # the uniform mesh's own arithmetic (see _collocation_points)
            return np.concatenate([[0.0], ((np.arange(N)[:, None] + self.tau[None, 1:]) / N).ravel()])
        nodes, width = self.grid.nodes(phase), self.grid.fractions(phase)
        tau = np.concatenate([[0.0], (nodes[:-1, None] + width[:, None] * self.tau[None, 1:]).ravel()])
        tau[-1] = 1.0
        return tau

    def control_tau(self, phase: int) -> np.ndarray:
        if self.grid.widths is None:
            return np.linspace(0.0, 1.0, self.N[phase] + 1)
        return self.grid.nodes(phase)

    def unpack(self, w):
        """Split a decision vector (numpy or CasADi) into (log_k, log_nr, durations, [X1, X2, X3], U)."""
        s = self.slices
        X = [ca.reshape(w[s[2 + i]], self.nx[i], self.ncols[i]) for i in range(3)]
        return w[s[0]][0], w[s[0]][1], w[s[1]], X, w[s[5]]

    # --- NLP construction -----------------------------------------------------------------------
    @cached_property
    def nlp(self) -> dict:
        """{'nlp': CasADi NLP dict, 'lbg', 'ubg'} of this transcription."""
        npm = len(PARAM_NAMES)
        x, w, par, sigma, weights, apex, omega_max = nlp_symbols(self.nw, self.scale)
        log_k, log_nr, T, X, U = self.unpack(w)
        p = ca.vertcat(*[par[i] for i in range(npm)])
        p[IDX_K], p[IDX_NR] = ca.exp(log_k), ca.exp(log_nr)
        T_m = U * P.of(p).T_mmax
        m = self.model
        cons = Constraints()

        costs = ca.SX.zeros(3)
        for ph in range(3):
            Xc, Uc, h = self._collocation_points(ph, X[ph], T_m, T[ph])
            n_pts = Xc.shape[1]
            f = self.phase_rhs(ph).map(n_pts)(Xc, Uc, p)
            cons.add(self._defects(ph, X[ph], f, h), 0.0, 0.0)
            omega = self.phase_omega(ph).map(n_pts)(Xc, Uc, p)
            cons.add(omega / omega_max, -1.0, 1.0)
            if ph == 1:
                cons.add(m.grf.map(n_pts)(Xc, Uc, p), 0.0, np.inf)
            else:
                cons.add(Xc[0, :] - Xc[1, :], 0.0, np.inf)  # foot above ground
            powers = self.phase_power(ph).map(n_pts)(Xc, Uc, p)
            costs += cost_integrals(powers, sigma, self._quadrature_weights(ph) * h)

        X1, X2, X3 = X
        nq = m.nx_flight // 2
        cons.add(X1[0, 0] - apex, 0.0, 0.0)
        cons.add(X1[nq, 0], 0.0, 0.0)
        cons.add(m.foot_height(X1[:, -1]), 0.0, 0.0)
        cons.add(X2[:, 0] - m.touchdown(X1[:, -1], p)[0], 0.0, 0.0)
        cons.add(m.grf(X2[:, -1], T_m[self.N[0] + self.N[1]], p), 0.0, 0.0)
        cons.add(X3[:, 0] - m.liftoff(X2[:, -1]), 0.0, 0.0)
        cons.add(X3[:, -1] - X1[:, 0], 0.0, 0.0)

        self.cost_function = ca.Function("costs", [x, par], [costs], ["x", "par"], ["costs"])
        self.constraint_function = ca.Function("g", [x, par], [cons.expr()], ["x", "par"], ["g"])
        return {
            "nlp": {"x": x, "p": par, "f": ca.dot(weights, costs), "g": cons.expr()},
            "lbg": cons.lower(),
            "ubg": cons.upper(),
        }

    def phase_rhs(self, ph: int) -> ca.Function:
        """The dynamics f(x, T_m, p) of phase ph (0, 2: flight; 1: stance)."""
        return self.model.stance_rhs if ph == 1 else self.model.flight_rhs

    def phase_omega(self, ph: int) -> ca.Function:
        """The motor speed of phase ph's state."""
        return self.model.omega_stance if ph == 1 else self.model.omega_flight

    def phase_power(self, ph: int) -> ca.Function:
        """The power rows (motor, thermal, damping, friction) of phase ph."""
        return self.model.power_stance if ph == 1 else self.model.power_flight

    def _control_nodes(self, ph: int) -> slice:
        start = sum(self.N[:ph])
        return slice(start, start + self.N[ph] + 1)

    def _collocation_points(self, ph, Xp, T_m, duration):
        """States (nx x N d) and piecewise-linear controls (1 x N d) at the Radau points; the uniform mesh's
        step h = duration / N (one expression for the defects and the costs: IPOPT's path depends on how
        the NLP's expressions are built, so the uniform mesh keeps them as its optima were found with)."""
        Un = T_m[self._control_nodes(ph)]
        a, b = 1.0 - self.tau[1:], self.tau[1:]
        Uc = ca.vec(ca.DM(a) @ Un[:-1].T + ca.DM(b) @ Un[1:].T).T
        return Xp[:, 1:], Uc, duration / self.N[ph]

    def _relative_widths(self, ph: int) -> np.ndarray:
        """Each interval's width over the uniform mesh's, duration / N (all 1 on a uniform mesh)."""
        return self.grid.fractions(ph) * self.N[ph]

    def _defects(self, ph, Xp, f, h):
        """sum_r C[r, j] X_{i, r} - h_i f_{i, j} for every interval i and Radau point j, h_i = h x the
        interval's relative width (h: the uniform mesh's step, duration / N)."""
        d = self.grid.degree
        uniform = self.grid.widths is None
        out = []
        for i, rel in enumerate(self._relative_widths(ph)):
            block = Xp[:, i * d : i * d + d + 1]
            step = h if uniform else h * rel
            out.append(block @ ca.DM(self.C[:, 1:]) - step * f[:, i * d : (i + 1) * d])
        return ca.horzcat(*out)

    def _quadrature_weights(self, ph: int) -> ca.DM:
        """Quadrature weights of the phase's Radau points per uniform step h (see `_defects`)."""
        weights = np.tile(self.B[1:], self.N[ph])
        if self.grid.widths is not None:
            weights = weights * np.repeat(self._relative_widths(ph), self.grid.degree)
        return ca.DM(weights)

    # --- numeric bounds and packing -------------------------------------------------------------
    def bounds(self, params: HopperParams, *, fix_k: float | None = None, fix_nr: float | None = None):
        """Box bounds (lbx, ubx) on the NLP variables x = w / scale from the parameter object's bounds (and
        optional fixed k, n_r)."""
        bd = params.bounds
        lb, ub = np.full(self.nw, -np.inf), np.full(self.nw, np.inf)
        s = self.slices
        lb[s[0]] = np.log([bd.k[0], bd.n_r[0]])
        ub[s[0]] = np.log([bd.k[1], bd.n_r[1]])
        for i, value in ((0, fix_k), (1, fix_nr)):
            if value is not None:
                lb[s[0].start + i] = ub[s[0].start + i] = np.log(value)
        lb[s[1]], ub[s[1]] = DURATION_BOUNDS
        for ph in range(3):
            names = self.model.layout.stance if ph == 1 else self.model.layout.flight
            lo, hi = _state_bounds(names, bd, params.apex_height)
            lb[s[2 + ph]] = np.tile(lo, self.ncols[ph])
            ub[s[2 + ph]] = np.tile(hi, self.ncols[ph])
        lb[s[5]], ub[s[5]] = -1.0, 1.0
        return lb / self.scale, ub / self.scale

    def parameters(self, params: HopperParams, cost_fn: str, *, sigma: float, alpha: float) -> np.ndarray:
        """The NLP parameter vector for one problem and smoothing stage."""
        return np.concatenate(
            [param_vector(params, alpha), [sigma], COST_WEIGHTS[cost_fn], [params.apex_height, params.omega_mmax]]
        )

    def pack(self, traj: Trajectory, T_mmax: float, *, clip_control: bool = True) -> np.ndarray:
        """NLP variables x = w / scale from a trajectory (states interpolated onto this grid's points;
        T_m / T_mmax clipped into [-1, 1] unless clip_control is False)."""
        w = np.zeros(self.nw)
        s = self.slices
        w[s[0]] = np.log([traj.k, traj.n_r])
        w[s[1]] = traj.durations
        for ph in range(3):
            src = traj.phases[ph]
            tau = self.phase_tau(ph)
            x = np.column_stack([np.interp(tau, src.tau, src.x[:, j]) for j in range(src.x.shape[1])])
            w[s[2 + ph]] = x.ravel()  # rows are time: column-major (nx x ncols) layout
        u = np.interp(self.control_times(traj.durations), traj.control_t, traj.control_T) / T_mmax
        w[s[5]] = np.clip(u, -1, 1) if clip_control else u
        return w / self.scale

    def control_times(self, durations) -> np.ndarray:
        """Times [from apex] of the N_1 + N_2 + N_3 + 1 control nodes."""
        starts = np.concatenate([[0.0], np.cumsum(durations)])
        parts = [starts[ph] + durations[ph] * self.control_tau(ph)[:-1] for ph in range(3)]
        return np.concatenate([*parts, [starts[3]]])

    def unpack_numeric(
        self, x: np.ndarray, T_mmax: float, origin: Origin | None = None, bounds: Bounds | None = None
    ) -> Trajectory:
        """Trajectory from the NLP variables x (see `pack`); k and n_r are clipped into `bounds`, which
        IPOPT may overstep by its bound tolerance (1e-8)."""
        s = self.slices
        w = np.asarray(x, dtype=float) * self.scale
        k, n_r = np.exp(w[s[0]])
        if bounds is not None:
            k, n_r = np.clip(k, *bounds.k), np.clip(n_r, *bounds.n_r)
        durations = tuple(float(v) for v in w[s[1]])
        phases = tuple(
            PhaseArrays(self.phase_tau(ph), np.asarray(w[s[2 + ph]]).reshape(self.ncols[ph], self.nx[ph]))
            for ph in range(3)
        )
        return Trajectory(
            float(k),
            float(n_r),
            durations,
            phases,
            self.control_times(durations),
            np.asarray(w[s[5]]) * T_mmax,
            origin or Origin(),
        )

    def violation(
        self,
        traj: Trajectory,
        params: HopperParams,
        *,
        alpha: float,
        fix_k: float | None = None,
        fix_nr: float | None = None,
    ) -> float:
        """The largest violation of any constraint or box bound of this NLP at `traj` (on this grid), at
        the friction sharpness `alpha`. The constraints do not depend on the cost function or on sigma, so
        one trajectory is feasible (or not) for all three cost functions alike. Mixed units (state defects,
        normalised speeds, forces [m0 g]); 0 where feasible."""
        nlp = self.nlp
        x = self.pack(traj, params.T_mmax, clip_control=False)
        g = np.asarray(self.constraint_function(x, self.parameters(params, "el", sigma=1.0, alpha=alpha))).ravel()
        lbx, ubx = self.bounds(params, fix_k=fix_k, fix_nr=fix_nr)
        gaps = [nlp["lbg"] - g, g - nlp["ubg"], (lbx - x) * self.scale, (x - ubx) * self.scale]  # bounds in w
        return float(max(0.0, *(np.max(v) for v in gaps)))

    # --- evaluation on the collocation points ---------------------------------------------------
    def quadrature(self, traj: Trajectory) -> list[dict[str, np.ndarray]]:
        """Per phase: states x (m x nx), T_m (m,), time t (m,) at the Radau points, quadrature weights.

        `traj` must lie on this grid (a solution of this transcription).
        """
        out, start = [], 0.0
        for ph in range(3):
            arr, dur = traj.phases[ph], traj.durations[ph]
            if arr.x.shape[0] != self.ncols[ph]:
                raise ValueError("trajectory is not on this transcription's grid")
            t = start + dur * arr.tau[1:]
            T_m = np.interp(t, traj.control_t, traj.control_T)
            weights = np.asarray(self._quadrature_weights(ph)).ravel() * dur / self.N[ph]
            out.append({"x": arr.x[1:], "T_m": T_m, "t": t, "weights": weights})
            start += dur
        return out

    def evaluate(self, traj: Trajectory, params: HopperParams, *, alpha: float, sigma: float):
        """(smoothed costs, exact costs, EnergyBooks) of a trajectory on this grid; costs as {name: value}."""
        pv = param_vector(params.with_design(traj.k, traj.n_r), alpha)
        sums = dict.fromkeys(("pos", "neg", "thermal", "damping", "friction"), 0.0)
        smoothed = dict.fromkeys(("mech", "therm", "el"), 0.0)
        exact = dict(smoothed)
        for ph, q in enumerate(self.quadrature(traj)):
            n = len(q["t"])
            pw = np.asarray(self.phase_power(ph).map(n)(q["x"].T, q["T_m"][None, :], pv))
            mech, therm = pw[0], pw[1]
            w = q["weights"]
            sums["pos"] += w @ np.maximum(mech, 0)
            sums["neg"] += w @ np.minimum(mech, 0)
            sums["thermal"] += w @ therm
            sums["damping"] += w @ pw[2]
            sums["friction"] += w @ pw[3]
            for name in smoothed:
                smoothed[name] += w @ integrand(name, mech, therm, smoothed=True, sigma=sigma)
                exact[name] += w @ integrand(name, mech, therm, smoothed=False)
        impact = float(self.model.touchdown(traj.phases[0].x[-1], pv)[1])
        books = EnergyBooks.from_integrals(
            positive_work=sums["pos"],
            negative_work=sums["neg"],
            thermal=sums["thermal"],
            damping=sums["damping"],
            friction=sums["friction"],
            impact=impact,
        )
        return smoothed, exact, books


N_EXTRA = 6  # sigma, three cost weights, apex height, omega_mmax


def nlp_symbols(nw: int, scale: np.ndarray) -> tuple:
    """(x, w, par, sigma, cost weights, apex height, omega_mmax): the NLP's variables x, the decision vector
    w = scale * x, the parameter vector par and its entries after the model parameters (module doc)."""
    npm = len(PARAM_NAMES)
    x = ca.SX.sym("x", nw)
    w = x * ca.DM(scale)
    par = ca.SX.sym("par", npm + N_EXTRA)
    return x, w, par, par[npm], par[npm + 1 : npm + 4], par[npm + 4], par[npm + 5]


class Constraints:
    """Accumulates constraint expressions with their bounds, in the order added."""

    def __init__(self) -> None:
        self._g, self._lo, self._hi = [], [], []

    @property
    def size(self) -> int:
        return int(sum(len(lo) for lo in self._lo))

    def extend(self, other: Constraints) -> None:
        self._g += other._g
        self._lo += other._lo
        self._hi += other._hi

    def add(self, expr, lo, hi) -> None:
        expr = ca.vec(expr)
        self._g.append(expr)
        self._lo.append(np.full(expr.shape[0], lo, dtype=float))
        self._hi.append(np.full(expr.shape[0], hi, dtype=float))

    def expr(self):
        return ca.vertcat(*self._g)

    def lower(self) -> np.ndarray:
        return np.concatenate(self._lo)

    def upper(self) -> np.ndarray:
        return np.concatenate(self._hi)


def cost_integrals(powers, sigma, weights):
    """(C_mech, C_therm, C_el) smoothed quadratures of the power rows (motor, thermal, ...)."""
    mech, therm = powers[0, :], powers[1, :]
    return ca.vertcat(
        ca.mtimes(smooth_max0(mech, sigma), weights),
        ca.mtimes(therm, weights),
        ca.mtimes(smooth_max0(mech + therm, sigma), weights),
    )


def _state_bounds(names, bd, apex_height):
    """Bounds per state. In stance the body height is the leg length, so y takes l's bounds."""
    stance = "l" not in names
    table = {
        "y": bd.l if stance else (0.0, apex_height + 1.0),
        "l": bd.l,
        "u": bd.u,
    }
    pairs = [table.get(n, (-VELOCITY_BOUND, VELOCITY_BOUND)) for n in names]
    return np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs])


def lagrange_polynomials(nodes: np.ndarray) -> list[np.poly1d]:
    """The Lagrange basis of `nodes`: L_r(nodes[s]) = 1 where r = s, else 0."""
    out = []
    for r in range(len(nodes)):
        coeff = np.poly1d([1.0])
        for s in range(len(nodes)):
            if s != r:
                coeff *= np.poly1d([1.0, -nodes[s]]) / (nodes[r] - nodes[s])
        out.append(coeff)
    return out


def _radau_matrices(tau: np.ndarray):
    """Lagrange-basis derivative matrix C[r, j] = dL_r/dtau(tau_j) and quadrature weights B[r]."""
    d = len(tau) - 1
    C = np.zeros((d + 1, d + 1))
    B = np.zeros(d + 1)
    for r, coeff in enumerate(lagrange_polynomials(tau)):
        deriv = np.polyder(coeff)
        C[r, :] = deriv(tau)
        B[r] = np.polyint(coeff)(1.0)
    return C, B
