"""Robustness of an optimum to the errors a designer makes: studies of many runs of `mjhop.sim.batch`.

A run is the optimum's hopper with relative parameter errors, under a controller (`mjhop.sim.batch`: the
parameters, the controllers, what a run records). A study is a list of runs:
`one_at_a_time` (a grid per parameter) or `monte_carlo` (seeded, relative normal or uniform errors).

Runs go in chunks through `mujoco.batch` (threads, no Python per simulation per step); each chunk is written
atomically to DIR/chunk-NNNNN.npz with its errors, so an interrupted study resumes without recomputing
finished chunks. The executor is local (chunks in turn, batch threads on every core) or Dask
(`dask.distributed.Client(address)`: one task per chunk); the errors are drawn up front from the seed, so both
give identical results.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np

from mjhop.executor import dask_client
from mjhop.fileio import atomic_write
from mjhop.model.dynamics import LAYOUTS
from mjhop.model.params import COST_FUNCTIONS, ParameterError
from mjhop.sim.batch import MODES, PARAMETERS, TIMESTEP_MAX, Runs, StudyOptions, errors_matrix, simulate
from mjhop.solution import Solution, load
from mjhop.verify.verdicts import ROBUSTNESS


# --- studies -------------------------------------------------------------------------------------------
def one_at_a_time(grids: dict[str, np.ndarray]) -> np.ndarray:
    """One run per value of each parameter's grid, the others nominal."""
    return errors_matrix([{name: float(v)} for name, values in grids.items() for v in values])


def monte_carlo(samples: int, seed: int, spread: dict[str, tuple[str, float]]) -> np.ndarray:
    """`samples` runs with joint errors: spread[name] = ("normal", sd) or ("uniform", half-width), relative."""
    if samples < 1:
        raise ParameterError(f"samples = {samples}: need at least 1")
    rng = np.random.default_rng(seed)
    out = np.zeros((samples, len(PARAMETERS)))
    for name, (kind, width) in sorted(spread.items()):
        if name not in PARAMETERS:
            raise ParameterError(f"unknown parameter {name!r}: use one of {', '.join(PARAMETERS)}")
        if kind not in ("normal", "uniform"):
            raise ParameterError(f"{name}: distribution {kind!r}; use normal or uniform")
        col = rng.normal(0.0, width, samples) if kind == "normal" else rng.uniform(-width, width, samples)
        out[:, PARAMETERS.index(name)] = np.clip(col, -0.9, None)
    return out


DEFAULT_SPREAD = {name: ("normal", 0.05) for name in ("k", "zeta", "m1", "m2", "j_rot", "T_f")}
"""The Monte Carlo's errors on the dynamics. K (the motor constant) is left out: it changes no motion, only
the thermal cost (C_therm scales as 1 / K exactly), so its effect is reported apart (`motor_constant_effect`)."""

MEMORY_SHARE = 0.5  # a study may hold at most this share of the machine's memory in its results


def study_bytes(runs: int, hops: int, actuator: str) -> int:
    """Memory the results of a study hold [bytes]: per run its errors, and per hop its apex, three costs and
    apex state (float64)."""
    nstate = len(LAYOUTS[actuator].flight)
    return 8 * runs * (len(PARAMETERS) + 3 + hops * (1 + 3 + nstate))


def check_study_size(runs: int, hops: int, actuator: str) -> None:
    """Refuse, before anything is allocated, a study whose results would not fit in MEMORY_SHARE of memory."""
    need = study_bytes(runs, hops, actuator)
    have = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    if need > MEMORY_SHARE * have:
        raise ParameterError(
            f"{runs} runs x {hops} hops need about {need / 2**30:.3g} GiB for their results, "
            f"more than {MEMORY_SHARE:.0%} of this machine's {have / 2**30:.3g} GiB: use fewer "
            "runs or hops, or split the study"
        )


_DESIGN_FIELDS = {"k": "k", "zeta": "zeta", "m1": "m1", "m2": "m2", "j_rot": "j_rot", "K": "K", "apex": "apex_height"}


def check_errors(errors: np.ndarray, params, options: StudyOptions) -> None:
    """Refuse errors that give a hopper outside the parameters' own ranges (`HopperParams`; k beyond the design
    bound is a hopper built stiffer, `HopperParams.built_with_k`) or a time step outside StudyOptions' range,
    naming the parameter and the error; checked at each column's extremes."""
    for name, field_name in _DESIGN_FIELDS.items():
        col = errors[:, PARAMETERS.index(name)]
        for e in {float(col.min()), float(col.max())} if len(col) else ():
            value = getattr(params, field_name) * (1.0 + e)
            try:
                params.built_with_k(value) if field_name == "k" else params.replace(**{field_name: value})
            except ParameterError as exc:
                raise ParameterError(f"{name} error {e:+.4g}: {exc}") from None
    col = errors[:, PARAMETERS.index("timestep")]
    if len(col) and not 0 < options.timestep * (1.0 + col.max()) <= TIMESTEP_MAX:
        raise ParameterError(
            f"timestep error {col.max():+.4g}: the time step {options.timestep * (1 + col.max()):.4g} "
            f"is outside (0, {TIMESTEP_MAX:g}] time units"
        )


# --- running ---------------------------------------------------------------------------------------------
def run_study(
    solution_path: str | Path,
    errors: np.ndarray,
    options: StudyOptions,
    out: str | Path | None = None,
    *,
    executor: str = "local",
    address: str | None = None,
    progress: Callable[[str, int, int], None] | None = None,
) -> Runs:
    """Simulate every row of `errors`, in chunks (resumed from `out` when given).

    executor "dask": `address` is a scheduler address ("tcp://host:8786") or a `dask.distributed.Client`.
    """
    solution = load(solution_path)
    check_study_size(len(errors), options.hops, solution.problem.actuator)
    check_errors(errors, solution.params, options)
    key = study_fingerprint(solution, options)
    chunks = [errors[i : i + options.chunk_runs] for i in range(0, len(errors), options.chunk_runs)]
    results: list[Runs | None] = [None] * len(chunks)
    out = Path(out) if out is not None else None
    todo = []
    for i, chunk in enumerate(chunks):
        saved = _load_chunk(out, i, chunk, key) if out else None
        if saved is None:
            todo.append(i)
        results[i] = saved
    done = len(chunks) - len(todo)
    if progress:
        progress("runs", done * options.chunk_runs, len(errors))
    for i, runs in _execute(str(solution_path), [(i, chunks[i]) for i in todo], options, executor, address):
        results[i] = runs
        if out is not None:
            _save_chunk(out, i, runs, key)
        done += 1
        if progress:
            progress("runs", min(done * options.chunk_runs, len(errors)), len(errors))
    return Runs.concat([r for r in results if r is not None])


def _execute(path: str, chunks: list[tuple[int, np.ndarray]], options: StudyOptions, executor: str, address):
    if executor == "local":
        solution = load(path)
        for i, chunk in chunks:
            yield i, simulate(solution, chunk, options)
        return
    if executor != "dask":
        raise ParameterError(f"executor {executor!r}: use local or dask")
    from dask.distributed import as_completed

    client = dask_client(address)
    try:
        futures = {client.submit(_simulate_file, path, chunk, options, pure=False): i for i, chunk in chunks}
        for future in as_completed(futures):
            yield futures[future], future.result()
    finally:
        if isinstance(address, str):
            client.close()


def _simulate_file(path: str, errors: np.ndarray, options: StudyOptions) -> Runs:
    return simulate(load(path), errors, options)


def _chunk_path(out: Path, i: int) -> Path:
    return out / f"chunk-{i:05d}.npz"


def study_fingerprint(solution: Solution, options: StudyOptions) -> str:
    """What a chunk's runs were computed from, besides their errors: the solution's content hash, the mode,
    hops, time step, control update period, gains and weights, and the controller's code
    (`controller_fingerprint`). A saved chunk with another fingerprint (or other errors) is computed again."""
    import hashlib
    import json
    from dataclasses import asdict

    what = {
        "solution": solution.content_sha256(),
        "mode": options.mode,
        "hops": options.hops,
        "timestep": options.timestep,
        "control_steps": options.control_steps,
        "gains": asdict(options.gains),
        "weights": asdict(options.weights),
        "controller": controller_fingerprint(options.mode),
    }
    return hashlib.sha256(json.dumps(what, sort_keys=True).encode()).hexdigest()


SIMULATION_MODULES = ("sim.batch", "sim.runstate", "sim.mjcf", "sim.steplimits", "sim.control")
"""The modules every run's numbers come from, whatever its controller: the batch simulation and its books
(batch, runstate), the MuJoCo model and the time steps it accepts (mjcf, steplimits), the reference and the
model's actuator set-up (control)."""

CONTROLLER_MODULES = {"open-loop": (), "tracking": ("sim.control",), "lqr": ("sim.lqr", "model.dynamics")}
"""The modules whose code is each controller beyond SIMULATION_MODULES (the LQR is designed on the optimiser's
model)."""


def controller_fingerprint(mode: str) -> str:
    """The fingerprint of the code that makes the runs under controller `mode` (SIMULATION_MODULES and
    CONTROLLER_MODULES, `code_fingerprint`) and of MuJoCo's version: a published result records it, so a change
    to the controller's code, to the simulation and books that measure it, or to MuJoCo, shows the result as
    stale."""
    if mode not in MODES:
        raise ParameterError(f"mode {mode!r}: use one of {', '.join(MODES)}")
    return code_fingerprint(mode, _simulator_source(), *_sources(SIMULATION_MODULES + CONTROLLER_MODULES[mode]))


MEASUREMENT_MODULES = ("studies.stability", "model.dynamics", "sim.actuation", "sim.trace")
"""The modules that measure the return maps beyond SIMULATION_MODULES: the maps themselves (stability), the
variational equations' model (dynamics) and the open-loop MuJoCo hop's callback actuation and recording."""


def measurement_fingerprint() -> str:
    """The fingerprint of the code that measures a return map's multipliers (MEASUREMENT_MODULES and
    SIMULATION_MODULES, `code_fingerprint`) and of MuJoCo's version: a published multiplier records it, so a
    change to how the maps are measured, or to MuJoCo, shows every multiplier, and every choice made on one
    (`tuning.WeightTuning`), as stale."""
    return code_fingerprint(_simulator_source(), *_sources(MEASUREMENT_MODULES + SIMULATION_MODULES))


def _sources(modules: tuple[str, ...]) -> list[str]:
    """The source of each of `modules` (names under mjhop, each once, in order), read from disk."""
    import importlib
    import inspect

    return [inspect.getsource(importlib.import_module(f"mjhop.{name}")) for name in dict.fromkeys(modules)]


def _simulator_source() -> str:
    """MuJoCo's version as a line of code, so that the fingerprints count it: a release can move the runs
    without any code of ours changing (4.2 integrates a cross-branch tendon's damping, the SEA spring's,
    explicitly where 4.1 did so partly implicitly)."""
    import mujoco

    return f"mujoco_version = {mujoco.__version__!r}"


def code_fingerprint(*sources: str) -> str:
    """sha256 of Python sources as syntax trees without docstrings: formatting, comments and documentation
    do not count, any change to what the code does does."""
    import ast
    import hashlib

    digest = hashlib.sha256()
    for source in sources:
        tree = ast.parse(source)
        for node in ast.walk(tree):
            body = getattr(node, "body", None)
            if isinstance(body, list):
                node.body = [b for b in body if not _is_docstring(b)] or [ast.Pass()]
        digest.update(ast.dump(tree).encode())
    return digest.hexdigest()


def _is_docstring(node) -> bool:
    import ast

    return isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant) and isinstance(node.value.value, str)


def _save_chunk(out: Path, i: int, runs: Runs, fingerprint: str) -> None:
    out.mkdir(parents=True, exist_ok=True)
    arrays = {f: getattr(runs, f) for f in ("errors", "hops", "apex", "costs", "saturated")}
    arrays.update(steps=np.array(runs.steps), wall_s=np.array(runs.wall_s), fingerprint=np.array(fingerprint))
    atomic_write(_chunk_path(out, i), lambda f: np.savez(f, **arrays))


def _load_chunk(out: Path, i: int, errors: np.ndarray, fingerprint: str) -> Runs | None:
    path = _chunk_path(out, i)
    if not path.exists():
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            if "fingerprint" not in z.files or str(z["fingerprint"]) != fingerprint:
                return None  # computed from another solution or with other settings: recompute
            if z["errors"].shape != errors.shape or not np.array_equal(z["errors"], errors):
                return None  # another study's chunk: recompute
            return Runs(
                z["errors"], z["hops"], z["apex"], z["costs"], z["saturated"], int(z["steps"]), float(z["wall_s"])
            )
    except (OSError, KeyError, ValueError):
        return None  # damaged: recompute


# --- summaries -------------------------------------------------------------------------------------------
ON_TARGET = 0.05  # a run is on target when every apex is within 5 % of the optimum's


STEADY_FROM = 2  # the first hop counted as steady (0-based: hops 3 to H), after the per-hop correction has acted


NOMINAL_TIMESTEP = 2.5e-4
"""[time] The first step of the nominal check's ladder (`resolved_nominal`), a quarter of MONTE_CARLO_TIMESTEP: a
grazing touchdown (the foot arriving nearly at rest, `lqr.touchdown_foot_speed`) is not resolved at 1e-3, where
frictionless-pea-therm's nominal hop (100 hops) under the LQR costs 1.845x the optimiser's, against 1.17x at
5e-4 and 1.05x at 2.5e-4 (ballscrew-pea-mech: 1.035x, 1.013x, 1.004x); one nominal run of 100 hops at this step
takes about 40 s. The Monte Carlo runs at the coarsest step that resolves the hop as well as the nominal check
allows (`monte_carlo_step`). The closed loop's multiplier needs a finer step still
(`stability.CLOSED_LOOP_TIMESTEP`)."""

RESOLUTION = 0.01
"""A time step resolves an optimum's nominal hop when halving it moves the nominal per-hop cost by less than this
share: half the nominal check's 2 % margin (`verdicts.ROBUSTNESS`), so the step's own error cannot decide it.
frictionless-pea-therm (foot at 0.3 % of the body's speed at touchdown) needs the ladder's finer steps: over 100
hops 1.054x at 2.5e-4, 1.016x at 1.25e-4, 1.004x at 6.25e-5."""

MAX_HALVINGS = 4
"""The ladder's finest step is NOMINAL_TIMESTEP / 2**MAX_HALVINGS (1.5625e-5). A stiff LQR on a grazing
touchdown needs the fourth: frictionless-pea-therm at weight scale 50 (20 hops) costs 1.175x, 1.062x, 1.037x and
1.019x the optimiser's at 2.5e-4 down to 3.125e-5, every halving moving it by more than RESOLUTION."""
RESOLUTION_HOPS = 20
"""Hops of the ladder's runs: the nominal hop under the LQR repeats itself hop after hop (its apex within 0.05 %
from hop 3 on), so 20 hops give its per-hop cost at a fifth of the 100-hop check's time."""


def resolved_nominal(solution: Solution, options: StudyOptions, previous: dict | None = None) -> dict:
    """The nominal check (`nominal`, options.hops hops) at the coarsest step of the ladder options.timestep /
    2**j, j <= MAX_HALVINGS, whose halving moves the nominal cost ratio over RESOLUTION_HOPS hops by less than
    RESOLUTION (both runs making every hop), with "resolved" (whether one did; if not, at the finest step)
    and "ladder" (the RESOLUTION_HOPS runs made, coarsest first). previous: an earlier result of this function
    or a `nominal` run, with the same options: its ladder's runs and its check, where at the step chosen, are
    reused."""
    previous = previous or {}
    runs = {float(run["timestep"]): run for run in previous.get("ladder", [])}
    short = replace(options, hops=RESOLUTION_HOPS)

    def at(step: float) -> dict:
        if step not in runs:
            runs[step] = nominal(solution, replace(short, timestep=step))
        return runs[step]

    step, resolved = options.timestep, False
    for _ in range(MAX_HALVINGS):
        if _agree(at(step), at(step / 2), RESOLUTION_HOPS):
            resolved = True
            break
        step /= 2
    if options.hops == RESOLUTION_HOPS:
        check = runs[step]  # the ladder's run at that step is the check itself
    else:
        check = {k: v for k, v in previous.items() if k not in ("resolved", "ladder")}
        if check.get("timestep") != step:
            check = nominal(solution, replace(options, timestep=step))
    return check | {"resolved": resolved, "ladder": [runs[s] for s in sorted(runs, reverse=True)]}


def _agree(coarse: dict, fine: dict, hops: int) -> bool:
    """Whether two nominal runs at successive steps agree: both make every hop, their cost ratios within
    RESOLUTION of each other."""
    made = coarse["hops"] >= hops and fine["hops"] >= hops
    return made and abs(coarse["cost_ratio"] / fine["cost_ratio"] - 1.0) < RESOLUTION


MONTE_CARLO_TIMESTEP = StudyOptions().timestep
"""[time] The Monte Carlo's step where it resolves the optimum's hop (`monte_carlo_step`): 1e-3, at which a 1000 x
20 Monte Carlo takes about a minute on two cores."""

MONTE_CARLO_RESOLUTION = ROBUSTNESS["nominal_cost_ratio"] - 1.0
"""A Monte Carlo step resolves an optimum's hop when its nominal per-hop cost there is within this share of its
cost at the step that resolves the nominal check: the nominal check's own margin (2 %), so no more of the step's
error is in the Monte Carlo's runs than the check allows. Grazing touchdowns need finer steps than 1e-3:
frictionless-pea-therm's nominal hop at weight scale 50 (20 hops) costs 10.9x the optimiser's at 1e-3 and 1.037x at
6.25e-5 against 1.019x at its resolving 3.125e-5, so its Monte Carlo runs at 6.25e-5, where 97.3 % of the study's
1000 draws are on target against 94.9 % at 1e-3."""

MONTE_CARLO_STEP_RULE = (
    f"coarsest of {MONTE_CARLO_TIMESTEP:g} and the nominal ladder within {MONTE_CARLO_RESOLUTION:g} of the "
    f"resolving step's cost, {RESOLUTION_HOPS} hops"
)
"""The rule `monte_carlo_step` applies, as a study's row records it (a row made by another rule is made again)."""


def monte_carlo_step(
    solution: Solution, options: StudyOptions, resolved: dict, previous: dict | None = None
) -> dict[str, float | dict | str]:
    """The Monte Carlo's time step [time]: the coarsest of MONTE_CARLO_TIMESTEP and the steps of `resolved`'s
    ladder (a `resolved_nominal` result) down to its check's, at which the nominal hop over RESOLUTION_HOPS hops
    under `options`' controller makes every hop and costs within MONTE_CARLO_RESOLUTION of the ladder's run at
    the check's step; that step itself where none coarser does. Returns {"timestep", "coarse": the run at
    MONTE_CARLO_TIMESTEP, "rule": MONTE_CARLO_STEP_RULE}; previous: an earlier result, whose coarse run is
    reused."""
    ladder = {float(run["timestep"]): run for run in resolved.get("ladder", [])}
    finest = float(resolved["timestep"])
    coarse = (previous or {}).get("coarse")
    if not coarse or coarse.get("timestep") != MONTE_CARLO_TIMESTEP:
        coarse = nominal(solution, replace(options, hops=RESOLUTION_HOPS, timestep=MONTE_CARLO_TIMESTEP))
    reference = ladder[finest]
    candidates = [coarse] + [ladder[s] for s in sorted(ladder, reverse=True) if s >= finest]
    step = next((float(run["timestep"]) for run in candidates if _within(run, reference)), finest)
    return {"timestep": step, "coarse": coarse, "rule": MONTE_CARLO_STEP_RULE}


def recorded_monte_carlo_step(resolved: dict, step: dict) -> float | None:
    """The step `monte_carlo_step` gives from recorded runs alone [time]: a `resolved_nominal` result and an
    earlier `monte_carlo_step` result; None where that was made by another rule or the records lack a run the
    rule needs. A published Monte Carlo that ran at another step than this is stale."""
    coarse = step.get("coarse") or {}
    if step.get("rule") != MONTE_CARLO_STEP_RULE or coarse.get("timestep") != MONTE_CARLO_TIMESTEP:
        return None
    try:
        return float(monte_carlo_step(None, None, resolved, step)["timestep"])  # type: ignore[arg-type]
    except KeyError:  # the ladder lacks its check's run
        return None


def at_monte_carlo_step(solution: Solution, options: StudyOptions) -> StudyOptions:
    """`options` at the Monte Carlo step that resolves the optimum's hop under its controller
    (`monte_carlo_step` on the nominal ladder from NOMINAL_TIMESTEP, RESOLUTION_HOPS hops, `resolved_nominal`):
    a few nominal runs, so that a Monte Carlo carries no more of the step's error than the nominal check allows.
    Meant for the LQR, whose nominal hop repeats itself: open loop and the baselines drift off it, and a ladder
    whose runs fall ends at its finest step."""
    ladder = resolved_nominal(solution, replace(options, hops=RESOLUTION_HOPS, timestep=NOMINAL_TIMESTEP))
    return replace(options, timestep=float(monte_carlo_step(solution, options, ladder)["timestep"]))


def _within(run: dict, reference: dict) -> bool:
    """Whether a nominal run makes every hop and costs within MONTE_CARLO_RESOLUTION of `reference`."""
    made = run["hops"] >= RESOLUTION_HOPS and reference["hops"] >= RESOLUTION_HOPS
    return made and abs(run["cost_ratio"] / reference["cost_ratio"] - 1.0) <= MONTE_CARLO_RESOLUTION


def nominal(solution: Solution, options: StudyOptions) -> dict[str, float | int | None]:
    """The nominal hopper under the controller for `options.hops` hops at `options.timestep`: hops made, the
    largest apex error of hops STEADY_FROM + 1 on relative to the apex height (None when none was reached),
    the mean per-hop cost of the optimum's cost function against the optimiser's, and the time step."""
    runs = simulate(solution, errors_matrix([{}]), options)
    height = solution.params.apex_height
    c = COST_FUNCTIONS.index(solution.problem.cost_fn)
    apex = runs.apex[0, STEADY_FROM:]
    return {
        "hops": int(runs.hops[0]),
        "apex_error_max": float(np.nanmax(np.abs(apex - height)) / height) if np.isfinite(apex).any() else None,
        "cost_ratio": float(np.nanmean(runs.costs[0, :, c]) / solution.costs_exact[solution.problem.cost_fn]),
        "timestep": options.timestep,
    }


def summary(runs: Runs, solution: Solution, hops: int) -> dict[str, float]:
    """A study's numbers, each over the runs.

    survival: all hops, of any height. on_target / on_target_steady: every apex within ON_TARGET of the apex
    height, over all hops / over hops STEADY_FROM + 1 to H. on_target_fall / on_target_fall_steady: every apex
    within ON_TARGET of the fall height (apex minus the
    optimum's touchdown body height: the same band for a PEA, which touches down near y = 1.00, and a SEA,
    near 1.13), over all hops / over hops STEADY_FROM + 1 to H. apex_error_p95 (all apexes) and
    apex_error_p95_steady (hops STEADY_FROM + 1 to H), relative to the apex height. cost_increase_median:
    the mean per-hop cost against the optimiser's; cost_per_energy_increase_median: the same for the cost per
    hop divided by the hop's fall energy m g (apex - touchdown height), so a lower hop is not counted as
    cheaper. saturation_median: the fraction of time at the torque limit. missed_low_steady /
    missed_high_steady: the runs that survive but miss the fall-height band over hops STEADY_FROM + 1 to H,
    by the sign of their worst steady apex error (too low / too high), which says which way a controller
    would have had to move the hop."""
    params = solution.problem.params
    c = COST_FUNCTIONS.index(solution.problem.cost_fn)
    nominal = solution.costs_exact[solution.problem.cost_fn]
    y_td = float(solution.trajectory.phases[0].x[-1, 0])
    fall = params.apex_height - y_td
    apex_err = np.abs(runs.apex - params.apex_height) / params.apex_height
    fall_err = np.abs(runs.apex - params.apex_height) / fall
    energy = (params.m1 + params.m2) * params.g * (runs.apex - y_td)
    per_run = _finite_mean(runs.costs[:, :, c]) / nominal - 1.0
    with np.errstate(divide="ignore", invalid="ignore"):
        per_energy = (
            _finite_mean(runs.costs[:, :, c] / energy) / (nominal / ((params.m1 + params.m2) * params.g * fall)) - 1.0
        )
    survived = runs.hops >= hops

    def within(err, first=0):
        worst = np.max(np.where(np.isfinite(err[:, first:]), err[:, first:], np.inf), axis=1, initial=0.0)
        return float(np.mean(survived & (worst <= ON_TARGET)))

    steady = np.where(np.isfinite(fall_err[:, STEADY_FROM:]), runs.apex[:, STEADY_FROM:] - params.apex_height, 0.0)
    n = len(runs.hops)
    worst = steady[np.arange(n), np.argmax(np.abs(steady), axis=1)] if steady.shape[1] else np.zeros(n)
    missed = survived & (np.abs(worst) > ON_TARGET * fall)
    return {
        "runs": len(runs.hops),
        "survival": float(np.mean(survived)),
        "missed_low_steady": float(np.mean(missed & (worst < 0))) if n else math.nan,
        "missed_high_steady": float(np.mean(missed & (worst > 0))) if n else math.nan,
        "on_target": within(apex_err),
        "on_target_steady": within(apex_err, STEADY_FROM),
        "on_target_fall": within(fall_err),
        "on_target_fall_steady": within(fall_err, STEADY_FROM),
        "apex_error_p95": _p95(apex_err),
        "apex_error_p95_steady": _p95(apex_err[:, STEADY_FROM:]),
        "cost_increase_median": _median(per_run),
        "cost_per_energy_increase_median": _median(per_energy),
        "saturation_median": float(np.median(runs.saturated)) if len(runs.saturated) else math.nan,
        "steps_per_s": runs.steps / max(runs.wall_s, 1e-12),
        "steps": int(runs.steps),
        "wall_s": float(runs.wall_s),
    }


def steady_p95_by_side(runs: Runs, solution: Solution) -> dict[str, float]:
    """The steady apex error's p95 (hops STEADY_FROM + 1 to H, relative to the apex height, as in `summary`)
    with the hops of one side only: "low" counts each too-high hop as on the apex, "high" each too-low one.
    Each is the p95 a controller would leave if it put every hop of the other side on the apex, so it says
    whether a steady p95 above its bound comes from the side whose correction the torque limit closes."""
    height = solution.params.apex_height
    deviation = (runs.apex[:, STEADY_FROM:] - height) / height
    return {"low": _p95(np.maximum(-deviation, 0.0)), "high": _p95(np.maximum(deviation, 0.0))}


SUMMARY_CODE = ("summary", "steady_p95_by_side", "_p95", "_median", "_finite_mean")
"""The functions that turn a study's runs into the numbers a published row holds (with ON_TARGET and
STEADY_FROM: `summary_fingerprint`)."""


def summary_fingerprint() -> str:
    """The fingerprint of the code that summarises a study's runs (SUMMARY_CODE and its constants,
    `code_fingerprint`): a published row records it, so a new count or a changed band shows its Monte Carlo
    numbers as stale even where the runs themselves are not."""
    import inspect

    module = globals()
    constants = f"ON_TARGET = {ON_TARGET!r}\nSTEADY_FROM = {STEADY_FROM!r}"
    return code_fingerprint(constants, *(inspect.getsource(module[name]) for name in SUMMARY_CODE))


def _p95(a: np.ndarray) -> float:
    finite = a[np.isfinite(a)]
    return float(np.percentile(finite, 95)) if len(finite) else math.nan


def _median(a: np.ndarray) -> float:
    finite = a[np.isfinite(a)]
    return float(np.median(finite)) if len(finite) else math.nan


def motor_constant_effect(solution: Solution, error: float) -> dict[str, float]:
    """The relative change of each cost when K is off by `error` (K x (1 + error)) and nothing else: K enters
    only the thermal loss T_m^2 / K, so C_therm scales by 1 / (1 + error) and C_el by its thermal share."""
    from mjhop.verify.integrate import reintegrate

    base = reintegrate(solution)
    other = reintegrate(
        replace(
            solution,
            problem=replace(
                solution.problem, params=solution.problem.params.replace(K=solution.problem.params.K * (1.0 + error))
            ),
        )
    )
    return {k: other.costs_exact[k] / base.costs_exact[k] - 1.0 for k in COST_FUNCTIONS if base.costs_exact[k]}


ON_TARGET_GOAL = ROBUSTNESS["on_target"]  # the share of Monte Carlo runs on target that the check asks for


MAX_GRID = 100_000  # values in one --param grid


def parse_grid(text: str) -> tuple[str, np.ndarray]:
    """'k=-0.2:0.2:9' -> ("k", 9 values from -0.2 to 0.2); clear errors for anything else."""
    name, _, spec = text.partition("=")
    parts = spec.split(":")
    if name not in PARAMETERS or len(parts) != 3:
        raise ParameterError(f"--param {text!r}: write NAME=FROM:TO:COUNT with NAME one of {', '.join(PARAMETERS)}")
    try:
        lo, hi, count = float(parts[0]), float(parts[1]), int(parts[2])
    except ValueError as exc:
        raise ParameterError(f"--param {text!r}: FROM and TO are numbers, COUNT an integer") from exc
    if not (math.isfinite(lo) and math.isfinite(hi)) or count < 1 or lo <= -1 or hi <= -1:
        raise ParameterError(f"--param {text!r}: COUNT >= 1 and finite errors above -1")
    if count > MAX_GRID:
        raise ParameterError(f"--param {text!r}: COUNT at most {MAX_GRID} (use --samples for large studies)")
    return name, np.linspace(lo, hi, count)


def _finite_mean(a: np.ndarray) -> np.ndarray:
    """Mean over the last axis of each row's finite values; NaN for a row with none (and no warning)."""
    ok = np.isfinite(a)
    count = ok.sum(axis=-1)
    total = np.where(ok, a, 0.0).sum(axis=-1)
    return np.where(count > 0, total / np.maximum(count, 1), np.nan)


def parse_grids(texts: list[str]) -> dict[str, np.ndarray]:
    """Several --param grids by name; a parameter given twice is refused (one grid each)."""
    grids: dict[str, np.ndarray] = {}
    for text in texts:
        name, values = parse_grid(text)
        if name in grids:
            raise ParameterError(f"--param {name} given twice: give one grid per parameter")
        grids[name] = values
    return grids


def table(runs: Runs, solution: Solution, hops: int) -> list[dict[str, float | str]]:
    """One row per run: its non-zero errors, hops sustained, worst apex error, cost increase, saturation."""
    c = COST_FUNCTIONS.index(solution.problem.cost_fn)
    nominal = solution.costs_exact[solution.problem.cost_fn]
    y_star = solution.problem.params.apex_height
    rows = []
    for i in range(len(runs.hops)):
        errs = ", ".join(f"{p} {runs.errors[i, j]:+.3g}" for j, p in enumerate(PARAMETERS) if runs.errors[i, j])
        apex = runs.apex[i][np.isfinite(runs.apex[i])]
        cost = runs.costs[i, :, c][np.isfinite(runs.costs[i, :, c])]
        rows.append(
            {
                "errors": errs or "nominal",
                "hops": int(runs.hops[i]),
                "of": hops,
                "apex_error_max": float(np.max(np.abs(apex - y_star)) / y_star) if len(apex) else math.nan,
                "cost_increase": float(np.mean(cost) / nominal - 1.0) if len(cost) else math.nan,
                "saturated": float(runs.saturated[i]),
            }
        )
    return rows
