"""The statement of one optimal hop: actuator, cost function, parameters, and what is held fixed."""

from __future__ import annotations

import math
from dataclasses import dataclass

from mjhop.model.params import (
    ACTUATORS,
    COST_FUNCTIONS,
    TRANSMISSIONS,
    HopperParams,
    ParameterError,
    check_choice,
    transmission,
)


@dataclass(frozen=True)
class Problem:
    """Minimise `cost_fn` for `actuator` with parameters `params` (its k and n_r are only defaults).

    fix_k [m0 g / l0] and fix_nr [-] hold the design at given values; None leaves it free.
    """

    actuator: str
    cost_fn: str
    params: HopperParams
    fix_k: float | None = None
    fix_nr: float | None = None

    def __post_init__(self) -> None:
        check_choice("actuator", self.actuator, ACTUATORS)
        check_choice("cost function", self.cost_fn, COST_FUNCTIONS)
        bd = self.params.bounds
        for name, value, (lo, hi) in (("fix_k", self.fix_k, bd.k), ("fix_nr", self.fix_nr, bd.n_r)):
            if value is not None and not (math.isfinite(value) and lo <= value <= hi):
                raise ParameterError(f"{name} = {value!r} is outside its allowed range [{lo:g}, {hi:g}]")

    @property
    def transmission(self) -> str:
        return self.params.transmission.name

    @property
    def name(self) -> str:
        """File stem: <transmission>-<actuator>-<cost>, with a suffix when the design is fixed."""
        stem = f"{self.transmission}-{self.actuator}-{self.cost_fn}"
        if self.fix_k is not None:
            stem += f"-k{self.fix_k:g}"
        if self.fix_nr is not None:
            stem += f"-nr{self.fix_nr:g}"
        return stem

    @property
    def is_fixed(self) -> bool:
        return self.fix_k is not None or self.fix_nr is not None


def make_problem(
    actuator: str,
    cost_fn: str,
    transmission_name: str,
    *,
    fix_k: float | None = None,
    fix_nr: float | None = None,
    params: HopperParams | None = None,
) -> Problem:
    """A problem by names (validated), with Table 1 parameters unless `params` is given."""
    base = params or HopperParams()
    return Problem(actuator, cost_fn, base.replace(transmission=transmission(transmission_name)), fix_k, fix_nr)


def all_problems(params: HopperParams | None = None) -> list[Problem]:
    """The paper's 18 problems: 3 transmissions x 2 actuators x 3 cost functions."""
    return [make_problem(a, c, t, params=params) for t in TRANSMISSIONS for a in ACTUATORS for c in COST_FUNCTIONS]
