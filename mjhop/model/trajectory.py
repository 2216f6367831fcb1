"""A hop as data: the collocation grid, a phase's states on it, and the trajectory a guess provides and a
solution returns (the values that cross from the transcription to the solution files and back)."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np

from mjhop.model.params import ParameterError

DEGREE = 3  # Radau collocation points per interval


@dataclass(frozen=True)
class Grid:
    """Mesh intervals per phase (flight down, stance, flight up), the Radau degree, and where the mesh is not
    uniform, each phase's interval widths as fractions of the phase (`widths`: three tuples of positive
    numbers summing to 1, one per interval; None: equal intervals)."""

    intervals: tuple[int, int, int] = (30, 25, 30)
    degree: int = DEGREE
    widths: tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]] | None = None

    def __post_init__(self) -> None:
        if len(self.intervals) != 3 or min(self.intervals) < 2:
            raise ParameterError(f"Grid.intervals = {self.intervals}: need three phases of at least 2 intervals")
        if self.widths is None:
            return
        if len(self.widths) != 3 or any(len(w) != n for w, n in zip(self.widths, self.intervals, strict=False)):
            raise ParameterError(f"Grid.widths: need one width per interval of each phase ({self.intervals})")
        for ph, w in enumerate(self.widths):
            if not (min(w) > 0 and abs(sum(w) - 1.0) < 1e-9):
                raise ParameterError(f"Grid.widths[{ph}]: need positive fractions of the phase summing to 1")

    @classmethod
    def with_widths(cls, widths, degree: int = DEGREE) -> Grid:
        """The grid of these interval widths per phase (any positive numbers: each phase's are normalised)."""
        fractions = tuple(tuple(float(v) for v in np.asarray(w, float) / np.sum(w)) for w in widths)
        return cls(tuple(len(w) for w in fractions), degree, fractions)  # type: ignore[arg-type]

    def fractions(self, phase: int) -> np.ndarray:
        """Each interval's width as a fraction of the phase's duration."""
        n = self.intervals[phase]
        return np.full(n, 1.0 / n) if self.widths is None else np.asarray(self.widths[phase])

    def nodes(self, phase: int) -> np.ndarray:
        """The mesh nodes of a phase in normalised time [0, 1] (N + 1)."""
        nodes = np.concatenate([[0.0], np.cumsum(self.fractions(phase))])
        nodes[-1] = 1.0
        return nodes


class Step(StrEnum):
    """How a trajectory was made from what came before it (`Origin`)."""

    GUESS = "guess"  # a cold start's guess, built from a design spec
    WARM = "warm"  # another problem's optimum, adapted as a guess
    CONTINUATION = "continuation"  # a sweep neighbour's optimum, adapted as a guess
    FEASIBLE = "feasible"  # another problem's optimum, standing as a feasible design of this one
    POLISH = "polish"  # a coarse optimum re-solved on the fine grid
    LONG_POLISH = "long-polish"  # the same with the long polish's budget
    RETRY = "retry"  # a previous run's unconverged attempt, tried again
    HOLD = "hold"  # a design re-solved with k and n_r held
    RELEASE = "release"  # a held design set free
    REFINE = "refine"  # an optimum re-solved on the refinement grid


NAMED = frozenset({Step.WARM, Step.CONTINUATION, Step.FEASIBLE})
"""The steps whose source is another problem (or sweep point) by name; the others derive from a parent trajectory."""
DERIVED = frozenset(set(Step) - NAMED - {Step.GUESS})
SHARP = " alpha0=sharp"


@dataclass(frozen=True)
class Origin:
    """Where a trajectory came from, as data: the step that made it, from a named source (a guess spec, another
    problem) or a parent origin (the trajectory it was solved from). `str` gives the label the files carry,
    for example ``polish[warm[knee-sea-el]]``; `parse` reads one back (the label is its only serialisation, so
    files written before this type existed read the same).

    sharp: a guess started on the sharp continuation path (`SolverOptions.schedule`)."""

    step: Step = Step.GUESS
    source: str = ""
    parent: Origin | None = None
    sharp: bool = False

    def __post_init__(self) -> None:
        if (self.parent is not None) != (self.step in DERIVED):
            need = "needs" if self.step in DERIVED else "takes no"
            raise ParameterError(f"Origin: step {self.step.value!r} {need} parent")
        if self.sharp and self.step is not Step.GUESS:
            raise ParameterError("Origin: only a guess takes the sharp path")

    def then(self, step: Step) -> Origin:
        """The origin of a trajectory solved from this one by `step` (one of DERIVED)."""
        return Origin(step, parent=self)

    def with_sharp(self) -> Origin:
        return Origin(self.step, self.source, self.parent, sharp=True)

    @property
    def root(self) -> Origin:
        """The first origin of the chain (the guess or the named source it all started from)."""
        return self if self.parent is None else self.parent.root

    def __str__(self) -> str:
        if self.step is Step.GUESS:
            return self.source + (SHARP if self.sharp else "")
        inner = self.source if self.step in NAMED else str(self.parent)
        return f"{self.step.value}[{inner}]"

    @classmethod
    def parse(cls, label: str) -> Origin:
        """The origin a label (`str(origin)`) names; a label that is no step's is a guess's."""
        head, bracket, rest = label.partition("[")
        if bracket and label.endswith("]") and head in Step._value2member_map_ and head != Step.GUESS:
            step, inner = Step(head), rest[:-1]
            return cls(step, source=inner) if step in NAMED else cls(step, parent=cls.parse(inner))
        if label.endswith(SHARP):
            return cls(Step.GUESS, label[: -len(SHARP)], sharp=True)
        return cls(Step.GUESS, label)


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
    origin: Origin = Origin()
    meta: dict = field(default_factory=dict, compare=False)

    @property
    def label(self) -> str:
        """Where the trajectory came from, in words (`Origin`)."""
        return str(self.origin)
