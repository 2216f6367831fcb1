"""Rerun recordings of a MuJoCo replay, with the optimiser's trajectory overlaid.

Entities (timeline "sim_time", simulated time in time units sqrt(l0/g)):
    world/ground, world/ruler         static: the floor and a height scale every 0.1 l0 (apex target marked)
    world/body, world/foot            boxes / spheres at (0, 0, y) and (0, 0, y - l)
    world/motor                       SEA only: the motor-side spring end at y - u
    world/spring                      line from the body (PEA) or motor end (SEA) to the foot
    plots/<q>/sim, plots/<q>/opt      y, l (and u), T_m: MuJoCo and the optimiser (repeated with its period)
    plots/omega_m/sim, plots/grf/sim  motor speed [rad / time], ground force [m0 g]
    energy/<term>                     cumulative work on the hopper: motor, damping, friction, contact [m0 g l0]
    energy/thermal                    cumulative copper loss
    cost/<name>                       cumulative C_mech, C_therm, C_el
Bulk data go through `rr.send_columns`, static geometry once; a default blueprint puts the 3-D view beside
the plots. Traces are thinned to at most `max_rows` rows per hop (the optimiser's nodes are all kept).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mjhop.fileio import atomic_path
from mjhop.model.costs import integrand
from mjhop.model.params import COST_FUNCTIONS
from mjhop.sim.energy import flows
from mjhop.sim.replay import ReplayResult
from mjhop.solution import Solution

TIMELINE = "sim_time"


def log_replay(result: ReplayResult, solution: Solution, path: str | Path, *, max_rows: int = 4000) -> Path:
    """Write `result` (a replay of `solution`) as a Rerun recording at `path` (.rrd); returns the path.

    The recording goes to a temporary file that replaces `path` once Rerun has flushed it: an interrupted
    run leaves the previous recording as it was and no partial file."""
    with atomic_path(path) as tmp:
        _record(result, solution, tmp, max_rows)
    return Path(path)


def _record(result: ReplayResult, solution: Solution, path: Path, max_rows: int) -> None:
    import rerun as rr
    import rerun.blueprint as rrb

    rec = rr.RecordingStream("mjhop", recording_id=f"{solution.name}-{result.form}")
    rec.save(str(path))
    trace, params = result.trace, solution.params
    sea = solution.problem.actuator == "sea"
    hops = max(len(result.hops), 1)
    stride = max(1, -(-trace.steps // (max_rows * hops)))  # ceil: at most max_rows per hop
    states = np.arange(0, trace.steps + 1, stride)
    steps = states[states < trace.steps]

    def send(entity: str, times: np.ndarray, values: np.ndarray) -> None:
        rec.send_columns(
            entity,
            indexes=[rr.TimeColumn(TIMELINE, duration=times)],
            columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=float)),
        )

    _log_static(rec, rr, params)
    t, q = trace.t[states], trace.qpos[states]
    y, l = q[:, 0], q[:, 1]
    rec.send_columns(
        "world/body",
        indexes=[rr.TimeColumn(TIMELINE, duration=t)],
        columns=rr.Boxes3D.columns(
            centers=np.c_[0 * y, 0 * y, y + 0.06], half_sizes=np.tile([0.12, 0.12, 0.06], (len(y), 1))
        ),
    )
    rec.send_columns(
        "world/foot",
        indexes=[rr.TimeColumn(TIMELINE, duration=t)],
        columns=rr.Points3D.columns(positions=np.c_[0 * y, 0 * y, y - l], radii=np.full(len(y), 0.03)),
    )
    top = y - q[:, 2] if sea else y
    strips = [np.array([[0, 0, a], [0, 0, b]]) for a, b in zip(top, y - l, strict=True)]
    rec.send_columns(
        "world/spring",
        indexes=[rr.TimeColumn(TIMELINE, duration=t)],
        columns=rr.LineStrips3D.columns(strips=strips).partition(np.ones(len(t), dtype=int)),
    )
    if sea:
        rec.send_columns(
            "world/motor",
            indexes=[rr.TimeColumn(TIMELINE, duration=t)],
            columns=rr.Points3D.columns(positions=np.c_[0 * y, 0 * y, top], radii=np.full(len(y), 0.02)),
        )
    send("plots/y/sim", t, y)
    send("plots/l/sim", t, l)
    if sea:
        send("plots/u/sim", t, q[:, 2])
    t_step = trace.t[steps] + 0.5 * trace.timestep
    send("plots/T_m/sim", t_step, trace.ctrl[steps])
    send("plots/omega_m/sim", t_step, trace.motor_speed()[steps])
    send("plots/grf/sim", t_step, trace.grf[steps])
    _log_optimiser(send, solution, hops)
    _log_energy(send, trace, params.K, steps, t_step)
    rec.send_blueprint(
        rrb.Blueprint(
            rrb.Horizontal(
                rrb.Spatial3DView(origin="world", name="hopper"),
                rrb.Vertical(
                    rrb.TimeSeriesView(origin="plots", name="motion and motor"),
                    rrb.TimeSeriesView(origin="energy", name="energy"),
                    rrb.TimeSeriesView(origin="cost", name="cost"),
                ),
                column_shares=[1, 2],
            )
        )
    )
    rec.flush()
    rec.disconnect()


def _log_static(rec, rr, params) -> None:
    rec.log(
        "world/ground",
        rr.Boxes3D(centers=[[0, 0, -0.01]], half_sizes=[[1.0, 1.0, 0.01]], colors=[[200, 200, 200]]),
        static=True,
    )
    ticks = np.arange(0.0, 1.61, 0.1)
    rec.log(
        "world/ruler",
        rr.LineStrips3D(
            [[[0.4, 0, z], [0.45 if round(z * 10) % 5 else 0.5, 0, z]] for z in ticks]
            + [[[0.4, 0, 0], [0.4, 0, ticks[-1]]]]
        ),
        static=True,
    )
    rec.log(
        "world/apex_target",
        rr.LineStrips3D([[[0.3, 0, params.apex_height], [0.6, 0, params.apex_height]]], colors=[[230, 60, 60]]),
        static=True,
    )


def _log_optimiser(send, solution: Solution, hops: int) -> None:
    unified = solution.unified()
    t, x = unified["t"], unified["x"]
    times = np.concatenate([t + h * solution.period for h in range(hops)])
    send("plots/y/opt", times, np.tile(x[:, 0], hops))
    send("plots/l/opt", times, np.tile(x[:, 1], hops))
    if solution.problem.actuator == "sea":
        send("plots/u/opt", times, np.tile(x[:, 2], hops))
    tc = solution.trajectory.control_t
    send(
        "plots/T_m/opt",
        np.concatenate([tc + h * solution.period for h in range(hops)]),
        np.tile(solution.trajectory.control_T, hops),
    )


def _log_energy(send, trace, K: float, steps: np.ndarray, t_step: np.ndarray) -> None:
    w = flows(trace, K)
    for term in ("motor", "damping", "friction", "contact", "thermal"):
        send(f"energy/{term}", t_step, np.cumsum(w[term])[steps])
    dt = trace.timestep
    mech, therm = trace.ctrl * trace.motor_speed(), trace.ctrl**2 / K
    for name in COST_FUNCTIONS:
        send(f"cost/{name}", t_step, np.cumsum(integrand(name, mech, therm, smoothed=False) * dt)[steps])
