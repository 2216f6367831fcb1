"""MuJoCo confirmation of a PEA-versus-SEA comparison made by the optimiser (e.g. a sweep's crossover).

For each optimum at the ends of a bracket, the cost is measured in MuJoCo twice: one open-loop hop from the
optimum's apex state (`replay.replay`, the feed-forward T_m on the clock) and the mean per-hop cost of
`hops` hops under tracking control (`robustness.simulate` with no parameter error). The comparison is
confirmed at a bracket end when the sign of C_PEA - C_SEA measured in MuJoCo is the optimiser's sign.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from mjhop.model.params import COST_FUNCTIONS
from mjhop.solution import Solution


@dataclass(frozen=True)
class MuJoCoCost:
    """One optimum's cost [m0 g l0]: the optimiser's, one open-loop MuJoCo hop, tracking over `hops` hops."""

    name: str
    optimiser: float
    open_loop: float
    tracking: float
    tracking_hops: int  # hops sustained of the requested number
    open_loop_apex_error: float  # relative, first hop


def mujoco_cost(solution: Solution, hops: int = 20, timestep: float = 2e-4) -> MuJoCoCost:
    """The optimum's own cost function measured in MuJoCo (see the module docstring); `timestep` is the
    tracking run's [time units] (1e-3 is too coarse for the costs of some geared PEA optima)."""
    from mjhop.sim.replay import ReplayOptions, replay
    from mjhop.studies import robustness

    one = replay(solution, ReplayOptions(hops=1)).summary()
    runs = robustness.simulate(
        solution, robustness.errors_matrix([{}]), robustness.StudyOptions(mode="tracking", hops=hops, timestep=timestep)
    )
    c = COST_FUNCTIONS.index(solution.problem.cost_fn)
    per_hop = runs.costs[0, :, c]
    tracked = float(np.nanmean(per_hop)) if np.isfinite(per_hop).any() else math.nan
    return MuJoCoCost(
        solution.problem.name,
        solution.cost,
        float(one.get("cost_sim", math.nan)),
        tracked,
        int(runs.hops[0]),
        float(one.get("apex_error", math.nan)),
    )


@dataclass(frozen=True)
class Comparison:
    """PEA against SEA at one design point, by the optimiser and by MuJoCo."""

    label: str
    pea: MuJoCoCost
    sea: MuJoCoCost

    def sign(self, source: str) -> int:
        """+1: SEA cheaper, -1: PEA cheaper, 0: undecided (a missing number)."""
        d = getattr(self.pea, source) - getattr(self.sea, source)
        return 0 if not math.isfinite(d) else int(np.sign(d))

    @property
    def confirmed(self) -> bool:
        """MuJoCo (open loop and tracking) orders PEA and SEA as the optimiser does."""
        want = self.sign("optimiser")
        return want != 0 and self.sign("open_loop") == want and self.sign("tracking") == want

    def to_dict(self) -> dict:
        return {"label": self.label, "pea": asdict(self.pea), "sea": asdict(self.sea), "confirmed": self.confirmed}


def compare_in_mujoco(label: str, pea: Solution, sea: Solution, hops: int = 20) -> Comparison:
    if pea.problem.cost_fn != sea.problem.cost_fn or pea.problem.actuator != "pea" or sea.problem.actuator != "sea":
        raise ValueError(f"compare needs a PEA and a SEA optimum of one cost function: got {pea.name}, {sea.name}")
    return Comparison(label, mujoco_cost(pea, hops), mujoco_cost(sea, hops))
