"""Energy books of a MuJoCo run, from MuJoCo's own per-step data (`mjhop.sim.trace.Trace`).

Over a window of steps, with v the mid-step velocity and F the force MuJoCo applied during the step:

    motor work      sum n T_m qd_motor dt, split into its positive and negative parts
    thermal         sum T_m^2 / K dt (copper loss; not mechanical, so not in the balance)
    damping         -sum F_damper . v dt          spring damping loss
    friction        -sum F_gear_friction . v dt   gear friction loss (callback bias or frictionloss rows)
    impact          -sum F_contact . v dt         contact loss (touchdown, and the soft contact's hysteresis)
    limit_work      sum F_limit . v dt            joint-limit work (0 unless a range is hit)
    delta_energy    change of MuJoCo's potential + kinetic energy (gravity, spring, motion, armature)
    residual        motor work + limit_work - damping - friction - impact - delta_energy

MuJoCo's energy counts neither actuator work nor contact losses; this is why they are summed here. The
residual vanishes for exact bookkeeping; with Euler-type integrators it is O(dt). Energies in m0 g l0.
"""

from __future__ import annotations

import numpy as np

from mjhop.model.costs import EnergyBooks, integrand
from mjhop.model.params import COST_FUNCTIONS
from mjhop.sim.trace import Trace

BOOK_TERMS = ("positive_work", "negative_work", "thermal", "damping", "friction", "impact")


def flows(trace: Trace, K: float) -> dict[str, np.ndarray]:
    """Per-step energies [m0 g l0] (S values each): motor work, thermal loss, and the work done on the hopper
    by damping, gear friction, contact and joint limits (negative where they dissipate)."""
    dt = trace.timestep
    v = trace.mid_velocity()
    f = trace.forces

    def work(force: np.ndarray) -> np.ndarray:
        return np.sum(force * v, axis=1) * dt

    return {
        "motor": work(f["motor"]),
        "thermal": trace.ctrl**2 / K * dt,
        "damping": work(f["damper"]),
        "friction": work((f["actuator"] - f["motor"]) + f["friction"]),
        "contact": work(f["contact"]),
        "limit": work(f["limit"]),
    }


def books(trace: Trace, K: float, start: int = 0, stop: int | None = None) -> EnergyBooks:
    """Books over steps [start, stop) of `trace`; K the motor constant [m0 g l0 time / rad^2]."""
    stop = trace.steps if stop is None else stop
    w = {key: value[start:stop] for key, value in flows(trace, K).items()}
    positive = float(np.sum(np.maximum(w["motor"], 0.0)))
    negative = float(np.sum(np.minimum(w["motor"], 0.0)))
    damping, friction, impact = (-float(np.sum(w[key])) for key in ("damping", "friction", "contact"))
    limit = float(np.sum(w["limit"]))
    energy = trace.energy.sum(axis=1)
    delta = float(energy[stop] - energy[start])
    return EnergyBooks.from_integrals(
        positive_work=positive,
        negative_work=negative,
        thermal=float(np.sum(w["thermal"])),
        damping=damping,
        friction=friction,
        impact=impact,
        limit_work=limit,
        delta_energy=delta,
    )


def costs(trace: Trace, K: float, start: int = 0, stop: int | None = None) -> dict[str, float]:
    """The exact (unsmoothed) C_mech, C_therm, C_el of steps [start, stop), from the simulated T_m, omega_m."""
    window = slice(start, trace.steps if stop is None else stop)
    torque = trace.ctrl[window]
    mech = torque * trace.motor_speed()[window]
    therm = torque**2 / K
    return {
        name: float(np.sum(integrand(name, mech, therm, smoothed=False)) * trace.timestep) for name in COST_FUNCTIONS
    }


def books_against_optimiser(sim: EnergyBooks, opt: EnergyBooks) -> dict[str, dict[str, float]]:
    """Each book term next to the optimiser's; `error` is (sim - opt) relative to the optimiser's input."""
    scale = opt.positive_work if opt.positive_work > 0 else 1.0
    return {
        term: {
            "sim": getattr(sim, term),
            "opt": getattr(opt, term),
            "error": (getattr(sim, term) - getattr(opt, term)) / scale,
        }
        for term in BOOK_TERMS
    }
