"""Identify a built hopper from its own motion: its parameters' relative errors against the optimum's design.

A recording is one run of `mjhop.sim.batch` under the LQR, chunk by chunk: the state at each chunk's start and
the motor's input over the chunk (ctrl per step, and the feedback gains on the motor coordinate that the
batch puts into MuJoCo's affine actuator bias). For candidate errors e, the hopper is the batch's model
built from `batch.perturbed_params` (the model a run with errors e simulates, as `tests/test_batch.py` checks);
from each recorded chunk start, under the recorded input, it runs the chunk's steps, and the residual is its
miss of the recorded next chunk's starting velocity per unit of time, weighted by each dof's mass (a
generalised force [m0 g]). Starting every chunk from the recorded state keeps each residual local: the fit sees
the dynamics of a few steps, not the drift of a simulated trajectory, and needs no contact timing to line up.
The steps are MuJoCo's own, the implicit integration of the motor's velocity feedback included (why the gains
are recorded and not only the force), so the hopper's own errors make the residual vanish to round-off.
`mujoco.minimize.least_squares` (Levenberg-Marquardt, finite differences) fits the errors on IDENTIFIED that
the motion excites; an error that moves no recorded chunk (gear friction of an optimum without a gearbox,
n_r = 1) is left at 0 and said to be so.

The measurement is the full state, as the study's LQR is given it; without noise by default: what
identification reaches at its best. A `Sensor` adds white noise to the recorded states the fit sees (the
run itself, and the LQR in it, see the true state), to measure how fast that best degrades.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import mujoco
import numpy as np
from mujoco import minimize

from mjhop.executor import local_jobs
from mjhop.model.params import ParameterError
from mjhop.sim import batch, control
from mjhop.sim.batch import PARAMETERS, Runs, StudyOptions, simulate
from mjhop.sim.mjcf import SimOptions
from mjhop.solution import Solution

IDENTIFIED = ("k", "zeta", "m1", "m2", "j_rot", "T_f")
"""The dynamics' parameters a recording identifies (`batch.PARAMETERS`' errors on the hopper itself)."""

EXCITED = 1e-6  # an error moves the motion when its residual's change is above this share of the largest's
PROBE = 0.05  # the relative error at which each parameter's effect on the residual is measured
BOUNDS = (-0.5, 1.0)  # the errors searched [-]: far beyond any design error a study draws (5 %)


@dataclass(frozen=True)
class Recording:
    """One run, chunk by chunk: state (C + 1, 2 nq) at each chunk's start in the flight layout of the batch's
    model (qpos, qvel), and over chunk c: ctrl (C, steps) [m0 g l0 / rad] and the actuator's affine bias
    biasprm (C, 3); `options` the study options it was run under (its model, time step and chunk)."""

    state: np.ndarray
    ctrl: np.ndarray
    biasprm: np.ndarray
    options: StudyOptions


@dataclass(frozen=True)
class Identified:
    """The fitted relative errors on `batch.PARAMETERS` (0 where not identified) [-], the parameters the
    motion excites and so were fitted, the residual's root mean square at the fit and before it (no errors)
    [m0 g], and the fit's iterations."""

    errors: np.ndarray
    identified: tuple[str, ...]
    residual_rms: float
    nominal_rms: float
    iterations: int


@dataclass(frozen=True)
class Sensor:
    """White normal noise on a recording's states as the fit sees them: standard deviations on every
    position [l0] and every velocity [l0 / time] (the MuJoCo flight layout's qpos and qvel), drawn from the
    stream (seed, stream) so that each draw of a study gets noise of its own, the same on every rerun."""

    position_sd: float
    velocity_sd: float
    seed: int = 0
    stream: int = 0

    def __post_init__(self) -> None:
        if not (self.position_sd >= 0 and self.velocity_sd >= 0):
            raise ParameterError(
                f"sensor noise {self.position_sd}, {self.velocity_sd}: standard deviations must be >= 0"
            )

    def measure(self, recording: Recording) -> Recording:
        """The recording with its states as this sensor reads them (ctrl and gains are the controller's own)."""
        rng = np.random.default_rng([self.seed, self.stream])
        state = np.array(recording.state, dtype=float)
        nq = state.shape[1] // 2
        state[:, :nq] += rng.normal(0.0, self.position_sd, state[:, :nq].shape)
        state[:, nq:] += rng.normal(0.0, self.velocity_sd, state[:, nq:].shape)
        return replace(recording, state=state)


def record(solution: Solution, errors: np.ndarray, options: StudyOptions) -> tuple[Runs, Recording]:
    """Run the hopper of one row of relative `errors` (on PARAMETERS) for options.hops hops under the study's
    LQR (`batch.lqr_law`), and keep its chunks."""
    if options.mode != "lqr":
        raise ParameterError(f"record runs the LQR: give StudyOptions(mode='lqr'), not {options.mode!r}")
    errors = np.atleast_2d(np.asarray(errors, dtype=float))
    if errors.shape != (1, len(PARAMETERS)):
        raise ParameterError(f"record runs one hopper: give one row of {len(PARAMETERS)} errors, not {errors.shape}")
    law = _Recorded(batch.lqr_law(solution, options))
    runs = simulate(solution, errors, replace(options, threads=1), law=law)
    gear = solution.params.n
    bias = np.zeros((len(law.states) - 1, 3))
    bias[:, 1], bias[:, 2] = -np.array(law.kq[:-1]) / gear, -np.array(law.kv[:-1]) / gear
    return runs, Recording(np.array(law.states), np.array(law.ctrl[:-1]), bias, options)


class _Recorded:
    """The study's law, its input kept chunk by chunk (the state it saw, the ctrl and gains it gave)."""

    def __init__(self, law) -> None:
        self._law = law
        self.states: list[np.ndarray] = []
        self.ctrl: list[np.ndarray] = []
        self.kq: list[float] = []
        self.kv: list[float] = []

    def __getattr__(self, name: str):
        return getattr(self._law, name)

    def control(self, phase, tau, x, correction):
        ctrl, kq, kv = self._law.control(phase, tau, x, correction)
        self.states.append(np.array(x[0]))
        self.ctrl.append(np.array(ctrl[0]))
        self.kq.append(float(np.asarray(kq).ravel()[0]))
        self.kv.append(float(np.asarray(kv).ravel()[0]))
        return ctrl, kq, kv


def identify(solution: Solution, recording: Recording) -> Identified:
    """The errors of the hopper that made `recording`, against `solution`'s design (module doc)."""
    fit = _Chunks(solution, recording)
    excited = fit.excited()
    if not excited:
        raise ParameterError("the recording moves none of the hopper's parameters: record at least one hop")
    x0 = np.zeros(len(excited))
    lower, upper = np.full(len(excited), BOUNDS[0]), np.full(len(excited), BOUNDS[1])
    x, trace = minimize.least_squares(
        x0, lambda x: fit.residual(excited, x), bounds=(lower, upper), eps=1e-4, verbose=0
    )
    errors = np.zeros(len(PARAMETERS))
    errors[[PARAMETERS.index(name) for name in excited]] = x
    return Identified(errors, excited, fit.rms(excited, x), fit.rms(excited, x0), len(trace))


class _Chunks:
    """The residual of the module doc over a recording's chunks."""

    def __init__(self, solution: Solution, recording: Recording) -> None:
        self.solution = solution
        self.sim = SimOptions(timestep=recording.options.timestep)
        self.model = self._model({})
        nq = self.model.nq
        self.start, self.end_v = recording.state[:-1], recording.state[1:, nq:]
        self.ctrl, self.bias = recording.ctrl, recording.biasprm
        self.span = recording.ctrl.shape[1] * self.model.opt.timestep  # [time] per chunk
        self.threads = recording.options.threads or local_jobs()
        self.weight = _mass_diagonal(self.model)

    def residual(self, names: tuple[str, ...], x: np.ndarray) -> np.ndarray:
        """Residuals (chunks x nv, columns of x), x (len(names), columns) or (len(names),)."""
        x = np.asarray(x, dtype=float).reshape(len(names), -1)
        return np.stack([self._one(dict(zip(names, column, strict=True))) for column in x.T], axis=1)

    def rms(self, names: tuple[str, ...], x: np.ndarray) -> float:
        return float(np.sqrt(np.mean(self.residual(names, x) ** 2)))

    def excited(self) -> tuple[str, ...]:
        """The parameters of IDENTIFIED whose PROBE error moves the residual (EXCITED)."""
        base = self._one({})
        effect = {name: float(np.linalg.norm(self._one({name: PROBE}) - base)) for name in IDENTIFIED}
        largest = max(effect.values())
        return tuple(name for name in IDENTIFIED if largest > 0 and effect[name] > EXCITED * largest)

    def _model(self, errors: dict[str, float]) -> mujoco.MjModel:
        """The LQR's batch model (no PD in the actuator) of the hopper with these errors."""
        row = np.array([errors.get(name, 0.0) for name in PARAMETERS])
        params = batch.perturbed_params(self.solution.params, row)
        return control.batch_model(self.solution.problem.actuator, params, control.OPEN_LOOP, self.sim)

    def _one(self, errors: dict[str, float]) -> np.ndarray:
        n, nq = len(self.start), self.model.nq
        b = mujoco.batch.Batch(self._model(errors), nsim=n, nthread=min(self.threads, n))
        b.expand("actuator_biasprm")[:, 0, :3] = self.bias
        b.bind("qpos")[:], b.bind("qvel")[:] = self.start[:, :nq], self.start[:, nq:]
        rec = b.rollout(self.ctrl.shape[1], control=self.ctrl[..., None], record=("qvel",))
        return ((rec["qvel"][:, -1, :] - self.end_v) / self.span * self.weight).ravel()


def _mass_diagonal(model: mujoco.MjModel) -> np.ndarray:
    """The diagonal of the joint-space mass matrix at the model's reference configuration [m0]."""
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, full)
    return np.diag(full).copy()
