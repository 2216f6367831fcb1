"""Cost integrands (MODEL.md section 5) and the energy books of one hop.

Integrands, per unit time, from the motor torque T_m [m0 g l0 / rad] and speed omega_m [rad / time]:

    C_mech  = int max(T_m omega_m, 0) dt            positive mechanical motor work
    C_therm = int T_m^2 / K dt                      thermal (copper) loss
    C_el    = int max(T_m omega_m + T_m^2 / K, 0) dt positive electrical work (no regeneration)

`smoothed=True` uses the paper's sigma log(1 + exp(x / sigma)) for max(x, 0) (as optimised);
`smoothed=False` the exact max. Energies are in m0 g l0.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from mjhop.model.dynamics import PAPER_SIGMA
from mjhop.model.params import COST_FUNCTIONS, check_choice


def softplus(x: np.ndarray, sigma: float) -> np.ndarray:
    """sigma log(1 + exp(x / sigma)), overflow-free; tends to max(x, 0) as sigma -> 0."""
    x = np.asarray(x, dtype=float)
    return np.maximum(x, 0.0) + sigma * np.log1p(np.exp(-np.abs(x) / sigma))


def integrand(
    cost_fn: str, mech_power: np.ndarray, thermal_power: np.ndarray, *, smoothed: bool, sigma: float = PAPER_SIGMA
) -> np.ndarray:
    """Instantaneous cost rate [m0 g l0 / time] of one cost function from the motor's powers."""
    check_choice("cost function", cost_fn, COST_FUNCTIONS)
    pos = (lambda x: softplus(x, sigma)) if smoothed else (lambda x: np.maximum(x, 0.0))
    if cost_fn == "mech":
        return pos(mech_power)
    if cost_fn == "therm":
        return np.asarray(thermal_power, dtype=float)
    return pos(np.asarray(mech_power) + np.asarray(thermal_power))


@dataclass(frozen=True)
class EnergyBooks:
    """Energy books of one hop, or of one window of a simulated run [m0 g l0]: what the motor put in and where
    it went, in one type for the optimiser's model and for MuJoCo's, so the two are compared term by term.

    positive_work, negative_work: int max(P, 0), int min(P, 0) of the motor's mechanical power;
    thermal: int T_m^2/K; damping: spring damper loss; friction: gear friction loss; impact: touchdown loss
    (0.5 m_eff v_foot^2 in the model, the contact's dissipation in MuJoCo); limit_work: work of joint
    limits (none in the model); delta_energy: the stored energy's change over the window (0 on a periodic
    orbit); residual: net motor work + limit_work - (damping + friction + impact) - delta_energy, which
    closes to 0 when the books are complete; residual_rel: residual / positive_work.
    """

    positive_work: float
    negative_work: float
    thermal: float
    damping: float
    friction: float
    impact: float
    limit_work: float
    delta_energy: float
    residual: float
    residual_rel: float

    @classmethod
    def from_integrals(
        cls, *, positive_work, negative_work, thermal, damping, friction, impact, limit_work=0.0, delta_energy=0.0
    ) -> EnergyBooks:
        """The books of these integrals, with the residual they leave."""
        residual = positive_work + negative_work + limit_work - damping - friction - impact - delta_energy
        return cls(
            float(positive_work),
            float(negative_work),
            float(thermal),
            float(damping),
            float(friction),
            float(impact),
            float(limit_work),
            float(delta_energy),
            float(residual),
            float(residual / positive_work) if positive_work > 0 else float("nan"),
        )

    def losses(self) -> dict[str, float]:
        """The mechanical losses that the motor's net work pays for, and their shares."""
        total = self.damping + self.friction + self.impact
        return {
            name: getattr(self, name) / total if total > 0 else float("nan")
            for name in ("damping", "friction", "impact")
        }

    def to_dict(self) -> dict[str, float]:
        return asdict(self)
