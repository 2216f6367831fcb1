"""Initial guesses for the hop optimiser, one per strategy the paper describes.

Each guess is a kinematic hop (body ballistic in flight, a half sine in stance) whose leg motion
embodies a strategy; the torque T_m follows from the model's inverse dynamics (the acceleration is
affine in T_m), clipped to the torque limit. Guesses need not be feasible: IPOPT repairs them. The
strategies:

- "passive": leg at a fixed length in flight, spring-mass stance (foot lands at body speed).
- "clamp": leg held near its maximum length in flight and retracted just before touchdown so the
  foot lands with zero velocity (paper: clamping).
- "oscillate": the flying leg swings at its natural frequency sqrt(k/(m2+j_o)), timed so the foot
  velocity is zero at touchdown (paper: PEA C_therm oscillation).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mjhop.model.dynamics import HybridModel, param_vector
from mjhop.model.params import HopperParams
from mjhop.model.trajectory import Origin, PhaseArrays, Step, Trajectory

STRATEGIES = ("passive", "clamp", "oscillate")
_SAMPLES = 241
_MAX_COMPRESSION = 0.4  # [l0] stance compression of the guess, inside the leg-length bounds


@dataclass(frozen=True)
class GuessSpec:
    """What to build: a strategy, a design (k [m0 g/l0], n_r) and the touchdown leg length [l0]."""

    strategy: str
    k: float
    n_r: float
    l_touchdown: float = 1.0

    @property
    def label(self) -> str:
        return f"{self.strategy}(k={self.k:.3g}, n_r={self.n_r:.3g}, l_td={self.l_touchdown:.3g})"


def build(actuator: str, params: HopperParams, spec: GuessSpec) -> Trajectory:
    """The guess trajectory for one actuator and parameter set."""
    if spec.strategy not in STRATEGIES:
        raise ValueError(f"unknown strategy {spec.strategy!r}: use one of {', '.join(STRATEGIES)}")
    p = params.with_design(spec.k, spec.n_r)
    if spec.strategy == "clamp" and actuator == "pea":
        p = p.with_design(_clamp_stiffness(p, spec.l_touchdown), spec.n_r)
    t1, y, yd, l, ld = _flight_down(p, spec, actuator)
    ys, yds, t2 = _stance(p, spec.l_touchdown, yd[-1], actuator)
    model = HybridModel(actuator)
    down = _flight_states(actuator, p, y, l, yd, ld)
    up = _flight_states(actuator, p, y[::-1], l[::-1], -yd[::-1], -ld[::-1])
    stance = _stance_states(actuator, p, ys, yds)
    tau = np.linspace(0.0, 1.0, _SAMPLES)
    phases = (PhaseArrays(tau, down), PhaseArrays(tau, stance), PhaseArrays(tau, up))
    durations = (t1, t2, t1)
    control_t, control_T = _inverse_dynamics(model, p, phases, durations)
    return Trajectory(p.k, p.n_r, durations, phases, control_t, control_T, Origin(Step.GUESS, spec.label))


def _flight_down(p: HopperParams, spec: GuessSpec, actuator: str):
    """Body and leg over the fall from apex to touchdown: (duration, y, yd, l, ld) samples."""
    l_td = spec.l_touchdown
    t1 = np.sqrt(2.0 * (p.apex_height - l_td) / p.g)
    t = np.linspace(0.0, t1, _SAMPLES)
    y = p.apex_height - 0.5 * p.g * t**2
    yd = -p.g * t
    if spec.strategy == "passive":
        l, ld = np.full_like(t, l_td), np.zeros_like(t)
    elif spec.strategy == "clamp":
        l, ld = _clamp_leg(p, t, y, yd, l_td, actuator)
    else:
        w_f = np.sqrt(p.k / (p.m2 + (p.j_o if actuator == "pea" else 0.0)))
        amp = min(abs(yd[-1]) / w_f, 0.14)
        l = l_td + amp * np.sin(w_f * (t - t1)) * np.sign(yd[-1])
        ld = amp * w_f * np.cos(w_f * (t - t1)) * np.sign(yd[-1])
    lo, hi = p.bounds.l
    return t1, y, yd, np.clip(l, lo, hi), ld


def _clamp_hold(p: HopperParams) -> float:
    return min(p.bounds.l[1] - 0.01, p.apex_height - 0.02)


def _clamp_stiffness(p: HopperParams, l_td: float) -> float:
    """PEA stiffness whose free leg swing from the hold length lands the foot at rest (k = w^2 (m2 + j_o))."""
    v_td = np.sqrt(2.0 * p.g * (p.apex_height - l_td))
    w = v_td / (_clamp_hold(p) - l_td)
    return float(np.clip(w**2 * (p.m2 + p.j_o), *p.bounds.k))


def _clamp_leg(p: HopperParams, t, y, yd, l_td: float, actuator: str):
    """Leg held at (nearly) full length, released a quarter leg period before touchdown.

    The release swing l = l_td + (l_hold - l_td) cos(w (t - t_release)) ends at touchdown with the leg
    retracting at the body's speed, so the foot lands at rest: w = |v_td| / (l_hold - l_td).
    For SEA the foot only follows the body, so its guess retracts smoothly over the whole fall.
    """
    l_hold = _clamp_hold(p)
    if actuator == "sea":
        s = t / t[-1]
        h0 = p.apex_height - l_hold
        h = h0 * (1 - s) ** 2 * (1 + 2 * s)
        hd = -6.0 * h0 * s * (1 - s) / t[-1]
        return y - h, yd - hd
    w = abs(yd[-1]) / (l_hold - l_td)
    t_release = max(t[-1] - np.pi / (2 * w), 0.0)
    phase = np.clip(w * (t - t_release), 0.0, np.pi / 2)
    l = l_td + (l_hold - l_td) * np.cos(phase)
    ld = -(l_hold - l_td) * w * np.sin(phase) * (t >= t_release)
    return l, ld


def _stance(p: HopperParams, l_td: float, v_td: float, actuator: str):
    """Half-sine compression at a natural frequency clipped to keep the guess inside the bounds."""
    mass = p.m1 + (p.j_o if actuator == "pea" else 0.0)
    w_min = abs(v_td) / min(_MAX_COMPRESSION, l_td - p.bounds.l[0] - 0.02)
    w = float(np.clip(np.sqrt(p.k / mass), w_min, 40.0))
    t2 = np.pi / w
    t = np.linspace(0.0, t2, _SAMPLES)
    amp = abs(v_td) / w
    return l_td - amp * np.sin(w * t), -amp * w * np.cos(w * t), t2


def _spring_side(p: HopperParams, l: np.ndarray) -> np.ndarray:
    """SEA motor-side position that leaves the spring unloaded, within the u bounds."""
    return np.clip(l - p.l0, *p.bounds.u)


def _flight_states(actuator, p, y, l, yd, ld):
    if actuator == "pea":
        return np.column_stack([y, l, yd, ld])
    u = _spring_side(p, l)
    return np.column_stack([y, l, u, yd, ld, np.zeros_like(u)])  # the guess holds u still


def _stance_states(actuator, p, y, yd):
    if actuator == "pea":
        return np.column_stack([y, yd])
    zeros = np.zeros_like(y)
    return np.column_stack([y, zeros, yd, zeros])


def _inverse_dynamics(model: HybridModel, p: HopperParams, phases, durations):
    """T_m(t) that best reproduces each sample's acceleration (least squares, clipped to T_mmax)."""
    pv = param_vector(p)
    ts, Ts = [], []
    start = 0.0
    for ph, (arr, dur) in enumerate(zip(phases, durations, strict=True)):
        rhs = model.stance_rhs if ph == 1 else model.flight_rhs
        x = arr.x
        t = start + arr.tau * dur
        nq = x.shape[1] // 2
        acc = np.gradient(x[:, nq:], t, axis=0)
        a0 = np.asarray(rhs.map(len(t))(x.T, np.zeros((1, len(t))), pv))[nq:].T
        a1 = np.asarray(rhs.map(len(t))(x.T, np.ones((1, len(t))), pv))[nq:].T - a0
        T = np.sum(a1 * (acc - a0), axis=1) / np.maximum(np.sum(a1 * a1, axis=1), 1e-30)
        ts.append(t)
        Ts.append(np.clip(T, -p.T_mmax, p.T_mmax))
        start += dur
    return np.concatenate(ts), np.concatenate(Ts)


def default_specs(actuator: str, transmission_n_l: float, count: int = 8) -> list[GuessSpec]:
    """`count` distinct cold starts over strategies and designs (overall ratio n = n_r n_l).

    Designs cover soft and stiff springs and low and high ratios; every strategy the actuator can
    use appears among the first three. A PEA clamp start gets the stiffness that times its release
    (k = w^2 (m2 + j_o)), so its design is that of the paper's clamping hops.
    """
    strategies = ["clamp", "passive", "oscillate"] if actuator == "pea" else ["clamp", "passive"]
    designs = [(25.0, 100.0), (150.0, 700.0), (10.0, 300.0), (40.0, 40.0), (80.0, 250.0), (20.0, 800.0)]
    specs: list[GuessSpec] = []
    i = 0
    while len(specs) < count:
        k, n = designs[i % len(designs)]
        strat = strategies[(i + i // len(designs)) % len(strategies)]
        n_r = max(1.0, n / transmission_n_l)
        specs.append(GuessSpec(strat, k, n_r, 1.0 if (i // 2) % 2 == 0 else 0.95))
        i += 1
    return specs
