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

    def same_nlp(self, other: Problem, rtol: float = 1e-9) -> bool:
        """Whether `other` states the same optimisation up to rounding: the same actuator, cost function and
        fixed design, and every parameter equal to `rtol` (relative) but the default k and n_r, which only seed
        guesses of a free design. A hopper converted from SI units differs from its normalised original by
        rounding only, so its problems are the same NLPs."""
        if (self.actuator, self.cost_fn) != (other.actuator, other.cost_fn):
            return False
        if not _close((self.fix_k, self.fix_nr), (other.fix_k, other.fix_nr), rtol):
            return False
        a, b = (p.replace(k=1.0, n_r=1.0).to_dict() for p in (self.params, other.params))
        return _close(a, b, rtol)


def _close(a, b, rtol: float) -> bool:
    """Nested dicts, lists and tuples with equal structure and numbers equal to `rtol`; other values equal."""
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_close(a[k], b[k], rtol) for k in a)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_close(x, y, rtol) for x, y in zip(a, b, strict=True))
    numbers = (int, float)
    if isinstance(a, numbers) and isinstance(b, numbers) and not isinstance(a, bool) and not isinstance(b, bool):
        return math.isclose(a, b, rel_tol=rtol, abs_tol=0.0)
    return a == b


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
