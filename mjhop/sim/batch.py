"""Many MuJoCo hoppers at once under a controller: one optimum's hopper with relative parameter errors per run.

A run is the optimum's hopper with relative errors e on its parameters (value x (1 + e); PARAMETERS: k, zeta,
m1, m2, j_rot, T_f, K (the thermal cost only), contact (the floor's time constant; MuJoCo clamps it to at
least 2 time steps, so only softer has an effect), timestep, apex (initial apex height)), started from its
apex state and driven for H hops open loop, by a baseline of `mjhop.sim.control`, or by the periodic hybrid
LQR of `mjhop.sim.lqr` (MODES). All runs go through one `mujoco.batch` in chunks of `StudyOptions.control_steps`
steps (threads, no Python per simulation per step); between chunks the controller acts and the books are kept: hops
sustained, apex height per hop (interpolated between steps), C_mech, C_therm and C_el per hop, time at the
torque limit. Studies over many such runs, their files and summaries are `mjhop.studies.robustness`.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field, replace

import mujoco
import numpy as np

from mjhop.model.params import HopperParams, ParameterError
from mjhop.sim import control, lqr
from mjhop.sim.mjcf import SimOptions, motor_dof
from mjhop.sim.runstate import TIME, RunState
from mjhop.solution import Solution

PARAMETERS = ("k", "zeta", "m1", "m2", "j_rot", "T_f", "K", "contact", "timestep", "apex")
MODES = ("open-loop", "tracking", "lqr")
"""open-loop: T_m(t) on the clock; tracking: the baselines of `mjhop.sim.control` (SEA: PD with re-indexing,
PEA: feed-forward on the clock with the stance energy pump); lqr: `mjhop.sim.lqr`'s periodic hybrid LQR."""
TIMESTEP_MAX = 0.005  # [time]: the largest step that still resolves a stance
CHUNK_STEPS = 10
"""Steps per batch call by default: the controllers' update period (the LQR's feedback on the states other
than the motor coordinate, the references' re-indexing at an event) is this many time steps, 0.01 time units at
dt 1e-3. Measured (`tools/lqr_sample_rate.py`, 20 nominal hops): at 2 steps the LQR's nominal hop costs the
same within 0.01 on 15 of the 18 optima; frictionless-pea-therm costs less (1.51x the optimiser's against
1.88x), and ballscrew-pea-el and -mech, whose flight clamps hold the leg at rest with T_mmax, cost 1.85x and
2.86x (1.02x and 1.08x at 10 steps): the design model's smoothed friction creeps where MuJoCo's native
friction sticks, and the faster loop fights the difference. The study's LQR numbers are those of this update
period."""


@dataclass(frozen=True)
class StudyOptions:
    mode: str = "tracking"
    hops: int = 20
    timestep: float = 1e-3
    gains: control.TrackingGains = field(default_factory=control.TrackingGains)
    weights: lqr.Weights = field(default_factory=lqr.Weights)  # the LQR's (mode "lqr")
    chunk_runs: int = 250
    threads: int = 0  # 0: one per core
    control_steps: int = CHUNK_STEPS  # time steps per controller update (CHUNK_STEPS)

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ParameterError(f"mode {self.mode!r}: use one of {', '.join(MODES)}")
        if self.hops < 1:
            raise ParameterError(f"hops = {self.hops}: need at least 1")
        if not 0 < self.timestep <= TIMESTEP_MAX:
            raise ParameterError(f"timestep = {self.timestep}: use (0, {TIMESTEP_MAX:g}] time units")
        if self.chunk_runs < 1:
            raise ParameterError(f"chunk_runs = {self.chunk_runs}: need at least 1")
        if self.control_steps < 1:
            raise ParameterError(f"control_steps = {self.control_steps}: need at least 1 time step per update")


@dataclass(frozen=True)
class Runs:
    """Results of n runs (arrays, first axis the run)."""

    errors: np.ndarray  # (n, len(PARAMETERS)) relative errors
    hops: np.ndarray  # (n,) hops sustained
    apex: np.ndarray  # (n, H) apex height per hop [l0], nan after a failure
    costs: np.ndarray  # (n, H, 3) C_mech, C_therm, C_el per hop [m0 g l0]
    saturated: np.ndarray  # (n,) fraction of the simulated time at |T_m| >= T_mmax
    steps: int
    wall_s: float
    apex_state: np.ndarray | None = field(default=None, repr=False)  # (n, H, 2 nq) state at each apex
    first_events: np.ndarray | None = field(default=None, repr=False)  # (n, 2) first touchdown, lift-off
    apex_time: np.ndarray | None = field(default=None, repr=False)  # (n, H) [time]
    apex_controller: np.ndarray | None = field(default=None, repr=False)  # (n, H) per-hop controller state

    @classmethod
    def concat(cls, parts: list[Runs]) -> Runs:
        return cls(
            *(np.concatenate([getattr(p, f) for p in parts]) for f in ("errors", "hops", "apex", "costs", "saturated")),
            sum(p.steps for p in parts),
            sum(p.wall_s for p in parts),
        )


def errors_matrix(rows: list[dict[str, float]]) -> np.ndarray:
    """Relative errors as an (n, len(PARAMETERS)) matrix; unknown names are refused."""
    out = np.zeros((len(rows), len(PARAMETERS)))
    for i, row in enumerate(rows):
        for name, value in row.items():
            if name not in PARAMETERS:
                raise ParameterError(f"unknown parameter {name!r}: use one of {', '.join(PARAMETERS)}")
            if not value > -1.0:
                raise ParameterError(f"{name} error {value}: must be above -1 (the value x (1 + error) > 0)")
            out[i, PARAMETERS.index(name)] = value
    return out


def perturbed_params(params: HopperParams, errors: np.ndarray) -> HopperParams:
    """The hopper one run simulates, as parameters: `errors` one row of relative errors on PARAMETERS applied
    as the batch applies them to MuJoCo's model (`_perturb`), so the optimiser can be run on the same hopper.
    k, m1, m2 and j_rot scale as given; zeta scales the damping b = 2 zeta sqrt(k m2) itself (MuJoCo's tendon
    damping), so zeta is set so that b scales by (1 + e_zeta) at the perturbed k and m2; T_f scales the gear
    friction through the efficiency exponent gamma (eps_max = n_r^gamma, so T_f = n_r T_mmax (1 - eps) / eps
    moves as required; a gearbox without friction stays without). K, contact, timestep and apex are not
    parameters of the hopper's dynamics and must be 0."""
    e = dict(zip(PARAMETERS, np.asarray(errors, dtype=float), strict=True))
    if any(e[name] for name in ("K", "contact", "timestep", "apex")):
        raise ParameterError("perturbed_params: K, contact, timestep and apex errors are not the hopper's; give 0")
    k, m1, m2 = params.k * (1 + e["k"]), params.m1 * (1 + e["m1"]), params.m2 * (1 + e["m2"])
    zeta = params.b * (1 + e["zeta"]) / (2.0 * math.sqrt(k * m2))
    changes = {"k": k, "m1": m1, "m2": m2, "j_rot": params.j_rot * (1 + e["j_rot"]), "zeta": zeta}
    if e["T_f"] and params.T_f > 0:  # no friction (n_r = 1 has eps_max = 1): nothing to scale, as in MuJoCo
        if params.T_c or params.eta0 != 1.0:
            raise ParameterError("perturbed_params: a T_f error needs the paper's friction law (T_c = 0, eta0 = 1)")
        ratio = (1.0 - params.eps_max) / params.eps_max * (1 + e["T_f"])  # (1 - eps') / eps'
        changes["gamma"] = -math.log1p(ratio) / math.log(params.n_r)
    return params.replace(**changes)


# --- the batch simulation ---------------------------------------------------------------------------------
def simulate(
    solution: Solution,
    errors: np.ndarray,
    options: StudyOptions,
    state_offsets: np.ndarray | None = None,
    *,
    clock_offsets: np.ndarray | None = None,
    controller_state: np.ndarray | None = None,
    law: lqr.BatchLaw | None = None,
) -> Runs:
    """Run every row of `errors` (see module doc) in one `mujoco.batch`; `state_offsets` (n, 2 nq), if given,
    are added to each run's initial apex state (flight layout), `clock_offsets` (n,) [time] to where each
    run's clock starts (open loop and the clock-driven baseline), `controller_state` (n,) is each run's
    initial per-hop controller state (the pump's gain, or the LQR's correction). `law`: under the LQR, a
    variant of the study's law (`lqr_law`) to run instead (a piece of it, `stability.one_sided`)."""
    if law is not None and options.mode != "lqr":
        raise ParameterError(f"a law is the LQR's: mode {options.mode!r} takes none")
    if options.mode == "lqr" and law is None:
        law = lqr_law(solution, options)
    return _simulate(solution, errors, options, law, state_offsets, clock_offsets, controller_state)


def lqr_law(solution: Solution, options: StudyOptions) -> lqr.BatchLaw:
    """The LQR's batch law for this simulation: the design (`lqr.design`), the soft contact's detection
    latency at the study's time step (`detection_latency`), and each direction's rise per unit correction as
    this simulation measures it (one-sided differences of one nominal hop at c = +PROBE, 0, -PROBE), so that
    the correction's gain is set on the plant it acts on rather than on the design model. The law depends on
    the optimum, the weights and the time step only, so a process keeps the last few it made (a study
    simulates one optimum in many chunks and calls)."""
    key = (solution.content_sha256(), options.weights, options.timestep, options.control_steps)
    if key not in _LAWS:
        if len(_LAWS) >= LAWS_KEPT:
            _LAWS.pop(next(iter(_LAWS)))
        _LAWS[key] = _new_lqr_law(solution, options)
    return _LAWS[key]


LAWS_KEPT = 8
_LAWS: dict[tuple, lqr.BatchLaw] = {}


def _new_lqr_law(solution: Solution, options: StudyOptions) -> lqr.BatchLaw:
    law = lqr.BatchLaw(
        lqr.design(solution, options.weights), solution, latency=detection_latency(solution, options.timestep)
    )
    one_hop = replace(options, hops=1, threads=1)
    runs = _simulate(
        solution,
        errors_matrix([{}, {}, {}]),
        one_hop,
        law.replaced(apex_gain=0.0),
        None,
        None,
        np.array([PROBE, 0.0, -PROBE]),
    )
    if np.all(runs.hops >= 1):
        up, mid, down = runs.apex[:, 0]
        law = law.replaced(rise=(float((up - mid) / PROBE), float((mid - down) / PROBE)))
    return law


PROBE = 0.05  # the correction's step [-] when a simulation measures its rise


def _simulate(solution, errors, options, law, state_offsets, clock_offsets, controller_state) -> Runs:
    from mujoco import batch

    actuator, params = solution.problem.actuator, solution.params
    gains = options.gains if options.mode == "tracking" else control.OPEN_LOOP
    model = control.batch_model(actuator, params, gains, SimOptions(timestep=options.timestep))
    ref = control.reference(solution)
    n, H = len(errors), options.hops
    threads = options.threads or max(1, len(os.sched_getaffinity(0)))
    b = batch.Batch(model, nsim=n, nthread=min(threads, n))
    col = {name: errors[:, i] for i, name in enumerate(PARAMETERS)}
    _perturb(b, model, col)
    dof = motor_dof(model)
    nq = model.nq
    qpos, qvel = b.bind("qpos"), b.bind("qvel")
    x0 = ref.x0
    qpos[:, :nq], qvel[:, :nq] = x0[:nq], x0[nq:]
    qpos[:, 0] *= 1.0 + col["apex"]
    if state_offsets is not None:
        qpos[:, :nq] += state_offsets[:, :nq]
        qvel[:, :nq] += state_offsets[:, nq:]
    b.forward()
    kp, kd = gains.pd(actuator, params)
    stance_fb = gains.feedback_in_stance(actuator)
    bias = b.expand("actuator_biasprm")
    gear, tmax = params.n, params.T_mmax
    K = params.K * (1.0 + col["K"])
    dt = model.opt.timestep * (1.0 + col["timestep"])
    state = RunState.start(n, H, 2 * nq)
    if clock_offsets is not None:
        state.clock_offset[:] = clock_offsets
    if controller_state is not None:
        state.pump[:] = controller_state
    state.previous[:] = np.concatenate([qpos[:, :nq], qvel[:, :nq], np.zeros((n, 1))], axis=1)
    pump_gain = gains.pump_gain(actuator)

    def pump(apex, c, saturated):
        return c + control.pump_step(ref, apex, pump_gain)

    on_apex = law.correction_step if law is not None else pump
    t0 = time.perf_counter()
    steps, max_time, chunk = 0, 3.0 * H * ref.period, options.control_steps
    control_spec = int(mujoco.mjtState.mjSTATE_CTRL)
    while state.alive.any():
        ids = np.flatnonzero(state.alive)
        sim_t = b.bind("time")[ids][:, None] + dt[ids, None] * np.arange(chunk)[None, :]
        if law is not None:
            x_now = np.hstack([qpos[ids, :nq], qvel[ids, :nq]])
            tau = law.clock(state.phase[ids], sim_t, state.t_event[ids], x_now)
            ctrl, kq, kv = law.control(state.phase[ids], tau, x_now, state.pump[ids])
            bias[ids, 0, 1], bias[ids, 0, 2] = -kq / gear, -kv / gear
            ctrl = ctrl[..., None]
        else:
            tau = state.clock(ids, sim_t, ref.events, options.mode == "open-loop" or not gains.reindexes(actuator))
            rq, rqd, ff = ref.at(tau)
            stance = state.phase[ids] == 1
            on = np.ones(len(ids)) if stance_fb else (~stance).astype(float)
            bias[ids, 0, 1], bias[ids, 0, 2] = -kp * on, -kd * on + state.pump[ids] * stance
            ctrl = control.composite_ctrl(rq, rqd, ff, gear, kp * on[:, None], kd * on[:, None])[..., None]
        rec = b.rollout(
            chunk,
            control=ctrl,
            control_spec=control_spec,
            record=("qpos", "qvel", "actuator_force", TIME),
            ids=ids,
        )
        steps += len(ids) * chunk
        state.advance(ids, rec, dof, gear, tmax, K[ids], dt[ids], ref, on_apex)
        state.stop_failed(ids, rec, b.warning[ids], max_time, ref.period)
    wall = time.perf_counter() - t0
    return Runs(
        errors,
        state.hops,
        state.apex,
        state.costs,
        state.sat_time / np.maximum(state.sim_time, 1e-12),
        steps,
        wall,
        state.apex_state,
        state.first_events,
        state.apex_time,
        state.apex_controller,
    )


def detection_latency(solution: Solution, timestep: float) -> tuple[float, float]:
    """How late this simulation detects touchdown and lift-off (the foot crossing the floor) against the
    optimiser's events [time], measured on one nominal open-loop hop at `timestep`. The soft contact lets
    the foot sink under load, so lift-off is seen a few ms after the ground force has vanished; an
    event-indexed controller subtracts the latency so its reference stays on the hop's own timing."""
    nominal = StudyOptions(mode="open-loop", hops=1, timestep=timestep, threads=1)
    runs = simulate(solution, errors_matrix([{}]), nominal)
    if runs.hops[0] < 1:
        return 0.0, 0.0
    events = solution.phase_bounds()
    return float(runs.first_events[0, 0] - events[1]), float(runs.first_events[0, 1] - events[2])


def _perturb(b, model: mujoco.MjModel, col: dict[str, np.ndarray]) -> None:
    scale = {name: 1.0 + col[name] for name in col}
    if np.any(col["k"]):
        b.expand("tendon_stiffness")[:, 0] = model.tendon_stiffness[0] * scale["k"]
    if np.any(col["zeta"]):
        b.expand("tendon_damping")[:, 0] = model.tendon_damping[0] * scale["zeta"]
    if np.any(col["m1"]) or np.any(col["m2"]):
        mass = b.expand("body_mass")
        mass[:, model.body("body").id] = model.body_mass[model.body("body").id] * scale["m1"]
        mass[:, model.body("foot").id] = model.body_mass[model.body("foot").id] * scale["m2"]
    dof = motor_dof(model)
    if np.any(col["j_rot"]):
        b.expand("dof_armature")[:, dof] = model.dof_armature[dof] * scale["j_rot"]
    if np.any(col["T_f"]):
        b.expand("dof_frictionloss")[:, dof] = model.dof_frictionloss[dof] * scale["T_f"]
    if np.any(col["contact"]):
        solref = b.expand("geom_solref")
        solref[:, :, 0] = model.geom_solref[None, :, 0] * scale["contact"][:, None]
    if np.any(col["timestep"]):
        b.expand("opt.timestep")[:] = model.opt.timestep * scale["timestep"]
        sol = b.expand("dof_solref")  # the friction constraint's time constant follows the step (2 dt)
        sol[:, :, 0] = model.dof_solref[None, :, 0] * scale["timestep"][:, None]
    b.set_const()
