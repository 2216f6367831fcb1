"""Tracking control of an optimum for many MuJoCo simulations at once (`mujoco.batch`, no Python per sim).

The law, per simulation, on the motor-side coordinate q (l for PEA, u for SEA), in motor units:

    T_m = T_ff(tau) + kp (n q_ref(tau) - n q) + kd (n qd_ref(tau) - n qd) + [stance] c_h n qd,  clamped to +-T_mmax

The feedback runs inside MuJoCo: the actuator is `general` with an affine bias (gain 1, bias -kp L - kd V,
L = n q and V = n qd its length and velocity) and force range +-T_mmax, so the ctrl is the composite
T_ff + kp L_ref + kd V_ref, set per step from numpy, and the implicit integrator treats the gains as stiffness
and damping. With kp = kd = 0 the same model is the open-loop replay on the clock.

Re-indexing: the reference clock tau restarts at each event of the simulation itself, at the optimum's time
of that event (touchdown: t_td, lift-off: t_lo), and waits at a phase's end if the simulated phase lasts
longer; so timing errors do not accumulate. After an apex, flight down is indexed backwards from the
touchdown predicted by a ballistic fall from the simulated apex height, so the leg reaches its touchdown
configuration when the foot reaches the ground even after a low or high hop.

Apex correction: in stance the motor adds the velocity feedback c_h omega_m (power c_h omega_m^2: an energy
pump for c_h > 0, a brake for c_h < 0); after each apex, c_h moves by the amount that would put back
`apex_gain` x the apex's potential-energy error over a nominal stance,
c_h -= apex_gain (m0 g (y_apex - y*)) / int_stance omega_ref^2 dt (integral action on the hop's energy).
Scaling the feed-forward instead was measured to fail: it scales the negative-work parts too and saturates
where T_ff is already at T_mmax.

Gains come from a closed-loop bandwidth omega_c and damping ratio on the motor-side inertia J (j_o for SEA,
j_o + m2 for PEA): kp = J omega_c^2 / n^2, kd = 2 zeta J omega_c / n^2. A PEA's leg carries the body in
stance, where tracking l would need the whole body's force and saturates the motor (measured: 24-90 % of the
time at the limit, hopping lost); so by default the PEA's feedback is off in stance (feed-forward only) and
on in flight, switched per simulation through the batch's per-simulation actuator bias.

Measured (nominal model and every single-parameter error of +-10 %, dt 1e-3, `tools/nominal_tracking.py`):
for SEA the PD at 10 rad/time with re-indexing holds every apex within 1 % and the per-hop cost within 1.07x
and keeps every +-10 % error hopping. For PEA, motor-side feedback (PD in flight at 5-25 rad/time,
re-indexing) made hopping worse than the feed-forward on the clock; the stance energy pump at apex_gain 1 is
the one measured help: over the 9 PEA optima the +-10 % errors that stop hopping within 20 hops fell from 31
to 8 of 180, and the two oscillation optima that drifted under the plain feed-forward (frictionless-pea-therm
18.9 %, ballscrew-pea-therm lost at hop 71) hold every apex of 100 hops within 0.01 %. apex_gain 0.5 was
erratic (ballscrew-pea-mech ran away to a 50 % apex error), so the default is 1 for PEA and 0 for SEA (its
re-indexed PD already holds the apex). So the defaults are: SEA bandwidth 10 with re-indexing and no pump;
PEA bandwidth 0 on the clock with the pump at apex_gain 1.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from mjhop.model.params import HopperParams, ParameterError
from mjhop.sim import mjcf
from mjhop.solution import Solution


@dataclass(frozen=True)
class TrackingGains:
    """bandwidth [rad / time] and damping ratio of the motor-side PD; apex_gain [-] of the hop-to-hop push."""

    bandwidth: float | None = None  # None: 10 for SEA, 0 for PEA (measured; see module doc)
    damping_ratio: float = 1.0
    apex_gain: float | None = None  # None: 1 for PEA, 0 for SEA (measured; see module doc)
    stance_feedback: bool | None = None  # None: on for SEA (light motor side), off for PEA (see module doc)
    reindex: bool | None = None  # re-index the reference at events; None: for SEA only (see module doc)

    def pump_gain(self, actuator: str) -> float:
        return (1.0 if actuator == "pea" else 0.0) if self.apex_gain is None else self.apex_gain

    def reindexes(self, actuator: str) -> bool:
        return actuator == "sea" if self.reindex is None else self.reindex

    def feedback_in_stance(self, actuator: str) -> bool:
        return actuator == "sea" if self.stance_feedback is None else self.stance_feedback

    def __post_init__(self) -> None:
        if (self.bandwidth or 0.0) < 0 or self.damping_ratio < 0 or (self.apex_gain or 0.0) < 0:
            raise ParameterError(f"TrackingGains {self}: gains must be >= 0")

    def pd(self, actuator: str, params: HopperParams) -> tuple[float, float]:
        """(kp, kd) in actuator units: T_m per rad and per rad/time of motor angle."""
        inertia = params.j_o + (params.m2 if actuator == "pea" else 0.0)
        n2 = params.n**2
        w = self.bandwidth if self.bandwidth is not None else (10.0 if actuator == "sea" else 0.0)
        return inertia * w**2 / n2, 2 * self.damping_ratio * inertia * w / n2


OPEN_LOOP = TrackingGains(bandwidth=0.0, damping_ratio=0.0, apex_gain=0.0)


@dataclass(frozen=True)
class TrackingReference:
    """An optimum as a tracking reference on a uniform grid of its own clock tau in [0, period]."""

    tau: np.ndarray
    q: np.ndarray  # motor-side coordinate [l0]
    qd: np.ndarray  # its rate [l0 / time]
    ff: np.ndarray  # T_m [m0 g l0 / rad]
    events: np.ndarray  # optimum's [0, t_touchdown, t_liftoff, period]
    apex_height: float
    x0: np.ndarray  # apex state, flight layout
    stance_speed2: float  # int over the nominal stance of omega_m^2 dt [rad^2 / time]
    total_mass: float
    touchdown_height: float  # body height y at the optimum's touchdown [l0]

    @property
    def period(self) -> float:
        return float(self.events[-1])

    def at(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, qd, ff) at clock values tau (any shape), by linear interpolation on the grid."""
        idx = np.clip(tau / self.tau[1], 0.0, len(self.tau) - 1.000001)
        i = idx.astype(int)
        w = idx - i
        return tuple((1 - w) * a[i] + w * a[i + 1] for a in (self.q, self.qd, self.ff))


def reference(solution: Solution, samples: int = 4001) -> TrackingReference:
    u = solution.unified()
    t, x = u["t"], u["x"]
    nq = x.shape[1] // 2
    col = 1 if solution.problem.actuator == "pea" else 2
    tau = np.linspace(0.0, solution.period, samples)
    keep = np.concatenate([[True], np.diff(t) > 0])  # the touchdown time appears twice; keep the first
    q = np.interp(tau, t[keep], x[keep, col])
    qd = np.interp(tau, t[keep], x[keep, nq + col])
    events = solution.phase_bounds()
    stance = (tau >= events[1]) & (tau <= events[2])
    speed2 = float(np.sum((solution.params.n * qd[stance]) ** 2) * (tau[1] - tau[0]))
    params = solution.problem.params
    first = solution.trajectory.phases[0].x
    return TrackingReference(
        tau,
        q,
        qd,
        solution.torque(tau),
        events,
        params.apex_height,
        first[0],
        speed2,
        params.m1 + params.m2,
        float(first[-1, 0]),
    )


def batch_model(actuator: str, params: HopperParams, gains: TrackingGains, sim: mjcf.SimOptions) -> mujoco.MjModel:
    """The hopper with native gear friction and the affine PD+FF motor of the module doc."""
    spec = mjcf.build_spec(actuator, params, sim, friction="native")
    motor = spec.actuator("motor")
    kp, kd = gains.pd(actuator, params)
    motor.biastype = mujoco.mjtBias.mjBIAS_AFFINE
    motor.gainprm[0] = 1.0
    motor.biasprm[:3] = [0.0, -kp, -kd]
    motor.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
    motor.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
    motor.forcerange = [-params.T_mmax, params.T_mmax]
    return spec.compile()


def composite_ctrl(ref_q, ref_qd, ff, gear, kp, kd):  # kp, kd broadcast against the references
    """The ctrl that makes the affine actuator apply ff + kp (L_ref - L) + kd (V_ref - V)."""
    return ff + kp * gear * ref_q + kd * gear * ref_qd


def pump_step(ref: TrackingReference, apex: np.ndarray, apex_gain: float, g: float = 1.0) -> np.ndarray:
    """Change of the stance velocity gain c_h after apexes at heights `apex` (see module doc)."""
    return -apex_gain * ref.total_mass * g * (apex - ref.apex_height) / max(ref.stance_speed2, 1e-12)
