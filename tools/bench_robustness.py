"""Speed of a Monte Carlo robustness study against a bare `mujoco.rollout` of the same model, one run.

python tools/bench_robustness.py [SOLUTION.json] [--samples 1000] [--hops 20] [--mode tracking|lqr|open-loop]

The study: `mjhop.robustness` with SAMPLES joint errors (5 % normal on k, zeta, m1, m2, j_rot, T_f),
HOPS hops each, dt 1e-3, on every core. The baseline: `mujoco.rollout.rollout` of the same compiled model
(open loop, a fixed control array, as many threads), SAMPLES simulations of one period x HOPS steps.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import mujoco
import numpy as np
from mujoco import rollout

from mjhop import control
from mjhop import robustness as rb
from mjhop.mjcf import SimOptions
from mjhop.solution import load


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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("solution", nargs="?", default="models/optima/frictionless-sea-el.json")
    ap.add_argument("--samples", type=int, default=1000)
    ap.add_argument("--hops", type=int, default=20)
    ap.add_argument("--mode", default="tracking")
    args = ap.parse_args()
    sol = load(args.solution)
    threads = len(os.sched_getaffinity(0))
    errors = rb.monte_carlo(args.samples, 0, rb.DEFAULT_SPREAD)
    opts = rb.StudyOptions(mode=args.mode, hops=args.hops, chunk_runs=args.samples)
    t0 = time.perf_counter()
    runs = rb.simulate(sol, errors, opts)
    wall = time.perf_counter() - t0
    s = rb.summary(runs, sol, args.hops)
    base = bare_rollout(sol, args.samples, args.hops, threads)
    print(
        json.dumps(
            {
                "optimum": sol.name,
                "mode": args.mode,
                "samples": args.samples,
                "hops": args.hops,
                "threads": threads,
                "wall_s": round(wall, 1),
                "study_steps_per_s": round(s["steps_per_s"]),
                "rollout_steps_per_s": round(base),
                "ratio": round(s["steps_per_s"] / base, 3),
                "survival": s["survival"],
                "apex_error_p95": s["apex_error_p95"],
                "cost_increase_median": s["cost_increase_median"],
            }
        )
    )


if __name__ == "__main__":
    main()
