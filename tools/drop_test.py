"""Drop test of the MuJoCo hopper: touchdown loss against 0.5 m_eff v_foot^2 (undamped spring, motor off).

python tools/drop_test.py
"""

from __future__ import annotations

import mujoco
import numpy as np

from mjhop.model.params import HopperParams, transmission
from mjhop.sim.mjcf import SimOptions, build_model, set_state


def drop(actuator: str, dt: float, params: HopperParams) -> float:
    """Measured loss / (0.5 m_eff v^2) for a drop from y = 1.2 with the spring unloaded."""
    m = build_model(actuator, params, SimOptions(timestep=dt), friction="none")
    d = mujoco.MjData(m)
    x = np.zeros(4 if actuator == "pea" else 6)
    x[0], x[1] = 1.2, params.l0
    set_state(m, d, actuator, x)
    while d.ncon == 0:
        v, e = d.qvel[0] - d.qvel[1], d.energy.sum()
        mujoco.mj_step(m, d)
    for _ in range(int(0.02 / dt)):
        mujoco.mj_step(m, d)
    m_eff = params.m2 + params.m1 * params.j_o / (params.m1 + params.j_o) if actuator == "pea" else params.m2
    return (e - d.energy.sum()) / (0.5 * m_eff * v**2)


def main() -> None:
    p = HopperParams(k=30.0, n_r=100.0, transmission=transmission("knee"), zeta=0.0)
    print("| actuator | dt | loss / (0.5 m_eff v^2) |\n|---|---|---|")
    for act in ("pea", "sea"):
        for dt in (1e-4, 5e-4):
            print(f"| {act} | {dt:g} | {drop(act, dt, p):.4f} |")


if __name__ == "__main__":
    main()
