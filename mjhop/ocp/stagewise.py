"""The collocation NLP of `collocation.Transcription` recast stage-wise, for FATROP's Riccati-based solver.

FATROP (Vanroye et al. 2023) solves an optimal control problem whose decision vector is x_0, u_0, x_1, u_1,
..., x_N and whose constraints are, per stage, the gap-closing dynamics x_{k+1} - F_k(x_k, u_k) = 0 followed by
that stage's own constraints on (x_k, u_k) only; its KKT systems are then solved by a Riccati recursion of
cost linear in N instead of a general sparse factorisation. The hop's NLP is not of that form as written:
the design (log k, log n_r), the three phase durations and the periodicity couple every interval. Here, per
mesh interval k of the whole hop (N = N_1 + N_2 + N_3 of them):

    x_k = [s_k, U_k, G, Z]     s_k the state at the interval's mesh start (its phase's layout), U_k T_m /
                               T_mmax there, G = (log k, log n_r, T_1, T_2, T_3) and Z the apex state, both
                               carried with identity dynamics
    u_k = [X_k1 .. X_kd, U_k+1]  the states at the interval's Radau points, T_m / T_mmax at its end
    F_k = [R(X_kd), U_k+1, G, Z]  R the identity within a phase, the touchdown map at the end of flight down,
                               the lift-off map at the end of stance

and x_N = [s_N, U_N, G, Z] closes with s_N = Z (periodicity). Stage 0 holds the apex start (y = apex, yd = 0,
Z = s_0). The constraints, the cost and the box bounds are those of the Transcription, variable for variable:
`from_transcription` and `to_transcription` map one vector to the other (every stage-wise variable is one of
the Transcription's; a Transcription's node shared by two intervals appears twice, once as the first
interval's last Radau state and once as the next interval's start), so starts, bounds and results go
through the Transcription's own packing.
"""

from __future__ import annotations

from functools import cached_property

import casadi as ca
import numpy as np

from mjhop.model.dynamics import PARAM_NAMES, P
from mjhop.ocp.collocation import IDX_K, IDX_NR, Constraints, Transcription, cost_integrals, nlp_symbols

GLOBALS = 5  # log k, log n_r, T_1, T_2, T_3


class Stagewise:
    """The stage-wise form of one Transcription (module doc): its NLP, its FATROP structure (N, nx, nu, ng)
    and the maps between the two decision vectors."""

    def __init__(self, tc: Transcription):
        self.tc = tc
        self.d = tc.grid.degree
        self.N = int(sum(tc.N))
        self.phase_of = np.repeat([0, 1, 2], tc.N)  # the phase of each interval
        self.nx_f = tc.nx[0]
        self.index = self._index()
        self.nw = len(self.index)
        self.scale = tc.scale[self.index]

    # --- layout ------------------------------------------------------------------------------------------------
    def _phase(self, k: int) -> int:
        """The phase of stage k (the last stage, x_N, ends flight up)."""
        return int(self.phase_of[k]) if k < self.N else 2

    def _stage_x(self, k: int) -> int:
        return self.tc.nx[self._phase(k)] + 1 + GLOBALS + self.nx_f

    def _stage_u(self, k: int) -> int:
        return self.d * self.tc.nx[self.phase_of[k]] + 1 if k < self.N else 0

    @cached_property
    def nx(self) -> list[int]:
        return [self._stage_x(k) for k in range(self.N + 1)]

    @cached_property
    def nu(self) -> list[int]:
        return [self._stage_u(k) for k in range(self.N + 1)]

    def _index(self) -> np.ndarray:
        """For each stage-wise variable, its index in the Transcription's decision vector."""
        tc, d = self.tc, self.d
        s = tc.slices
        glob = [s[0].start, s[0].start + 1, s[1].start, s[1].start + 1, s[1].start + 2]
        apex = [s[2].start + j for j in range(tc.nx[0])]
        starts = np.concatenate([[0], np.cumsum(tc.N)])
        out: list[int] = []

        def column(ph: int, c: int) -> list[int]:
            return [s[2 + ph].start + c * tc.nx[ph] + j for j in range(tc.nx[ph])]

        for k in range(self.N + 1):
            ph = self._phase(k)
            i = k - starts[ph]
            out += [*column(ph, i * d), s[5].start + k, *glob, *apex]
            if k < self.N:
                for j in range(1, d + 1):
                    out += column(ph, i * d + j)
                out.append(s[5].start + k + 1)
        return np.array(out)

    def from_transcription(self, x: np.ndarray) -> np.ndarray:
        """The stage-wise vector (or bounds) of a Transcription's NLP variables."""
        return np.asarray(x, dtype=float)[self.index]

    def to_transcription(self, xs: np.ndarray) -> np.ndarray:
        """The Transcription's NLP variables of a stage-wise vector (a shared node takes the next interval's
        start, which equals the previous interval's last Radau state wherever the dynamics are closed)."""
        out = np.zeros(self.tc.nw)
        out[self.index] = np.asarray(xs, dtype=float).ravel()
        return out

    # --- the NLP -----------------------------------------------------------------------------------------------
    @cached_property
    def nlp(self) -> dict:
        """{'nlp': CasADi NLP dict (same parameters as the Transcription's), 'lbg', 'ubg', 'ng': per stage}."""
        tc, d, m = self.tc, self.d, self.tc.model
        npm = len(PARAM_NAMES)
        x, w, par, sigma, weights, apex, omega_max = nlp_symbols(self.nw, self.scale)
        offsets = np.concatenate([[0], np.cumsum([a + b for a, b in zip(self.nx, self.nu, strict=True)])])
        ends = np.cumsum(tc.N)
        rows, ng, costs = Constraints(), [], ca.SX.zeros(3)
        nq = m.nx_flight // 2
        C, B = ca.DM(tc.C[:, 1:]), ca.DM(tc.B[1:])
        a_w, b_w = ca.DM(1.0 - tc.tau[1:]).T, ca.DM(tc.tau[1:]).T
        stage_rows = []
        fractions = np.concatenate([tc.grid.fractions(ph) for ph in range(3)])
        for k in range(self.N + 1):
            ph = self._phase(k)
            nxp = tc.nx[ph]
            v = w[offsets[k] : offsets[k + 1]]
            s_k, U_k = v[:nxp], v[nxp]
            G = v[nxp + 1 : nxp + 1 + GLOBALS]
            Z = v[nxp + 1 + GLOBALS : nxp + 1 + GLOBALS + self.nx_f]
            p = ca.vertcat(*[par[i] for i in range(npm)])
            p[IDX_K], p[IDX_NR] = ca.exp(G[0]), ca.exp(G[1])
            own = Constraints()
            if k == 0:
                own.add(s_k[0] - apex, 0.0, 0.0)
                own.add(s_k[nq], 0.0, 0.0)
                own.add(s_k - Z, 0.0, 0.0)
            if k == self.N:
                own.add(s_k - Z, 0.0, 0.0)
                stage_rows.append((None, own))
                continue
            u = v[self._stage_x(k) :]
            Xc = ca.reshape(u[: d * nxp], nxp, d)
            U_next = u[d * nxp]
            tmax = P.of(p).T_mmax
            Uc = (U_k * a_w + U_next * b_w) * tmax
            h = G[2 + ph] / tc.N[ph] if tc.grid.widths is None else G[2 + ph] * fractions[k]
            f = tc.phase_rhs(ph).map(d)(Xc, Uc, p)
            own.add(ca.horzcat(s_k, Xc) @ C - h * f, 0.0, 0.0)
            own.add(tc.phase_omega(ph).map(d)(Xc, Uc, p) / omega_max, -1.0, 1.0)
            if ph == 1:
                own.add(m.grf.map(d)(Xc, Uc, p), 0.0, np.inf)
            else:
                own.add(Xc[0, :] - Xc[1, :], 0.0, np.inf)
            end = Xc[:, -1]
            if k == ends[0] - 1:
                own.add(m.foot_height(end), 0.0, 0.0)
                landed = m.touchdown(end, p)[0]
            elif k == ends[1] - 1:
                own.add(m.grf(end, U_next * tmax, p), 0.0, 0.0)
                landed = m.liftoff(end)
            else:
                landed = end
            powers = tc.phase_power(ph).map(d)(Xc, Uc, p)
            costs += cost_integrals(powers, sigma, B * h)
            nxt = slice(offsets[k + 1], offsets[k + 1] + self.nx[k + 1])
            gap = x[nxt] - ca.vertcat(landed, U_next, G, Z) / ca.DM(self.scale[nxt])  # FATROP: unit x_k+1
            stage_rows.append((gap, own))
        for gap, own in stage_rows:
            if gap is not None:
                rows.add(gap, 0.0, 0.0)
            rows.extend(own)
            ng.append(own.size)
        return {
            "nlp": {"x": x, "p": par, "f": ca.dot(weights, costs), "g": rows.expr()},
            "lbg": rows.lower(),
            "ubg": rows.upper(),
            "ng": ng,
        }

    def fatrop_options(self) -> dict:
        """nlpsol options giving FATROP this NLP's stage structure."""
        return {"structure_detection": "manual", "N": self.N, "nx": self.nx, "nu": self.nu, "ng": self.nlp["ng"]}


def fatrop_solver(sw: Stagewise, *, tol: float, max_iter: int) -> ca.Function:
    """FATROP on the stage-wise NLP, set for a start near an optimum as IPOPT's "near" calls are
    (`solver.ipopt_solver`): initial barrier 1e-4, bounds pushed in by 1e-6 only. Why: from a converged
    optimum of a coarser grid at its default barrier (0.1) FATROP leaves the basin (frictionless PEA C_mech on
    24/20/24: 0.13672 against IPOPT's 0.13643, which FATROP reaches with these settings)."""
    options = {
        "print_level": 0,
        "tol": tol,
        "max_iter": max_iter,
        "mu_init": 1e-4,
        "bound_push": 1e-6,
        "bound_frac": 1e-6,
    }
    return ca.nlpsol(
        f"hop_{sw.tc.actuator}_fatrop",
        "fatrop",
        sw.nlp["nlp"],
        {**sw.fatrop_options(), "fatrop": options, "print_time": False},
    )
