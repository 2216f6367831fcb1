"""The DC motor with gearbox inside MuJoCo, in two forms.

Both drive the hopper's actuator "motor" (gear n, ctrl = T_m [m0 g l0 / rad], clamped to +-T_mmax) and add the
gearbox's Coulomb friction, so that the joint receives T_o = n_l (n_r T_m - s(omega_m) T_f) with
omega_m = n qd [rad / time] (qd the velocity of l for PEA, of u for SEA):

"callback"  exactly the optimiser's smoothed model, s(w) = tanh(alpha w / 2): the actuator's bias (user type,
            set by `mjhop.sim.mjcf`) is a Python `mjcb_act_bias` callback returning -s(omega_m) T_f / n_r (times
            the gear n: -n_l s T_f).
            Callbacks are process-global: `installed()` puts it in place for a block and always removes it.
            MuJoCo integrates the callback's force explicitly; the smoothed sign is as stiff as a damper of
            n_l T_f alpha n / 2, so `stable_timestep` bounds the time step.
"native"    no Python in the loop (runs under `mujoco.rollout` and `mujoco.batch`): a plain motor and the
            friction as the motor joint's `frictionloss` n_l T_f (set by `mjhop.sim.mjcf`), MuJoCo's implicit
            Coulomb constraint (it can stick, the smoothed model creeps). A `dcmotor` with input="ff" is
            bit-identical to the plain motor (MUJOCO_NOTES.md), so the plain motor is used.

Frictionless transmissions (T_f = 0) need neither the callback nor frictionloss; both forms are then the same
model.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import replace

import mujoco

from mjhop.model.dynamics import PAPER_ALPHA
from mjhop.model.params import HopperParams, check_choice
from mjhop.sim import mjcf

FORMS = ("callback", "native")


class CallbackInstalledError(RuntimeError):
    """An actuator callback is already installed (they are process-global)."""


def needs_callback(params: HopperParams, form: str) -> bool:
    return form == "callback" and params.T_f > 0.0


def friction_bias(params: HopperParams, alpha: float = PAPER_ALPHA):
    """The `mjcb_act_bias` callable: actuator-space friction -tanh(alpha omega_m / 2) T_f / n_r."""
    scale = params.T_f / params.n_r
    half_alpha = alpha / 2.0

    def bias(model: mujoco.MjModel, data: mujoco.MjData, actuator_id: int) -> float:
        return -scale * math.tanh(half_alpha * data.actuator_velocity[actuator_id])

    return bias


@contextmanager
def installed(params: HopperParams, form: str, alpha: float = PAPER_ALPHA) -> Iterator[None]:
    """Install the friction callback for the block (a no-op for the native form or no friction).

    Do not compile other models inside the block: MuJoCo calls the process-global callback there too.
    """
    check_choice("actuation", form, FORMS)
    if not needs_callback(params, form):
        yield
        return
    if mujoco.get_mjcb_act_bias() is not None:
        raise CallbackInstalledError("an actuator bias callback is already installed; nest replays, not callbacks")
    mujoco.set_mjcb_act_bias(friction_bias(params, alpha))
    try:
        yield
    finally:
        mujoco.set_mjcb_act_bias(None)


def friction_time_constant(params: HopperParams, alpha: float = PAPER_ALPHA) -> float:
    """j_o / c [time], c = n_l T_f alpha n / 2 the smoothed friction's slope as a joint damper (inf if none).

    j_o is the least inertia the motor joint can have, so this bounds the explicit friction's time scale.
    It reduces to 2 j_rot eps_max / (T_mmax (1 - eps_max) alpha): independent of n.
    """
    if params.T_f == 0.0:
        return math.inf
    slope = params.friction_force * alpha * params.n / 2.0
    return params.j_o / slope


def stable_timestep(params: HopperParams, form: str, base: float, alpha: float = PAPER_ALPHA) -> float:
    """The time step to simulate `form` with: `base`, or less where the explicit callback friction needs it.

    A fifth of the friction time constant keeps the explicit friction accurate (stability needs half of 2x).
    """
    if not needs_callback(params, form):
        return base
    return min(base, 0.2 * friction_time_constant(params, alpha))


def stable_model(
    actuator: str, params: HopperParams, form: str, options: mjcf.SimOptions | None = None, alpha: float = PAPER_ALPHA
) -> mujoco.MjModel:
    """The hopper compiled with gear friction in `form`, at `stable_timestep` (<= options.timestep).

    Compile before entering `installed()`: a model must never be compiled with a callback in place.
    """
    check_choice("actuation", form, FORMS)
    opt = options or mjcf.SimOptions()
    dt = stable_timestep(params, form, opt.timestep, alpha)
    return mjcf.build_model(actuator, params, replace(opt, timestep=dt), friction=form)
