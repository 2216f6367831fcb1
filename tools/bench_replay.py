"""Steps per second of a MuJoCo replay: callback vs native actuation vs a bare `mujoco.rollout`, one run.

python tools/bench_replay.py [SOLUTION.json ...] [--repeats 3]

For each optimum: the recorded replay (`mjhop.sim.replay`, which stores forces for the energy books) with the
callback and native actuation; the bare stepping loop without recording (callback, native); and
`mujoco.rollout` of the native model with the same control sequence (one thread). All at the same time
step (the callback form's stable step) so the numbers are per step of the same work. Best of --repeats.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import mujoco
import numpy as np
from mujoco import rollout

from mjhop.sim import actuation
from mjhop.sim.mjcf import SimOptions, set_state
from mjhop.sim.replay import ReplayOptions, replay
from mjhop.solution import load

DEFAULT = ["models/optima/ballscrew-sea-el.json", "models/optima/frictionless-pea-el.json"]


def _best(fn, repeats: int) -> float:
    return min(fn() for _ in range(repeats))


def bench(path: str, repeats: int) -> dict[str, float]:
    sol = load(path)
    params, act = sol.params, sol.problem.actuator
    dt = actuation.stable_timestep(params, "callback", 1e-4)
    opts = {form: ReplayOptions(form=form, sim=SimOptions(timestep=dt)) for form in actuation.FORMS}
    out: dict[str, float] = {}
    for form in actuation.FORMS:
        out[f"replay_{form}"] = 1.0 / _best(lambda f=form: _per_step(replay(sol, opts[f])), repeats)
    steps = int(sol.period / dt)
    ctrl = sol.torque((np.arange(steps) + 0.5) * dt)
    for form in actuation.FORMS:
        model = actuation.stable_model(act, params, form, SimOptions(timestep=dt))
        out[f"loop_{form}"] = 1.0 / _best(lambda m=model, f=form: _loop(m, sol, f, ctrl), repeats)
    model = actuation.stable_model(act, params, "native", SimOptions(timestep=dt))
    out["rollout_native"] = 1.0 / _best(lambda: _rollout(model, sol, ctrl), repeats)
    return out


def _per_step(result) -> float:
    return result.wall_s / result.steps


def _loop(model, sol, form, ctrl) -> float:
    data = mujoco.MjData(model)
    set_state(model, data, sol.problem.actuator, sol.trajectory.phases[0].x[0])
    with actuation.installed(sol.params, form):
        t0 = time.perf_counter()
        for u in ctrl:
            data.ctrl[0] = u
            mujoco.mj_step(model, data)
        wall = time.perf_counter() - t0
    return wall / len(ctrl)


def _rollout(model, sol, ctrl) -> float:
    data = mujoco.MjData(model)
    set_state(model, data, sol.problem.actuator, sol.trajectory.phases[0].x[0])
    state = np.empty(mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS))
    mujoco.mj_getState(model, data, state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    t0 = time.perf_counter()
    rollout.rollout(model, data, state[None], ctrl[None, :, None])
    return (time.perf_counter() - t0) / len(ctrl)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("solutions", nargs="*", default=DEFAULT)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    keys = ["replay_callback", "replay_native", "loop_callback", "loop_native", "rollout_native"]
    print("| optimum | dt | " + " | ".join(keys) + " | replay native / rollout |")
    print("|---|---|" + "---|" * (len(keys) + 1))
    for path in args.solutions:
        r = bench(path, args.repeats)
        dt = actuation.stable_timestep(load(path).params, "callback", 1e-4)
        cells = " | ".join(f"{r[k] / 1e3:.0f}k" for k in keys)
        print(f"| {Path(path).stem} | {dt:.2g} | {cells} | {r['replay_native'] / r['rollout_native']:.2f} |")


if __name__ == "__main__":
    main()
