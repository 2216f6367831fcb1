"""The longest MuJoCo time step a hopper design allows: where MuJoCo's explicit integration of a force diverges.

MuJoCo integrates a tendon's damping explicitly where the tendon spans two branches of the kinematic tree (from
4.2; its changelog), and the SEA spring l - u joins the foot to the motor side, two children of the body
(`mjhop.sim.mjcf`). In flight the pair is a damped oscillator on l - u with the reduced mass
mu = j_o m2 / (j_o + m2), omega = sqrt(k / mu) and damping ratio z = b / (2 sqrt(k mu)), and MuJoCo's
semi-implicit Euler step is stable while omega dt < 2 (sqrt(1 + z^2) - z). A design with little gearing leaves
the motor side light (n = 1: j_o = j_rot, a limit of 4e-5 at k 30, zeta 0.3), while the paper's SEA optima
(n 320-930) allow 0.017 and more. The PEA spring acts on one joint (l), whose damping MuJoCo's implicit
integrators treat implicitly.
"""

from __future__ import annotations

import math

from mjhop.model.params import HopperParams, ParameterError


def spring_step_limit(actuator: str, params: HopperParams) -> float:
    """The longest stable time step [time] of the SEA spring's damping under MuJoCo's Euler and implicit
    integrators (module docstring); inf for PEA."""
    if actuator != "sea":
        return math.inf
    mu = params.j_o * params.m2 / (params.j_o + params.m2)
    omega = math.sqrt(params.k / mu)
    z = params.b / (2.0 * math.sqrt(params.k * mu))
    return 2.0 * (math.sqrt(1.0 + z * z) - z) / omega


def check_step(actuator: str, params: HopperParams, timestep: float, integrator: str = "implicitfast") -> None:
    """Raise ParameterError where `timestep` [time] exceeds `spring_step_limit` (rk4, whose stable step is
    longer, is not checked), naming the limit and how to stay under it."""
    limit = spring_step_limit(actuator, params)
    if integrator != "rk4" and timestep > limit:
        raise ParameterError(
            f"time step {timestep:g} is above {limit:.3g}, where MuJoCo's explicit integration of the SEA spring's "
            f"damping diverges for this design (motor-side inertia j_o = n^2 j_rot = {params.j_o:.3g}, "
            f"k = {params.k:g}): use a time step below {limit:.3g}, or more gearing"
        )
