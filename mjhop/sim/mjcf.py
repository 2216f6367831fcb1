"""MuJoCo models of the hoppers, built with `mujoco.MjSpec` from the one HopperParams object.

Frames and coordinates (normalised units; MuJoCo's gravity is g along -z):
    joint "y": vertical slider of the main body (mass m1); qpos = body height y [l0]
    joint "l": leg slider, axis -z, ref = l0, so qpos = leg length l and the foot (mass m2) is at y - l
    joint "u": SEA only, the motor-side spring end (body of negligible mass, armature j_o)
    tendon "spring": fixed tendon l (PEA) or l - u (SEA), stiffness k, rest length l0, damping b,
                     so its force is k (l0 - l) - b ld (PEA) or k (u + l0 - l) + b (ud - ld) (SEA)
    actuator "motor": on l (PEA) or u (SEA) with gear n, ctrl = T_m [m0 g l0 / rad], so the force on
                      the joint is n T_m; the reflected rotor inertia j_o = n^2 j_rot is the joint's
                      armature.
    gear friction     n_l T_f on the motor joint, in one of FRICTION_FORMS:
                      "native"   the joint's frictionloss, MuJoCo's implicit Coulomb constraint (the default:
                                 a written MJCF file needs no Python to be faithful)
                      "callback" the actuator's bias is user-defined: `mjhop.sim.actuation` installs the
                                 optimiser's smoothed friction as the `mjcb_act_bias` callback
                      "none"     no gear friction (for checks of the mechanics alone)
The foot is a sphere whose lowest point is the foot point; contact is tuned to be nearly plastic.

MJCF text (`MjSpec.to_xml()`) keeps 6 significant digits of every number: files are for looking at and
sharing; simulations that must match an optimum build the model in memory with `build_model`.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from mjhop.model.dynamics import LAYOUTS
from mjhop.model.params import ACTUATORS, HopperParams, ParameterError, check_choice
from mjhop.sim.steplimits import check_step

FOOT_RADIUS = 0.02  # [l0]; the sphere is offset so its lowest point is the foot point
MOTOR_BODY_MASS = 1e-9  # [m0] MuJoCo needs a mass on a moving body; armature carries the inertia
CONTACT_SOLREF = (0.001, 5.0)  # time constant [time], damping ratio: overdamped, so touchdown is plastic
CONTACT_SOLIMP = (0.99, 0.99, 0.001, 0.5, 2.0)
FRICTION_FORMS = ("native", "callback", "none")


@dataclass(frozen=True)
class SimOptions:
    """timestep [time], integrator name, contact solref/solimp."""

    timestep: float = 1e-4
    integrator: str = "implicitfast"
    solref: tuple[float, float] = CONTACT_SOLREF
    solimp: tuple[float, ...] = CONTACT_SOLIMP

    def __post_init__(self) -> None:
        if not 0 < self.timestep <= 0.01:
            raise ParameterError(f"SimOptions.timestep = {self.timestep!r} must be in (0, 0.01] time units")
        if self.integrator not in ("euler", "implicitfast", "implicit", "rk4"):
            raise ParameterError(f"SimOptions.integrator {self.integrator!r}: use euler, implicitfast, implicit or rk4")


def build_spec(
    actuator: str,
    params: HopperParams,
    options: SimOptions | None = None,
    *,
    scene: bool = True,
    friction: str = "native",
) -> mujoco.MjSpec:
    """The hopper as an MjSpec (floor and light included when `scene`; gear friction in `friction`). Raises
    ParameterError where the time step is above the design's `steplimits.spring_step_limit`: MuJoCo's step
    would diverge silently."""
    check_choice("actuator", actuator, ACTUATORS)
    check_choice("gear friction", friction, FRICTION_FORMS)
    opt = options or SimOptions()
    check_step(actuator, params, opt.timestep, opt.integrator)
    spec = mujoco.MjSpec()
    spec.modelname = f"hopper_{actuator}"
    spec.option.timestep = opt.timestep
    spec.option.gravity = [0.0, 0.0, -params.g]
    spec.option.integrator = {
        "euler": mujoco.mjtIntegrator.mjINT_EULER,
        "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
        "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
        "rk4": mujoco.mjtIntegrator.mjINT_RK4,
    }[opt.integrator]
    spec.option.enableflags |= mujoco.mjtEnableBit.mjENBL_ENERGY
    world = spec.worldbody
    if scene:
        world.add_light(name="sun", pos=[0, -2, 4], dir=[0, 0.4, -1])
        world.add_geom(
            name="floor",
            type=mujoco.mjtGeom.mjGEOM_PLANE,
            size=[2, 2, 0.05],
            rgba=[0.8, 0.8, 0.8, 1],
            solref=opt.solref,
            solimp=opt.solimp,
            condim=1,
        )
    lo_l, hi_l = params.bounds.l
    body = world.add_body(name="body", pos=[0, 0, 0])
    body.add_joint(name="y", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, 0, 1])
    body.add_geom(
        name="body_geom",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[0.12, 0.12, 0.06],
        mass=params.m1,
        rgba=[0.2, 0.4, 0.8, 1],
        contype=0,
        conaffinity=0,
    )
    foot = body.add_body(name="foot", pos=[0, 0, -params.l0])
    foot.add_joint(
        name="l",
        type=mujoco.mjtJoint.mjJNT_SLIDE,
        axis=[0, 0, -1],
        ref=params.l0,
        range=[lo_l, hi_l],
        limited=mujoco.mjtLimited.mjLIMITED_TRUE,
        armature=params.j_o if actuator == "pea" else 0.0,
    )
    foot.add_geom(
        name="foot_geom",
        type=mujoco.mjtGeom.mjGEOM_SPHERE,
        size=[FOOT_RADIUS, 0, 0],
        pos=[0, 0, FOOT_RADIUS],
        mass=params.m2,
        rgba=[0.9, 0.3, 0.2, 1],
        solref=opt.solref,
        solimp=opt.solimp,
        condim=1,
    )
    tendon = spec.add_tendon(name="spring", stiffness=params.k, damping=params.b, springlength=[params.l0, params.l0])
    tendon.wrap_joint("l", 1.0)
    if actuator == "sea":
        motor = body.add_body(name="motor", pos=[0, 0, 0])
        motor.add_joint(
            name="u",
            type=mujoco.mjtJoint.mjJNT_SLIDE,
            axis=[0, 0, -1],
            range=list(params.bounds.u),
            limited=mujoco.mjtLimited.mjLIMITED_TRUE,
            armature=params.j_o,
        )
        motor.add_geom(
            name="motor_geom",
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[0.03, 0.03, 0],
            mass=MOTOR_BODY_MASS,
            rgba=[0.3, 0.8, 0.3, 1],
            contype=0,
            conaffinity=0,
        )
        tendon.wrap_joint("u", -1.0)
    spec.add_actuator(
        name="motor",
        target="l" if actuator == "pea" else "u",
        trntype=mujoco.mjtTrn.mjTRN_JOINT,
        gear=[params.n, 0, 0, 0, 0, 0],
        ctrlrange=[-params.T_mmax, params.T_mmax],
        ctrllimited=mujoco.mjtLimited.mjLIMITED_TRUE,
    )
    _add_gear_friction(spec, actuator, params, friction)
    return spec


def _add_gear_friction(spec: mujoco.MjSpec, actuator: str, params: HopperParams, form: str) -> None:
    if form == "none" or params.T_f == 0.0:
        return
    if form == "callback":
        spec.actuator("motor").biastype = mujoco.mjtBias.mjBIAS_USER
        return
    joint = spec.joint("l" if actuator == "pea" else "u")
    joint.frictionloss = params.friction_force
    # The friction constraint's default time constant (0.02) lets the joint creep under sub-threshold load;
    # the smallest MuJoCo allows (2 time steps) makes it a near-ideal Coulomb friction.
    joint.solref_friction = [2.0 * spec.option.timestep, 1.0]


def build_model(
    actuator: str, params: HopperParams, options: SimOptions | None = None, *, friction: str = "native"
) -> mujoco.MjModel:
    """The compiled hopper (see `build_spec`)."""
    return build_spec(actuator, params, options, friction=friction).compile()


def motor_dof(model: mujoco.MjModel) -> int:
    """The dof the motor drives (l for PEA, u for SEA), read from the compiled model."""
    return int(model.jnt_dofadr[model.actuator_trnid[0, 0]])


def set_state(model: mujoco.MjModel, data: mujoco.MjData, actuator: str, x: np.ndarray) -> None:
    """Write a flight-layout state (y, l, yd, ld) or (y, l, u, yd, ld, ud) into MuJoCo's qpos/qvel."""
    nq = LAYOUTS[actuator].nq
    data.qpos[:nq] = x[:nq]
    data.qvel[:nq] = x[nq : 2 * nq]
    mujoco.mj_forward(model, data)


def get_state(data: mujoco.MjData, actuator: str) -> np.ndarray:
    nq = LAYOUTS[actuator].nq
    return np.concatenate([data.qpos[:nq], data.qvel[:nq]])


def model_xml(solution) -> str:
    """The MJCF text of an optimum's hopper (its k and n_r; floor and light included)."""
    return build_spec(solution.problem.actuator, solution.params).to_xml()


def write_models(solutions: dict, directory) -> list:
    """Write <name>.xml for every solution into `directory`; returns the paths, sorted."""
    from pathlib import Path

    from mjhop.fileio import atomic_write_text

    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    paths = []
    for name in sorted(solutions):
        path = directory / f"{name}.xml"
        atomic_write_text(path, model_xml(solutions[name]))
        paths.append(path)
    return paths
