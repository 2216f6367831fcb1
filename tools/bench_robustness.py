"""Speed of a Monte Carlo robustness study against a bare `mujoco.rollout` of the same model, one run.

python tools/bench_robustness.py [SOLUTION.json] [--samples 1000] [--hops 20] [--mode tracking|lqr|open-loop]
    [--repeats 1]

The study: `mjhop.studies.robustness` with SAMPLES joint errors (5 % normal on k, zeta, m1, m2, j_rot, T_f),
HOPS hops each, dt 1e-3, on every core. The baseline: `mujoco.rollout.rollout` of the same compiled model
(open loop, a fixed control array, as many threads), SAMPLES simulations of one period x HOPS steps, and
the same steps through `mujoco.batch` in calls of `mjhop.sim.batch.CHUNK_STEPS` steps recording what the study
records: the ceiling of a study that acts between chunks, before any Python work of its own. With
--repeats R the three run in turn R times (a shared machine's speed drifts) and each ratio is the median of
the R ratios measured side by side.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import mujoco
import numpy as np
from mujoco import rollout

from mjhop.sim import control
from mjhop.sim.batch import CHUNK_STEPS
from mjhop.sim.mjcf import SimOptions
from mjhop.solution import load
from mjhop.studies import robustness as rb


def bare_rollout(sol, samples: int, hops: int, threads: int) -> float:
    model = control.batch_model(sol.problem.actuator, sol.params, control.OPEN_LOOP, SimOptions(timestep=1e-3))
    nstep = int(hops * sol.period / model.opt.timestep)
    datas = [mujoco.MjData(model) for _ in range(threads)]
    x0 = sol.trajectory.phases[0].x[0]
    nq = model.nq
    datas[0].qpos[:nq], datas[0].qvel[:nq] = x0[:nq], x0[nq:]
    state = np.empty(mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS))
    mujoco.mj_getState(model, datas[0], state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    ctrl = np.tile(sol.torque((np.arange(nstep) % int(sol.period / 1e-3)) * 1e-3)[None, :, None], (samples, 1, 1))
    t0 = time.perf_counter()
    rollout.rollout(model, datas, np.tile(state, (samples, 1)), ctrl)
    return samples * nstep / (time.perf_counter() - t0)


def chunked_batch(sol, samples: int, hops: int, threads: int) -> float:
    from mujoco import batch

    model = control.batch_model(sol.problem.actuator, sol.params, control.OPEN_LOOP, SimOptions(timestep=1e-3))
    per_period = int(sol.period / model.opt.timestep)
    nstep = hops * per_period // CHUNK_STEPS * CHUNK_STEPS
    b = batch.Batch(model, nsim=samples, nthread=threads)
    x0 = sol.trajectory.phases[0].x[0]
    nq = model.nq
    b.bind("qpos")[:, :nq], b.bind("qvel")[:, :nq] = x0[:nq], x0[nq:]
    b.forward()
    torque = sol.torque((np.arange(nstep) % per_period) * model.opt.timestep)
    ids = np.arange(samples)
    record = ("qpos", "qvel", "actuator_force", mujoco.mjtState.mjSTATE_TIME)
    t0 = time.perf_counter()
    for start in range(0, nstep, CHUNK_STEPS):
        ctrl = np.tile(torque[None, start : start + CHUNK_STEPS, None], (samples, 1, 1))
        b.rollout(CHUNK_STEPS, control=ctrl, control_spec=int(mujoco.mjtState.mjSTATE_CTRL), record=record, ids=ids)
    return samples * nstep / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("solution", nargs="?", default="models/optima/frictionless-sea-el.json")
    ap.add_argument("--samples", type=int, default=1000)
    ap.add_argument("--hops", type=int, default=20)
    ap.add_argument("--mode", default="tracking")
    ap.add_argument("--repeats", type=int, default=1)
    args = ap.parse_args()
    sol = load(args.solution)
    threads = len(os.sched_getaffinity(0))
    errors = rb.monte_carlo(args.samples, 0, rb.DEFAULT_SPREAD)
    opts = rb.StudyOptions(mode=args.mode, hops=args.hops, chunk_runs=args.samples)
    walls, study, base, chunked = [], [], [], []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        runs = rb.simulate(sol, errors, opts)
        walls.append(time.perf_counter() - t0)
        s = rb.summary(runs, sol, args.hops)
        study.append(s["steps_per_s"])
        base.append(bare_rollout(sol, args.samples, args.hops, threads))
        chunked.append(chunked_batch(sol, args.samples, args.hops, threads))
    study, base, chunked = np.array(study), np.array(base), np.array(chunked)
    print(
        json.dumps(
            {
                "optimum": sol.name,
                "mode": args.mode,
                "samples": args.samples,
                "hops": args.hops,
                "threads": threads,
                "repeats": args.repeats,
                "wall_s": [round(w, 1) for w in walls],
                "study_steps_per_s": [round(x) for x in study],
                "rollout_steps_per_s": [round(x) for x in base],
                "chunked_batch_steps_per_s": [round(x) for x in chunked],
                "ratio_median": round(float(np.median(study / base)), 3),
                "chunked_ratio_median": round(float(np.median(chunked / base)), 3),
                "study_vs_chunked_median": round(float(np.median(study / chunked)), 3),
                "survival": s["survival"],
                "apex_error_p95": s["apex_error_p95"],
                "cost_increase_median": s["cost_increase_median"],
            }
        )
    )


if __name__ == "__main__":
    main()
