"""A hop as data: the collocation grid, a phase's states on it, and the trajectory a guess provides and a
solution returns (the values that cross from the transcription to the solution files and back)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mjhop.model.params import ParameterError

DEGREE = 3  # Radau collocation points per interval


@dataclass(frozen=True)
class Grid:
    """Mesh intervals per phase (flight down, stance, flight up) and the Radau degree."""

    intervals: tuple[int, int, int] = (30, 25, 30)
    degree: int = DEGREE

    def __post_init__(self) -> None:
        if len(self.intervals) != 3 or min(self.intervals) < 2:
            raise ParameterError(f"Grid.intervals = {self.intervals}: need three phases of at least 2 intervals")


@dataclass(frozen=True)
class PhaseArrays:
    """One phase on its collocation grid: tau in [0, 1] (normalised phase time) and states (m x nx)."""

    tau: np.ndarray
    x: np.ndarray


@dataclass(frozen=True)
class Trajectory:
    """A hop as decision-vector pieces (what a guess provides and a solution returns).

    k [m0 g / l0], n_r [-], durations [time] of the three phases, phases: flight down, stance, flight
    up on normalised time tau, control: (t [time from apex], T_m) samples, linearly interpolated.
    """

    k: float
    n_r: float
    durations: tuple[float, float, float]
    phases: tuple[PhaseArrays, PhaseArrays, PhaseArrays]
    control_t: np.ndarray
    control_T: np.ndarray
    label: str = ""
    meta: dict = field(default_factory=dict, compare=False)
