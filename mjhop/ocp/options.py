"""How hard and how finely the search solves: the IPOPT settings, budgets and continuation schedules of one
solve (`SolverOptions`), and the linear solvers IPOPT can use here."""

from __future__ import annotations

from dataclasses import dataclass, replace

import casadi as ca
import numpy as np

from mjhop.model.dynamics import PAPER_ALPHA, PAPER_SIGMA
from mjhop.model.params import ACTUATORS, ParameterError
from mjhop.model.trajectory import Grid
from mjhop.solution import Status

LINEAR_SOLVERS = ("mumps", "spral", "ma27", "ma57", "ma77", "ma86", "ma97", "pardiso", "pardisomkl")
"""IPOPT's sparse linear solvers. The casadi wheel ships mumps and spral; on the knee polish spral took about
3x mumps's time per iteration, so mumps is the default. The HSL ones (ma27-ma97) are loaded at run time from
libhsl.so on the library path (not redistributable, so not installed here; about half of a coarse IPOPT
iteration is MUMPS's factorisation, see BENCHMARKS.md)."""


def check_linear_solver(name: str) -> None:
    """Raise ValueError unless IPOPT can use the linear solver `name` (one of LINEAR_SOLVERS, as
    `SolverOptions` checks) here: it solves a two-variable NLP with it, since a solver IPOPT cannot load fails
    every solve with Invalid_Option and the study would fail whole."""
    x = ca.SX.sym("x", 2)
    opts = {"ipopt.linear_solver": name, "ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False}
    try:
        probe = ca.nlpsol("probe", "ipopt", {"x": x, "f": ca.sumsqr(x - 1), "g": x[0] + x[1]}, opts)
        probe(x0=[0, 0], lbg=0, ubg=1)
        status = probe.stats()["return_status"]
    except RuntimeError as exc:
        status = str(exc).splitlines()[-1]
    if not Status.of(status).converged:
        raise ParameterError(
            f"linear solver {name!r} is not available to IPOPT here ({status}): the HSL solvers need HSL's "
            "libhsl.so on LD_LIBRARY_PATH, pardiso the Pardiso library; mumps (the default) always works"
        )


@dataclass(frozen=True)
class Budget:
    """What each IPOPT call of one kind of solve may spend, and what a failed continuation stage of it tries next.

    max_iter: IPOPT iterations per call; max_cpu_s: CPU seconds per call (CPU, not wall-clock, time: on a
    loaded machine a wall-clock limit cut the same start short that converges on an idle one; 0: this kind of
    solve is not run, where `SolverOptions` allows that); lbfgs_fallback: a failed stage is restarted once
    more with a limited-memory Hessian (`solver._attempts`); max_splits: a failed continuation step is halved
    from the last solved stage at most this often per solve; max_step_iter: IPOPT iterations of a call of a step
    that may still be halved (None: max_iter), so that where such a call stops does not depend on the machine's
    speed."""

    max_iter: int
    max_cpu_s: float
    lbfgs_fallback: bool = False
    max_splits: int = 0
    max_step_iter: int | None = None

    def __post_init__(self) -> None:
        if (
            self.max_iter < 1
            or not self.max_cpu_s >= 0
            or self.max_splits < 0
            or (self.max_step_iter is not None and self.max_step_iter < 1)
        ):
            raise ParameterError(
                f"Budget(max_iter={self.max_iter!r}, max_cpu_s={self.max_cpu_s!r}, max_splits={self.max_splits!r}, "
                f"max_step_iter={self.max_step_iter!r}): need at least 1 iteration (and step iteration), a CPU-time "
                "limit of 0 s or more and 0 or more splits"
            )

    @property
    def runs(self) -> bool:
        """Whether this kind of solve is run at all (a CPU-time limit above 0 s)."""
        return self.max_cpu_s > 0

    def capped(self, cpu_s: float) -> Budget:
        """The same budget with at most `cpu_s` CPU seconds per call."""
        return replace(self, max_cpu_s=min(self.max_cpu_s, cpu_s))

    def step(self, cpu_s: float) -> Budget:
        """The budget of a warm-started step that may still be halved: at most `cpu_s` CPU seconds and
        `max_step_iter` iterations."""
        capped = self.capped(cpu_s)
        return (
            capped if self.max_step_iter is None else replace(capped, max_iter=min(self.max_iter, self.max_step_iter))
        )


@dataclass(frozen=True)
class SolverOptions:
    """How hard and how finely to search.

    grid / fine_grid: multistart and reporting meshes. The multistart runs `stages` geometric
    continuation steps from (sigma_start, alpha_start) to (sigma, coarse_alpha); the polish on the
    fine grid then raises alpha geometrically to the paper's `alpha` in `polish_stages` steps. The
    coarse grid cannot resolve the alpha = 100 friction sign (it acts as a damper of order 1e4-1e5 at
    zero motor speed), the fine grid can.

    What each kind of solve may spend (`Budget`): `start` (a multistart start: no fallbacks, since a start
    that fails is one of many and each fallback can cost its CPU limit again), `polish` (the fine-grid re-solve
    of a coarse optimum: L-BFGS restart and step halving), `long_polish` (a second, longer polish for a problem
    whose polishes all failed; CPU limit 0: none) and `release` (setting a held design free, `solver.release`;
    CPU limit 0: no release). Within a solve: the first, cold call of a start gets at most `cold_max_cpu_s`,
    a warm-started step that may still be halved at most `step_max_cpu_s` (`solver._attempts`), and no step is
    halved once the solve has used `split_cpu_s`.

    starts: cold starts per problem; polish_candidates: distinct coarse optima re-solved on the fine grid;
    extra_polishes: at most this many more, one at a time, while the best polished cost exceeds the next
    unpolished coarse optimum's by extra_polish_margin (a coarse optimum can be an artefact of the coarse
    grid: frictionless SEA C_mech at apex 1.6 reached 0.204 at k = 1000 on the coarse grid and 1.098 on the
    fine one, from either of its two candidates). mumps_permuting_scaling: MUMPS's permuting scaling, which
    IPOPT computes once per call from the first KKT matrix and which goes stale as the barrier terms change
    within the call (factorisations then delay thousands of pivots). Off everywhere, the whole study ran
    faster and found three optima cheaper but two dearer (BENCHMARKS.md, `mjhop reproduce`), so it stays on,
    but for the polish of the actuators in `unscaled_polish` (PEA by default), which runs without it, on the
    polish budget with each halvable step's calls capped at `unscaled_step_max_iter` iterations. Why PEA: there
    the stale scaling stalls the sharp-friction stages, whose calls run out their CPU limit (in a whole study
    knee PEA C_el's polish took 66 s with the scaling, 6.4 s without it and capped, to the same optimum), and
    the study found the same nine PEA optima with a quarter of the PEA polishes' time; the SEA's
    polishes (its motor sticking and slipping on the knee) reached other optima that way, knee SEA C_therm
    0.607 against 0.604, and stay as they are.

    near_mu_init: IPOPT's initial barrier parameter of a call started from a point near an optimum (a polish's
    first stage, a release, a local refinement). refine_mu_init: the same for the accuracy refinement on
    `refine_grid` (`fallbacks.refine_many`), which starts from an optimum of a coarser mesh interpolated: a
    smaller barrier keeps the iterate at the optimum's active bounds (the torque limit, the motor's stick)
    instead of pushing it into the interior to find its way back. Measured on the accuracy stage of a whole
    study from the same uniform-mesh optima: knee SEA C_therm's refinement took 1211 iterations (25 s) at
    1e-5 against 3003 (58-80 s) at 1e-4, to a cheaper optimum (0.5802 against 0.5822; after the final local
    refinements 0.5777 against 0.5799), ballscrew SEA C_mech's 0.08798 against 0.08801, every other optimum
    the same, the stage 123 s against 200 s. The same barrier on every release moved two other optima to
    dearer ones (frictionless SEA C_mech +1.1 %, ballscrew SEA C_therm +0.2 %), so it is the refinement's only.

    final_release: each final local refinement's IPOPT call (`accuracy.toward_requirement`), where a try that
    stops gives way to the next one; single_release: such a call that is its optimum's only try (an optimum
    within the requirement whose refinement is local), which has none to give way to, so its CPU limit leaves
    room for a slower machine: frictionless SEA C_el's (the 7.7 % that takes its spring to k = 1000) took
    14.4-16.4 CPU s in 413 iterations while the reference solve ran at about 5 ms per iteration
    (`tools/final_tries.py`), and the slowest hour measured ran at 7.42 ms, so the 20 s of the other tries is
    too close.
    """

    grid: Grid = Grid((24, 20, 24))
    fine_grid: Grid = Grid((48, 40, 48))
    stages: int = 12
    sigma_start: float = 0.05
    alpha_start: float = 0.1
    coarse_alpha: float = 10.0
    polish_stages: int = 5
    polish_sigma_stages: int = 4
    sigma: float = PAPER_SIGMA
    alpha: float = PAPER_ALPHA
    start: Budget = Budget(500, 10.0)  # a full run's converged starts took at most 16 s over all 12 stages
    polish: Budget = Budget(800, 15.0, lbfgs_fallback=True, max_splits=10)
    long_polish: Budget = Budget(3000, 0.0, lbfgs_fallback=True, max_splits=10)  # see solver.polish
    release: Budget = Budget(5000, 300.0, lbfgs_fallback=True)  # see solver.release
    cold_max_cpu_s: float = 10.0  # the first, cold call of a start (see _attempts)
    step_max_cpu_s: float = 12.0  # CPU s of a warm-started step that may still be halved (see _attempts)
    split_cpu_s: float = 180.0  # no more halving once a solve has used this much CPU time [s]
    release_siblings: bool = False  # release from siblings' optima too, each held first (see release())
    refine_grid: Grid | None = Grid((72, 60, 72))  # the accuracy refinement's mesh (see refine_many); None: none
    near_mu_init: float = 1e-4  # IPOPT's initial barrier of a call started near an optimum (solver.ipopt_options)
    refine_mu_init: float = 1e-5  # the same for the refinement on refine_grid (fallbacks.refine_many)
    local_refine_rounds: int = 2  # then local refinements where it still misses (see refine_locally_many)
    final_release: Budget = Budget(2000, 20.0)  # each final local refinement (accuracy.toward_requirement)
    single_release: Budget = Budget(2000, 40.0)  # a final local refinement that is its optimum's only try
    final_rounds: int = 6  # rounds of those refinements at most (see accuracy.toward_requirement)
    tol: float = 1e-8
    stage_tol: float | None = None  # IPOPT's tol on every continuation stage but the last (None: tol)
    starts: int = 8
    polish_candidates: int = 2
    extra_polishes: int = 3  # further candidates polished where the polish lost its coarse basin (_rounds)
    extra_polish_margin: float = 0.1
    sharp_alpha_start: float = 10.0
    sharp_min_efficiency: float = 0.8  # odd cold starts take the sharp path only above this eps_max (see _sharp)
    sharp_actuators: tuple[str, ...] = ("pea",)  # and only for these actuators (see _sharp)
    linear_solver: str = "mumps"  # IPOPT's linear solver, one of LINEAR_SOLVERS
    mumps_permuting_scaling: bool = True  # IPOPT's default; see the class doc
    unscaled_polish: tuple[str, ...] = ("pea",)  # actuators polished without the permuting scaling; class doc
    unscaled_step_max_iter: int = 100  # iterations of their polish's halvable steps' calls (`Budget.max_step_iter`)

    def __post_init__(self) -> None:
        if self.local_refine_rounds < 0 or self.final_rounds < 0:
            raise ParameterError(
                f"SolverOptions: local_refine_rounds = {self.local_refine_rounds!r}, final_rounds = "
                f"{self.final_rounds!r}: use 0 or more"
            )
        for name in ("sharp_actuators", "unscaled_polish"):
            if not set(getattr(self, name)) <= set(ACTUATORS):
                raise ParameterError(
                    f"SolverOptions.{name} = {getattr(self, name)!r}: name actuators among {', '.join(ACTUATORS)}"
                )
        if self.unscaled_step_max_iter < 1:
            raise ParameterError(
                f"SolverOptions.unscaled_step_max_iter = {self.unscaled_step_max_iter!r}: use at least 1 iteration"
            )
        if self.starts < 1 or self.stages < 1 or self.polish_stages < 1:
            raise ParameterError("SolverOptions: starts, stages and polish_stages must be at least 1")
        if self.linear_solver not in LINEAR_SOLVERS:
            raise ParameterError(
                f"SolverOptions.linear_solver = {self.linear_solver!r}: use one of {', '.join(LINEAR_SOLVERS)}"
                " (all but mumps and spral need the HSL or Pardiso libraries installed)"
            )
        limits = {
            "start.max_cpu_s": self.start.max_cpu_s,
            "polish.max_cpu_s": self.polish.max_cpu_s,
            "step_max_cpu_s": self.step_max_cpu_s,
            "cold_max_cpu_s": self.cold_max_cpu_s,
        }
        for name, value in limits.items():
            if not value > 0:
                raise ParameterError(f"SolverOptions.{name} = {value!r}: IPOPT needs a CPU-time limit above 0 s")
        if not (self.near_mu_init > 0 and self.refine_mu_init > 0):
            raise ParameterError(
                f"SolverOptions: near_mu_init = {self.near_mu_init!r}, refine_mu_init = {self.refine_mu_init!r}: "
                "IPOPT's initial barrier parameter must be above 0"
            )
        if not self.tol > 0 or (self.stage_tol is not None and not self.stage_tol > 0):
            raise ParameterError(f"SolverOptions: tol = {self.tol!r}, stage_tol = {self.stage_tol!r}: need above 0")
        if not self.split_cpu_s >= 0:
            raise ParameterError(f"SolverOptions.split_cpu_s = {self.split_cpu_s!r}: use 0 (no halving) or more")
        if not 0.0 <= self.sharp_min_efficiency <= 1.0:
            raise ParameterError(
                f"SolverOptions.sharp_min_efficiency = {self.sharp_min_efficiency!r}: a gearbox "
                "efficiency, between 0 (every odd cold start sharp) and 1 (only frictionless ones)"
            )
        if self.extra_polishes < 0 or not self.extra_polish_margin >= 0:
            raise ParameterError("SolverOptions: extra_polishes and extra_polish_margin must be at least 0")

    def schedule(self, *, sharp: bool = False) -> list[tuple[float, float]]:
        """(sigma, alpha) of each multistart continuation stage.

        sharp: start alpha at `sharp_alpha_start` instead of `alpha_start`. The path matters: a gently
        smoothed friction sign steers some problems (ballscrew PEA C_mech) away from the clamping basin,
        a sharp one is harder to converge with much friction (knee). Cold starts alternate the two where the
        friction is small (`_sharp`)."""
        a0 = self.sharp_alpha_start if sharp else self.alpha_start
        return geometric_schedule(
            (self.sigma_start, min(a0, self.coarse_alpha)), (self.sigma, self.coarse_alpha), self.stages
        )

    def polish_schedule(self, *, friction: bool = True) -> list[tuple[float, float]]:
        """(sigma, alpha) of the fine-grid stages: the last `polish_sigma_stages` of the multistart
        schedule again (starting a fine grid at the sharpest sigma lets IPOPT leave the basin: ballscrew
        PEA C_mech went 0.18 -> 0.26), then alpha raised to the paper's value. Without gear friction
        alpha plays no part and the alpha stages are skipped."""
        tail = self.schedule()[-self.polish_sigma_stages :]
        if not friction:
            return tail
        return (
            tail + geometric_schedule((self.sigma, self.coarse_alpha), (self.sigma, self.alpha), self.polish_stages)[1:]
        )


def geometric_schedule(start: tuple[float, float], end: tuple[float, float], n: int) -> list[tuple[float, float]]:
    if n == 1:
        return [end]
    sig = np.geomspace(start[0], end[0], n)
    alp = np.geomspace(start[1], end[1], n)
    return [(float(a), float(b)) for a, b in zip(sig, alp, strict=True)]
