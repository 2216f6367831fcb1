"""Many MuJoCo hoppers at once under a controller: one optimum's hopper with relative parameter errors per run.

A run is the optimum's hopper with relative errors e on its parameters (value x (1 + e); PARAMETERS: k, zeta,
m1, m2, j_rot, T_f, K (the thermal cost only), contact (the floor's time constant; MuJoCo clamps it to at
least 2 time steps, so only softer has an effect), timestep, apex (initial apex height)), started from its
apex state and driven for H hops open loop, by a baseline of `mjhop.sim.control`, or by the periodic hybrid
LQR of `mjhop.sim.lqr` (MODES). All runs go through one `mujoco.batch` in chunks of CHUNK_STEPS steps (threads,
no Python per simulation per step); between chunks the controller acts and the books are kept: hops
sustained, apex height per hop (interpolated between steps), C_mech, C_therm and C_el per hop, time at the
torque limit. Studies over many such runs, their files and summaries are `mjhop.studies.robustness`.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field, replace

import mujoco
import numpy as np

from mjhop.model.params import ParameterError
from mjhop.sim import control, lqr
from mjhop.sim.mjcf import SimOptions, motor_dof
from mjhop.solution import Solution

PARAMETERS = ("k", "zeta", "m1", "m2", "j_rot", "T_f", "K", "contact", "timestep", "apex")
FALL_HEIGHT = 0.3  # [l0]: a body this low has fallen
TIME = mujoco.mjtState.mjSTATE_TIME
MODES = ("open-loop", "tracking", "lqr")
"""open-loop: T_m(t) on the clock; tracking: the baselines of `mjhop.sim.control` (SEA: PD with re-indexing,
PEA: feed-forward on the clock with the stance energy pump); lqr: `mjhop.sim.lqr`'s periodic hybrid LQR."""
TIMESTEP_MAX = 0.005  # [time]: the largest step that still resolves a stance
CHUNK_STEPS = 10  # substeps per batch call; events re-index the reference at this resolution at worst


@dataclass(frozen=True)
class StudyOptions:
    mode: str = "tracking"
    hops: int = 20
    timestep: float = 1e-3
    gains: control.TrackingGains = field(default_factory=control.TrackingGains)
    weights: lqr.Weights = field(default_factory=lqr.Weights)  # the LQR's (mode "lqr")
    chunk_runs: int = 250
    threads: int = 0  # 0: one per core

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ParameterError(f"mode {self.mode!r}: use one of {', '.join(MODES)}")
        if self.hops < 1:
            raise ParameterError(f"hops = {self.hops}: need at least 1")
        if not 0 < self.timestep <= TIMESTEP_MAX:
            raise ParameterError(f"timestep = {self.timestep}: use (0, {TIMESTEP_MAX:g}] time units")
        if self.chunk_runs < 1:
            raise ParameterError(f"chunk_runs = {self.chunk_runs}: need at least 1")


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


# --- the batch simulation ---------------------------------------------------------------------------------
def simulate(
    solution: Solution,
    errors: np.ndarray,
    options: StudyOptions,
    state_offsets: np.ndarray | None = None,
    *,
    clock_offsets: np.ndarray | None = None,
    controller_state: np.ndarray | None = None,
) -> Runs:
    """Run every row of `errors` (see module doc) in one `mujoco.batch`; `state_offsets` (n, 2 nq), if given,
    are added to each run's initial apex state (flight layout), `clock_offsets` (n,) [time] to where each
    run's clock starts (open loop and the clock-driven baseline), `controller_state` (n,) is each run's
    initial per-hop controller state (the pump's gain, or the LQR's correction)."""
    law = lqr_law(solution, options) if options.mode == "lqr" else None
    return _simulate(solution, errors, options, law, state_offsets, clock_offsets, controller_state)


def lqr_law(solution: Solution, options: StudyOptions) -> lqr.BatchLaw:
    """The LQR's batch law for this simulation: the design (`lqr.design`), the soft contact's detection
    latency at the study's time step (`detection_latency`), and each direction's rise per unit correction as
    this simulation measures it (one-sided differences of one nominal hop at c = +PROBE, 0, -PROBE), so that
    the correction's gain is set on the plant it acts on rather than on the design model. The law depends on
    the optimum, the weights and the time step only, so a process keeps the last few it made (a study
    simulates one optimum in many chunks and calls)."""
    key = (solution.content_sha256(), options.weights, options.timestep)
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
    state = _RunState.start(n, H, 2 * nq)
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
    steps, max_time = 0, 3.0 * H * ref.period
    control_spec = int(mujoco.mjtState.mjSTATE_CTRL)
    while state.alive.any():
        ids = np.flatnonzero(state.alive)
        sim_t = b.bind("time")[ids][:, None] + dt[ids, None] * np.arange(CHUNK_STEPS)[None, :]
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
            CHUNK_STEPS,
            control=ctrl,
            control_spec=control_spec,
            record=("qpos", "qvel", "actuator_force", TIME),
            ids=ids,
        )
        steps += len(ids) * CHUNK_STEPS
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


@dataclass(frozen=True)
class _StepBooks:
    """Per step of a chunk (runs x steps), what the books add up: the integrands of C_mech, C_therm and C_el
    and whether the torque sat at its limit; computed once per chunk, summed per run over each stretch
    between its events."""

    mech: np.ndarray
    therm: np.ndarray
    el: np.ndarray
    at_limit: np.ndarray

    @classmethod
    def of(cls, force: np.ndarray, omega: np.ndarray, tmax: float, K: np.ndarray) -> _StepBooks:
        mech, therm = force * omega, force**2 / K[:, None]
        return cls(np.maximum(mech, 0), therm, np.maximum(mech + therm, 0), np.abs(force) >= tmax * (1 - 1e-9))


@dataclass
class _RunState:
    """Per-run bookkeeping of the event-driven reference clock and the per-hop books."""

    alive: np.ndarray
    phase: np.ndarray  # 0 flight down, 1 stance, 2 flight up
    t_event: np.ndarray
    hops: np.ndarray
    pump: np.ndarray  # per-hop controller state: stance velocity gain c_h (pump), or the LQR's correction
    apex: np.ndarray
    costs: np.ndarray
    hop_cost: np.ndarray
    sat_time: np.ndarray
    sim_time: np.ndarray
    apex_state: np.ndarray  # (n, H, 2 nq)
    stance_sat: np.ndarray  # time at the torque limit in the current or last stance
    stance_time: np.ndarray  # time in that stance
    first_events: np.ndarray  # (n, 2) the first touchdown and lift-off as detected [time]
    clock_offset: np.ndarray  # (n,) where each run's clock starts on the optimum's [time]
    previous: np.ndarray  # (n, 2 nq + 1) the state and time at the last step (apex interpolation)
    apex_time: np.ndarray  # (n, H) [time]
    apex_controller: np.ndarray  # (n, H) the per-hop controller state after each apex

    @classmethod
    def start(cls, n: int, H: int, nstate: int) -> _RunState:
        z, zi = np.zeros(n), np.zeros(n, int)
        nan = np.nan
        return cls(
            np.ones(n, bool),
            zi.copy(),
            z.copy(),
            zi.copy(),
            z.copy(),
            np.full((n, H), nan),
            np.full((n, H, 3), nan),
            np.zeros((n, 3)),
            z.copy(),
            z.copy(),
            np.full((n, H, nstate), nan),
            z.copy(),
            z.copy(),
            np.full((n, 2), nan),
            z.copy(),
            np.full((n, nstate + 1), nan),
            np.full((n, H), nan),
            np.full((n, H), nan),
        )

    def clock(self, ids, sim_t, events, on_clock: bool) -> np.ndarray:
        """The reference time tau of each run at times sim_t (len(ids) x steps): the optimum's clock (open
        loop), or restarted at the run's own events and held at a phase's end (tracking)."""
        if on_clock:
            return np.mod(sim_t + self.clock_offset[ids, None], events[-1])
        ph = self.phase[ids]
        start, end = events[ph], events[ph + 1]
        return np.clip(start[:, None] + (sim_t - self.t_event[ids, None]), start[:, None], end[:, None])

    def advance(self, ids, rec, dof, gear, tmax, K, dt, ref, on_apex) -> None:
        """Books and events of the chunk just simulated; at each apex the per-hop controller state (`pump`)
        becomes on_apex(apex heights, pump, whether the last stance sat at the torque limit).

        A run's phase is constant between its events, so the steps up to each run's next event are booked
        for all runs at once (`_book`) and only the event steps themselves go one by one (`_step`): a few
        passes per chunk rather than one per step."""
        q, v, force, t = rec["qpos"], rec["qvel"], rec["actuator_force"][..., 0], rec[TIME][..., 0]
        n, steps = q.shape[:2]
        nq = self.apex_state.shape[2] // 2
        rows = np.arange(n)
        omega = gear * v[:, :, dof]
        foot = q[:, :, 0] - q[:, :, 1]
        rising = (v[:, :, 0] > 0) & (v[:, :, 0] - v[:, :, 1] > 0)  # body and foot moving up: not a contact flicker
        landing, leaving = foot <= 0, (foot > 0) & rising
        descending = (v[:, :, 0] <= 0) & (foot > 0)
        books = _StepBooks.of(force, omega, tmax, K)
        cursor = np.zeros(n, int)  # per run: the steps before it are booked
        index = np.arange(steps)[None, :]
        while True:
            ph = self.phase[ids][:, None]
            since = t - self.t_event[ids][:, None]
            event = np.where(ph == 0, landing, np.where(ph == 1, leaving & (since > 5 * dt[:, None]), descending))
            event &= index >= cursor[:, None]
            nxt = np.where(event.any(axis=1), event.argmax(axis=1), steps)
            self._book(ids, (index >= cursor[:, None]) & (index < nxt[:, None]), books, dt)
            last = np.clip(nxt - 1, 0, steps - 1)
            moved = nxt > cursor
            self.previous[ids[moved]] = np.concatenate(
                [q[moved, last[moved], :nq], v[moved, last[moved], :nq], t[moved, last[moved], None]], axis=1
            )
            hit = rows[nxt < steps]
            if not len(hit):
                return
            j = nxt[hit]
            self._step(
                ids[hit], q[hit, j], v[hit, j], force[hit, j], t[hit, j], dof, gear, tmax, K[hit], dt[hit], ref, on_apex
            )
            cursor = np.where(nxt < steps, nxt + 1, steps)

    def _book(self, ids, mask, books: _StepBooks, dt) -> None:
        """Cost, torque-limit and time books of the steps in `mask` (len(ids) x steps), in the runs' phases."""
        dtm = mask * dt[:, None]
        self.hop_cost[ids] += np.stack(
            [(books.mech * dtm).sum(1), (books.therm * dtm).sum(1), (books.el * dtm).sum(1)], 1
        )
        at_limit = (books.at_limit * dtm).sum(1)
        in_stance = self.phase[ids] == 1
        self.sat_time[ids] += at_limit
        self.stance_sat[ids] += at_limit * in_stance
        self.stance_time[ids] += dtm.sum(1) * in_stance
        self.sim_time[ids] += dtm.sum(1)

    def _step(self, ids, q, v, torque, t, dof, gear, tmax, K, dt, ref, on_apex) -> None:
        """One step of the runs `ids` (q, v, torque, t: their values at that step): books, then events."""
        H = self.apex.shape[1]
        books = _StepBooks.of(torque[:, None], gear * v[:, dof, None], tmax, K)
        self._book(ids, np.ones((len(ids), 1), bool), books, dt)
        foot = q[:, 0] - q[:, 1]
        ph = self.phase[ids]
        touchdown = (ph == 0) & (foot <= 0)
        rising = (v[:, 0] > 0) & (v[:, 0] - v[:, 1] > 0)  # body and foot moving up: not a contact flicker
        liftoff = (ph == 1) & (foot > 0) & rising & (t - self.t_event[ids] > 5 * dt)
        apex = (ph == 2) & (v[:, 0] <= 0) & (foot > 0)
        for mask, new in ((touchdown, 1), (liftoff, 2)):
            self.phase[ids[mask]] = new
            self.t_event[ids[mask]] = t[mask]
            first = ids[mask][np.isnan(self.first_events[ids[mask], new - 1])]
            self.first_events[first, new - 1] = self.t_event[first]
        nq = self.apex_state.shape[2] // 2
        now = np.concatenate([q[:, :nq], v[:, :nq], t[:, None]], axis=1)
        if apex.any():
            a = ids[apex]
            h = self.hops[a]
            before = self.previous[a]
            frac = (before[:, nq] / np.maximum(before[:, nq] - now[apex, nq], 1e-300))[:, None]
            at = before + np.clip(frac, 0.0, 1.0) * (now[apex] - before)  # between the two steps, where yd = 0
            self.apex[a, h] = at[:, 0]
            self.apex_state[a, h] = at[:, : 2 * nq]
            self.apex_time[a, h] = at[:, 2 * nq]
            self.costs[a, h] = self.hop_cost[a]
            self.hop_cost[a] = 0.0
            self.hops[a] += 1
            self.phase[a] = 0
            # Flight down is indexed to end at the predicted touchdown: a ballistic fall from this apex to
            # the optimum's touchdown height, so a low hop meets the ground with the leg where it should be.
            fall = ref.events[1] * np.sqrt(
                np.maximum(q[apex, 0] - ref.touchdown_height, 0.0) / (ref.apex_height - ref.touchdown_height)
            )
            self.t_event[a] = t[apex] + fall - ref.events[1]
            saturated = self.stance_sat[a] > 0.5 * np.maximum(self.stance_time[a], 1e-12)
            self.pump[a] = on_apex(at[:, 0], self.pump[a], saturated)
            self.apex_controller[a, h] = self.pump[a]
            self.stance_sat[a], self.stance_time[a] = 0.0, 0.0
            self.alive[a[self.hops[a] >= H]] = False
        self.previous[ids] = now

    def stop_failed(self, ids, rec, warnings, max_time, period) -> None:
        """Stop runs that fell, diverged, warned, or stayed in one phase longer than a whole hop."""
        y = rec["qpos"][:, -1, 0]
        t = rec[TIME][:, -1, 0]
        stuck = t - self.t_event[ids] > 1.5 * period
        bad = (~np.isfinite(y)) | (y < FALL_HEIGHT) | (t > max_time) | stuck | (warnings[:, :, 1].sum(axis=1) > 0)
        self.alive[ids[bad]] = False
