"""The per-run books of a batch simulation (`mjhop.sim.batch`): the event-driven clock of each run (flight
down, stance, flight up, detected from the foot and the body's motion), its books per hop (C_mech, C_therm,
C_el, time at the torque limit), the interpolated apex of each hop, and when a run has failed."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

FALL_HEIGHT = 0.3  # [l0]: a body this low has fallen
TIME = mujoco.mjtState.mjSTATE_TIME


@dataclass(frozen=True)
class StepBooks:
    """Per step of a chunk (runs x steps), what the books add up: the integrands of C_mech, C_therm and C_el
    and whether the torque sat at its limit; computed once per chunk, summed per run over each stretch
    between its events."""

    mech: np.ndarray
    therm: np.ndarray
    el: np.ndarray
    at_limit: np.ndarray
    pushing: np.ndarray  # the torque doing positive work (along the motor's motion)

    @classmethod
    def of(cls, force: np.ndarray, omega: np.ndarray, tmax: float, K: np.ndarray) -> StepBooks:
        mech, therm = force * omega, force**2 / K[:, None]
        return cls(
            np.maximum(mech, 0), therm, np.maximum(mech + therm, 0), np.abs(force) >= tmax * (1 - 1e-9), mech > 0
        )


@dataclass
class RunState:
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
    stance_sat_push: np.ndarray  # time at the torque limit doing positive work in the current or last stance

    @classmethod
    def start(cls, n: int, H: int, nstate: int) -> RunState:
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
            z.copy(),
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
        becomes on_apex(apex heights, pump, (n, 2): whether the last stance sat at the torque limit for more
        than half its time pushing (positive motor work), and braking).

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
        books = StepBooks.of(force, omega, tmax, K)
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

    def _book(self, ids, mask, books: StepBooks, dt) -> None:
        """Cost, torque-limit and time books of the steps in `mask` (len(ids) x steps), in the runs' phases."""
        dtm = mask * dt[:, None]
        self.hop_cost[ids] += np.stack(
            [(books.mech * dtm).sum(1), (books.therm * dtm).sum(1), (books.el * dtm).sum(1)], 1
        )
        at_limit = (books.at_limit * dtm).sum(1)
        in_stance = self.phase[ids] == 1
        self.sat_time[ids] += at_limit
        self.stance_sat[ids] += at_limit * in_stance
        self.stance_sat_push[ids] += ((books.at_limit & books.pushing) * dtm).sum(1) * in_stance
        self.stance_time[ids] += dtm.sum(1) * in_stance
        self.sim_time[ids] += dtm.sum(1)

    def _step(self, ids, q, v, torque, t, dof, gear, tmax, K, dt, ref, on_apex) -> None:
        """One step of the runs `ids` (q, v, torque, t: their values at that step): books, then events."""
        H = self.apex.shape[1]
        books = StepBooks.of(torque[:, None], gear * v[:, dof, None], tmax, K)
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
            half = 0.5 * np.maximum(self.stance_time[a], 1e-12)  # at the limit, pushing and braking:
            push = self.stance_sat_push[a]
            saturated = np.column_stack([push > half, self.stance_sat[a] - push > half])
            self.pump[a] = on_apex(at[:, 0], self.pump[a], saturated)
            self.apex_controller[a, h] = self.pump[a]
            self.stance_sat[a], self.stance_time[a], self.stance_sat_push[a] = 0.0, 0.0, 0.0
            self.alive[a[self.hops[a] >= H]] = False
        self.previous[ids] = now

    def stop_failed(self, ids, rec, warnings, max_time, period) -> None:
        """Stop runs that fell, diverged, warned, or stayed in one phase longer than a whole hop."""
        y = rec["qpos"][:, -1, 0]
        t = rec[TIME][:, -1, 0]
        stuck = t - self.t_event[ids] > 1.5 * period
        bad = (~np.isfinite(y)) | (y < FALL_HEIGHT) | (t > max_time) | stuck | (warnings[:, :, 1].sum(axis=1) > 0)
        self.alive[ids[bad]] = False
