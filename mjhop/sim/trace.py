"""What one MuJoCo run records at every step, and the stepping loop that records it.

A run of S steps from state 0 to state S. Arrays indexed by state (S + 1 rows): t, qpos, qvel, energy.
Arrays indexed by step i (S rows; step i takes state i to state i + 1): ctrl (the T_m applied during the step)
and the generalised forces MuJoCo computed at the start of the step, split by origin:

    actuator   qfrc_actuator: the motor n T_m plus, with callback actuation, the smoothed gear friction
    motor      n T_m on the motor joint (l for PEA, u for SEA)
    damper     qfrc_damper: the spring's damping (tendon damping)
    contact    J^T f of the foot-floor contact rows;  limit: of the joint-limit rows
    friction   J^T f of the joint frictionloss rows (native actuation's gear friction)
    grf        the ground's normal force on the foot [m0 g]

With an Euler-type integrator the work of a force over a step is (force at the step's start) . (mid-step
velocity) dt, so `mjhop.sim.energy` can close the books from these arrays alone. Units: normalised (m0, l0, g).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

from mjhop.sim import mjcf

FORCE_KEYS = ("actuator", "motor", "damper", "contact", "limit", "friction")
_CONTACT_TYPES = tuple(
    int(t)
    for t in (
        mujoco.mjtConstraint.mjCNSTR_CONTACT_FRICTIONLESS,
        mujoco.mjtConstraint.mjCNSTR_CONTACT_PYRAMIDAL,
        mujoco.mjtConstraint.mjCNSTR_CONTACT_ELLIPTIC,
    )
)
_LIMIT_TYPES = (int(mujoco.mjtConstraint.mjCNSTR_LIMIT_JOINT),)
_FRICTION_TYPES = (int(mujoco.mjtConstraint.mjCNSTR_FRICTION_DOF),)
CHECK_EVERY = 128  # steps between checks for divergence and MuJoCo warnings


@dataclass(frozen=True)
class Trace:
    """Per-state and per-step records of one run (see module doc). `failure` is "" for a clean run."""

    actuator: str
    timestep: float
    gear: float  # n [rad / l0]
    motor_dof: int
    t: np.ndarray
    qpos: np.ndarray
    qvel: np.ndarray
    energy: np.ndarray  # (S + 1, 2): potential, kinetic [m0 g l0]
    ctrl: np.ndarray
    forces: dict[str, np.ndarray]  # each (S, nv)
    grf: np.ndarray
    warnings: tuple[str, ...]
    failure: str

    @property
    def steps(self) -> int:
        return len(self.ctrl)

    def mid_velocity(self) -> np.ndarray:
        """(S, nv) velocities halfway through each step."""
        return 0.5 * (self.qvel[:-1] + self.qvel[1:])

    def motor_speed(self) -> np.ndarray:
        """omega_m = n qd of the motor joint at mid-step [rad / time]."""
        return self.gear * self.mid_velocity()[:, self.motor_dof]

    def foot_height(self) -> np.ndarray:
        """y - l per state [l0]."""
        return self.qpos[:, 0] - self.qpos[:, 1]

    def foot_velocity(self) -> np.ndarray:
        return self.qvel[:, 0] - self.qvel[:, 1]


def warnings_of(data: mujoco.MjData) -> tuple[str, ...]:
    """Names of MuJoCo's warnings raised so far in `data` (with counts)."""
    out = []
    for name, value in mujoco.mjtWarning.__members__.items():
        if name == "mjNWARNING":
            continue
        count = data.warning[int(value)].number
        if count:
            out.append(f"{name.removeprefix('mjWARN_')} x{count}")
    return tuple(out)


def record(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    actuator: str,
    steps: int,
    control: Callable[[int, mujoco.MjData], float],
    *,
    max_speed: float = 1e3,
) -> Trace:
    """Step `model` `steps` times from the state in `data`, ctrl = control(step index, data), and record.

    Stops early (and says why in `failure`) when the state is non-finite, a velocity exceeds `max_speed`
    [l0 / time], or MuJoCo raises a warning; checked every CHECK_EVERY steps, so a failed run ends at most
    that many steps after the failure.
    """
    nq, nv = model.nq, model.nv
    dt = model.opt.timestep
    motor_dof = mjcf.motor_dof(model)
    gear = float(model.actuator_gear[0, 0])
    lo, hi = model.actuator_ctrlrange[0]
    t = np.empty(steps + 1)
    qpos, qvel = np.empty((steps + 1, nq)), np.empty((steps + 1, nv))
    energy = np.empty((steps + 1, 2))
    ctrl, grf = np.empty(steps), np.empty(steps)
    forces = {key: np.zeros((steps, nv)) for key in FORCE_KEYS}
    t[0], qpos[0], qvel[0] = data.time, data.qpos, data.qvel
    f_act, f_motor, f_damper = forces["actuator"], forces["motor"], forces["damper"]
    failure = ""
    done = steps
    step = mujoco.mj_step
    for i in range(steps):
        u = min(max(control(i, data), lo), hi)
        data.ctrl[0] = u
        step(model, data)
        ctrl[i] = u
        energy[i] = data.energy
        f_act[i] = data.qfrc_actuator
        f_damper[i] = data.qfrc_damper
        grf[i] = _split_constraints(data, nv, forces, i) if data.nefc else 0.0
        t[i + 1] = data.time
        qpos[i + 1] = data.qpos
        qvel[i + 1] = data.qvel
        if i % CHECK_EVERY == CHECK_EVERY - 1 or i == steps - 1:
            failure = _failure(data, qvel[max(0, i + 2 - CHECK_EVERY) : i + 2], max_speed)
            if failure:
                done = i + 1
                break
    f_motor[:, motor_dof] = gear * ctrl
    mujoco.mj_forward(model, data)
    energy[done] = data.energy
    cut = slice(0, done + 1)
    return Trace(
        actuator,
        dt,
        gear,
        motor_dof,
        t[cut],
        qpos[cut],
        qvel[cut],
        energy[cut],
        ctrl[:done],
        {key: f[:done] for key, f in forces.items()},
        grf[:done],
        warnings_of(data),
        failure,
    )


def _split_constraints(data: mujoco.MjData, nv: int, forces: dict[str, np.ndarray], i: int) -> float:
    """Write J^T f per constraint kind into forces[...][i]; return the ground's normal force."""
    nefc = data.nefc
    jac = data.efc_J[: nefc * nv].reshape(nefc, nv)
    f = data.efc_force[:nefc]
    kinds = data.efc_type[:nefc]
    grf = 0.0
    for row in range(nefc):
        kind = int(kinds[row])
        if kind in _CONTACT_TYPES:
            forces["contact"][i] += jac[row] * f[row]
            grf += f[row]
        elif kind in _LIMIT_TYPES:
            forces["limit"][i] += jac[row] * f[row]
        elif kind in _FRICTION_TYPES:
            forces["friction"][i] += jac[row] * f[row]
    return float(grf)


def _failure(data: mujoco.MjData, qvel: np.ndarray, max_speed: float) -> str:
    """Why the run must stop ("" if it need not), given the velocities of the last steps."""
    speed = np.max(np.abs(qvel))
    if not np.isfinite(speed) or not np.all(np.isfinite(data.qpos)):
        return f"non-finite state at t = {data.time:.4f}"
    if speed > max_speed:
        return f"velocity above {max_speed:g} l0/time at t = {data.time:.4f} (diverged)"
    names = warnings_of(data)
    if names:
        return f"MuJoCo warning at t = {data.time:.4f}: {', '.join(names)}"
    return ""
