"""The robustness study over the 18 optima: nominal hops, Monte Carlo, return-map multipliers, per controller.

python tools/robustness_study.py [--optima models/optima] [--out results/robustness] [--samples 200]
    [--lqr-samples N] [--hops 20] [--floor-draws 20] [--runs results/robustness-runs]

Controllers (`mjhop.studies.robustness.MODES`): open loop (T_m(t) on the clock), the baselines (`mjhop.sim.control`: SEA
PD with re-indexing, PEA feed-forward on the clock with the stance energy pump) and the periodic hybrid LQR
(`mjhop.sim.lqr`), all in MuJoCo with native gear friction, at dt 1e-3 (`robustness.MONTE_CARLO_TIMESTEP`) but
where the LQR's hop needs a finer step (`robustness.monte_carlo_step`). Per optimum:

1. nominal: 100 hops under the LQR at the step that resolves the hop (`robustness.resolved_nominal`: from
   `robustness.NOMINAL_TIMESTEP`, a quarter of 1e-3, which leaves grazing touchdowns
   unresolved, halved until halving moves the cost by under 1 %) and at the LQR Monte Carlo's (the coarsest
   of 1e-3 and that ladder's steps at which the nominal cost is within 2 % of the check's), and under the
   baseline at 1e-3: hops sustained, worst apex error over hops 3-100, mean per-hop cost / the
   optimiser's;
2. Monte Carlo: SAMPLES joint errors (5 % normal on k, zeta, m1, m2, j_rot, T_f; seed 0), HOPS hops, each
   controller: `robustness.summary` (survival, on target by the apex and by the fall height, over all hops
   and over hops 3-H, steady apex error p95, cost and cost-per-energy increase); the runs are kept in
   RUNS/<optimum>/<controller> (chunks keyed by what they were computed from), so a changed summary
   (`robustness.summary_fingerprint`, recorded in the row) summarises them again without simulating them;
3. the motor constant K apart (it changes only the thermal cost): the costs' change at K -5 % and +5 %;
4. return-map multipliers: open loop from the variational equations and from MuJoCo, and where the two differ,
   MuJoCo on a stiffer floor at smaller difference steps (`stability.compare_maps`), and the closed loop in
   MuJoCo under the baseline and the LQR (at `stability.CLOSED_LOOP_TIMESTEP`);
5. every single-parameter error of +-10 % under the LQR, HOPS hops: the runs that fail;
6. where the LQR's median cost increase misses its bound, the cost floor (`mjhop.studies.floor`): the first
   FLOOR_DRAWS draws of the LQR's Monte Carlo optimised again as hoppers of their own at the optimum's design,
   the median of their costs against the optimum's: where it is above the bound, no controller meets it;
   where it is within, the same draws under the LQR along each draw's own optimum (`floor.known_hopper`: the
   hopper known) and identified from their first hops, then re-planned (`mjhop.studies.adaptive`);
7. the LQR Monte Carlo's steady p95 with the hops of one side only (`robustness.steady_p95_by_side`, from the
   same runs): where the p95 misses its bound, the other side's alone meets it and the torque limit closes
   the way back from this side, the miss is out of reach.

Each row records the content hash of the optimum it was computed from and the fingerprint of the code of
each controller and of the simulation that measures it (`robustness.controller_fingerprint`); a row whose
optimum changed is computed again, and a row whose fingerprint changed has that controller's numbers computed
again; its multipliers record the fingerprint of the code that measures them (`robustness.measurement_fingerprint`),
and are measured again, and the LQR's weight tuned again, when it changes; each Monte Carlo records its time
step and the LQR's the rule that picked it (`robustness.MONTE_CARLO_STEP_RULE`), and runs again where the rule
gives another (`tests/test_docs.py` fails while docs/robustness holds a stale row).
Writes OUT/robustness.json and OUT/robustness.md (tables and the PEA vs SEA comparison).
"""

from __future__ import annotations

import argparse
import inspect
import json
import time
from dataclasses import replace
from pathlib import Path

import mujoco
import numpy as np
from rich.progress import Progress

from mjhop.executor import local_jobs
from mjhop.fileio import atomic_write_text, dumps
from mjhop.model.params import ACTUATORS, COST_FUNCTIONS, TRANSMISSIONS
from mjhop.sim import batch, identify, lqr
from mjhop.solution import load, load_dir
from mjhop.studies import adaptive, floor, stability
from mjhop.studies import robustness as rb
from mjhop.studies.tuning import WeightTuning, tune_weights
from mjhop.verify import verdicts

TUNING = WeightTuning()
NOMINAL_HOPS = 100
SINGLE = ("k", "zeta", "m1", "m2", "j_rot", "T_f", "contact", "timestep", "apex")
CONTROLLERS = ("open-loop", "tracking", "lqr")
NAMES = {"open-loop": "open loop", "tracking": "baseline", "lqr": "LQR"}
FLOOR_DRAWS = 100
"""Draws re-optimised per optimum for its cost floor, and run with the hopper known and identified (1-30 s
each): enough for the 95 % interval of their median (order statistics 40 and 61 of 100) to be a few % wide."""


def multipliers(
    sol, redo: set[str], previous: dict, options: dict[str, rb.StudyOptions], step: dict[str, float], tuned: dict
) -> dict:
    """The largest multipliers: open loop (variational and MuJoCo, `stability.compare_maps`), and the closed loop
    under the baseline and the LQR in MuJoCo at step[mode] (`multiplier_steps`); those of controllers not in `redo`,
    measured at that step by today's measurement code (`robustness.measurement_fingerprint`), are taken from
    `previous`, and the LQR's from its weight tuning (`tuned`) where that measured it at its scale, at that step."""
    measure = rb.measurement_fingerprint()
    if previous.get("measure") != measure:
        redo = set(CONTROLLERS)
    if "open-loop" in redo:
        comparison = stability.compare_maps(sol)
        out = {"open-loop variational": comparison.variational, "open-loop MuJoCo": comparison.mujoco}
        out["open-loop comparison"] = comparison.to_dict()
    else:
        out = {key: previous[key] for key in ("open-loop variational", "open-loop MuJoCo", "open-loop comparison")}
    for mode in ("tracking", "lqr"):
        if mode not in redo and previous.get(f"{mode} MuJoCo timestep", step["tracking"]) == step[mode]:
            out[f"{mode} MuJoCo"] = previous[f"{mode} MuJoCo"]
        elif mode == "lqr" and _tuning_multiplier(tuned, step[mode]) is not None:
            out[f"{mode} MuJoCo"] = _tuning_multiplier(tuned, step[mode])
        else:
            try:
                at_step = replace(options[mode], timestep=step[mode])
                out[f"{mode} MuJoCo"] = stability.closed_loop_map(sol, at_step).largest
            except RuntimeError:
                out[f"{mode} MuJoCo"] = None
        out[f"{mode} MuJoCo timestep"] = step[mode]
    out["measure"] = measure
    return out


def _tuning_multiplier(tuned: dict, timestep: float) -> float | None:
    """The closed loop's largest multiplier at the chosen scale as the weight tuning measured it, if it did so
    at `timestep` (the same options as the study's: `tuning.tune_weights`)."""
    if tuned.get("multiplier_timestep") != timestep:
        return None
    return tuned["multiplier"].get(f"{tuned['scale']:g}")


def study(sol, samples: dict[str, int], hops: int, previous: dict | None = None, runs: Path | None = None) -> dict:
    """One optimum's row, with samples[mode] Monte Carlo draws per controller; with `previous` (a row of the
    same optimum), only the controllers whose code changed are computed again, a Monte Carlo of another
    size is run again, and every Monte Carlo is summarised again where the summary's code changed. runs: the
    folder of the optimum's saved Monte Carlo runs (`monte_carlo_runs`)."""
    fingerprints = {mode: rb.controller_fingerprint(mode) for mode in CONTROLLERS}
    summary_code = rb.summary_fingerprint()
    if previous is None or previous.get("content_sha256") != sol.content_sha256():
        previous = {"nominal": {}, "monte_carlo": {}, "multipliers": {}}
        out: dict = {"motor_constant": {f"{e:+.0%}": rb.motor_constant_effect(sol, e) for e in (-0.05, 0.05)}}
        redo = set(CONTROLLERS)
    else:
        out = {"motor_constant": previous["motor_constant"]}
        if "cost_floor" in previous:  # the optimum's own, whatever the controllers (`main` checks its key)
            out["cost_floor"] = previous["cost_floor"]
        redo = {m for m in CONTROLLERS if previous.get("controllers", {}).get(m) != fingerprints[m]}
    if "missed_low_steady" not in previous["monte_carlo"].get("lqr", {}):
        redo.add("lqr")  # a summary without the misses' directions, which the reach verdict needs
    tuned = previous.get("lqr_weights")
    remeasure = set()
    if "lqr" in redo or not _tuned_as(previous, TUNING):
        tuned = tune_weights(sol, TUNING)
        remeasure.add("lqr")  # the tuning's settings include how the multiplier is measured
        if tuned["scale"] != previous.get("lqr_weights", {}).get("scale"):
            redo.add("lqr")
    options = {
        "open-loop": rb.StudyOptions(mode="open-loop", hops=hops),
        "tracking": rb.StudyOptions(mode="tracking", hops=hops),
        "lqr": lqr_options(tuned["scale"], hops),
    }
    out.update(
        {
            "converged": sol.converged,
            "content_sha256": sol.content_sha256(),
            "controllers": fingerprints,
            "summary_code": summary_code,
            "cost": sol.cost,
            "k": sol.k,
            "n": sol.n,
            "lqr_weights": tuned,
        }
    )
    steps = check_steps(options)
    out["nominal"] = {
        "tracking": rb.nominal(sol, replace(options["tracking"], hops=NOMINAL_HOPS))
        if "tracking" in redo or previous["nominal"].get("tracking", {}).get("timestep") != steps["tracking"]
        else previous["nominal"]["tracking"],
        "lqr": nominal_lqr(sol, options["lqr"], None if "lqr" in redo else previous["nominal"].get("lqr")),
    }
    earlier_step = None if "lqr" in redo else previous.get("monte_carlo_step")
    out["monte_carlo_step"] = rb.monte_carlo_step(sol, options["lqr"], out["nominal"]["lqr"], earlier_step)
    options["lqr"] = replace(options["lqr"], timestep=out["monte_carlo_step"]["timestep"])
    restep = (earlier_step or {}).get("timestep") != options["lqr"].timestep
    out["nominal_at_monte_carlo_step"] = (
        rb.nominal(sol, replace(options["lqr"], hops=NOMINAL_HOPS))
        if "lqr" in redo or previous.get("nominal_at_monte_carlo_step", {}).get("timestep") != options["lqr"].timestep
        else previous["nominal_at_monte_carlo_step"]
    )
    out["monte_carlo"] = {}
    summarise = previous.get("summary_code") != summary_code
    for mode in CONTROLLERS:
        before = previous["monte_carlo"].get(mode, {})
        if (
            mode in redo
            or summarise
            or before.get("runs") != samples[mode]
            or before.get("timestep") != options[mode].timestep
        ):
            made = monte_carlo_runs(sol, samples[mode], options[mode], runs)
            out["monte_carlo"][mode] = rb.summary(made, sol, hops) | {"timestep": options[mode].timestep}
            if mode == "lqr":  # the p95 verdict's sides, from the same runs (`p95_verdict`)
                out["p95_sides"] = rb.steady_p95_by_side(made, sol)
        else:
            out["monte_carlo"][mode] = previous["monte_carlo"][mode]
            if mode == "lqr" and "p95_sides" in previous:
                out["p95_sides"] = previous["p95_sides"]
    out["multipliers"] = multipliers(sol, redo | remeasure, previous["multipliers"], options, multiplier_steps(), tuned)
    if "lqr" in redo or restep:  # both made at the Monte Carlo's step
        grid = rb.one_at_a_time({p: np.array([-0.1, 0.1]) for p in SINGLE})
        rows = rb.table(rb.simulate(sol, grid, options["lqr"]), sol, hops)
        out["single_failures_lqr"] = [r["errors"] for r in rows if r["hops"] < hops]
        out["reach"] = reach(sol, options["lqr"])
    else:
        out["single_failures_lqr"] = previous["single_failures_lqr"]
        out["reach"] = previous["reach"] if "reach" in previous else reach(sol, options["lqr"])
    return out


def monte_carlo_runs(sol, samples: int, options: rb.StudyOptions, runs: Path | None) -> rb.Runs:
    """The Monte Carlo's runs (seed 0, `robustness.DEFAULT_SPREAD`) under options.mode; with `runs` (the
    optimum's folder of saved runs), resumed from and saved to runs/MODE in chunks, each keyed by what it was
    computed from (`robustness.run_study`), so a new summary of unchanged runs does not simulate them again."""
    errors = rb.monte_carlo(samples, 0, rb.DEFAULT_SPREAD)
    if runs is None:
        return rb.simulate(sol, errors, options)
    source = runs / f"{sol.name}.json"  # the runs' own copy of their optimum: run_study loads it by path
    if not _same_solution(source, sol):
        sol.save(runs)
    return rb.run_study(source, errors, options, runs / options.mode)


def _same_solution(path: Path, sol) -> bool:
    try:
        return load(path).content_sha256() == sol.content_sha256()
    except (OSError, ValueError):
        return False


def nominal_lqr(sol, options: rb.StudyOptions, previous: dict | None) -> dict:
    """The nominal check under the LQR at the step that resolves it (`robustness.resolved_nominal`, from
    `robustness.NOMINAL_TIMESTEP`), reusing the runs of `previous` (the row's nominal LQR check, made with
    these options)."""
    at = replace(options, hops=NOMINAL_HOPS, timestep=rb.NOMINAL_TIMESTEP)
    return rb.resolved_nominal(sol, at, previous)


def lqr_options(scale: float, hops: int) -> rb.StudyOptions:
    """The Monte Carlo's options under the LQR at weight scale `scale`."""
    return rb.StudyOptions(mode="lqr", hops=hops, weights=replace(lqr.Weights(), scale=scale))


def check_steps(options: dict[str, rb.StudyOptions]) -> dict[str, float]:
    """The time step of each controller's nominal check: the baseline at the Monte Carlo's, the LQR at
    `robustness.NOMINAL_TIMESTEP` (the first of its ladder, `nominal_lqr`)."""
    return {"tracking": options["tracking"].timestep, "lqr": rb.NOMINAL_TIMESTEP}


def multiplier_steps() -> dict[str, float]:
    """The time step of each closed-loop controller's multiplier: `stability.CLOSED_LOOP_TIMESTEP`, where
    MuJoCo's one-hop map is smooth over the difference step."""
    return {mode: stability.CLOSED_LOOP_TIMESTEP for mode in ("tracking", "lqr")}


def _tuned_as(row: dict, tuning: WeightTuning) -> bool:
    """Whether a row's LQR weight was picked with these tuning settings."""
    tuned = row.get("lqr_weights") or {}
    return {k: tuned.get(k) for k in tuning.record()} == tuning.record()


def reach(sol, options: rb.StudyOptions) -> dict:
    """How far the LQR's per-hop correction can move the apex at its bound (`lqr.MAX_CORRECTION`), raising and
    lowering [l0], in the design model and as MuJoCo measures it (`batch.lqr_law`), and the share of the
    stance in which the feed-forward sits at the torque limit (`lqr.SATURATED`): where the torque limit
    closes a direction, a draw that needs the hop moved that way stays off target under any controller
    that keeps to T_mmax."""
    design = lqr.design(sol, options.weights)
    law = batch.lqr_law(sol, options)
    stance_T = design.phases[1].T
    return {
        "raise": {"design": design.raise_.rise * lqr.MAX_CORRECTION, "mujoco": law.rise[0] * lqr.MAX_CORRECTION},
        "lower": {"design": design.lower.rise * lqr.MAX_CORRECTION, "mujoco": law.rise[1] * lqr.MAX_CORRECTION},
        "stance_at_limit": float(np.mean(np.abs(stance_T) >= lqr.SATURATED * sol.params.T_mmax)),
        "band": rb.ON_TARGET * (sol.params.apex_height - float(sol.trajectory.phases[0].x[-1, 0])),
    }


def _floor_key(sol, draws: int) -> list:
    """What a cost floor was computed from: the optimum, the number of draws and how (`floor.COMPUTATION`)."""
    return [sol.content_sha256(), draws, floor.COMPUTATION]


def cost_floor(sol, samples: int, draws: int, progress: Progress) -> dict:
    """The cost floor (`mjhop.studies.floor`) of the first `draws` of the LQR's Monte Carlo (`samples` draws,
    seed 0): the perturbed hoppers' own optima at the optimum's design. Keyed by the optimum and the draws."""
    errors = rb.monte_carlo(samples, 0, rb.DEFAULT_SPREAD)[:draws]
    task = progress.add_task(f"{sol.name}: cost floor", total=len(errors))
    found = floor.floors(
        sol, errors, progress=lambda done, total: progress.update(task, completed=done), jobs=local_jobs()
    )
    return {
        "of": _floor_key(sol, draws),
        "draws": len(found),
        "converged": sum(f.converged for f in found),
        "median_increase": floor.median_increase(found),
        "median_interval": list(floor.median_interval(found)),
        "increase": [f.increase for f in found],
        "wall_s": sum(f.wall_s for f in found),
    }


def known_hopper_options(row: dict, hops: int) -> rb.StudyOptions:
    """The options of a row's LQR Monte Carlo: its tuned weight scale at its Monte Carlo's step."""
    return replace(lqr_options(row["lqr_weights"]["scale"], hops), timestep=row["monte_carlo_step"]["timestep"])


def known_hopper_key(sol, draws: int, options: rb.StudyOptions) -> list:
    """What a known-hopper measurement was computed from: the floor's key, the runs' (`robustness.study_fingerprint`:
    the optimum, mode, hops, step, weights and the LQR's code), the summary's code and `mjhop.studies.floor`'s."""
    return [
        *_floor_key(sol, draws),
        rb.study_fingerprint(sol, options),
        rb.summary_fingerprint(),
        rb.code_fingerprint(inspect.getsource(floor)),
    ]


def known_hopper(sol, row: dict, samples: int, draws: int, hops: int, progress: Progress) -> dict:
    """The first `draws` of the LQR's Monte Carlo under the LQR along each draw's own optimum
    (`floor.known_hopper`: the hopper known), and under the Monte Carlo's LQR (along the optimum's motion) on
    the same draws, so the two medians compare like for like."""
    t0 = time.perf_counter()
    errors, options, found = _own_law_draws(sol, row, samples, draws, hops, progress, "known", floor.known_hoppers)
    unknown = rb.summary(rb.simulate(sol, errors, options), sol, hops)
    return {
        "of": known_hopper_key(sol, draws, options),
        **_hoppers_summary(found, hops),
        "unknown_median_increase": unknown["cost_per_energy_increase_median"],
        "wall_s": time.perf_counter() - t0,
    }


def _own_law_draws(sol, row: dict, samples: int, draws: int, hops: int, progress: Progress, what: str, run) -> tuple:
    """(errors, options, what `run` found): the first `draws` of the LQR's Monte Carlo, each under an LQR of its
    own (`run`: `floor.known_hoppers` or `adaptive.identified_hoppers`) at the row's Monte Carlo options, on
    local processes with a progress bar "the hopper `what`"."""
    errors = rb.monte_carlo(samples, 0, rb.DEFAULT_SPREAD)[:draws]
    options = known_hopper_options(row, hops)
    task = progress.add_task(f"{sol.name}: the hopper {what}", total=len(errors))
    found = run(sol, errors, options, progress=lambda done, _: progress.update(task, completed=done), jobs=local_jobs())
    return errors, options, found


def _hoppers_summary(found: list, hops: int) -> dict:
    """Draws run under an LQR of their own (`floor.KnownHopper`, `adaptive.IdentifiedHopper`): how many, how
    many converged, the median cost increase with its 95 % interval, each draw's, and over the converged
    ones the share on target and the share that made every hop."""
    converged = [f for f in found if f.converged]
    return {
        "hops": hops,
        "draws": len(found),
        "converged": len(converged),
        "median_increase": floor.median_increase(found),
        "median_interval": list(floor.median_interval(found)),
        "increase": [f.increase for f in found],
        "on_target": float(np.mean([f.on_target for f in converged])) if converged else float("nan"),
        "survival": float(np.mean([f.hops >= hops for f in converged])) if converged else float("nan"),
    }


def identified_hopper_key(sol, draws: int, options: rb.StudyOptions) -> list:
    """What an identified-hopper measurement was computed from: the known hopper's key (its runs, the floor's
    polish) and the code of the identification and of the adaptive study."""
    return [
        *known_hopper_key(sol, draws, options),
        rb.code_fingerprint(inspect.getsource(identify), inspect.getsource(adaptive)),
    ]


def identified_hopper(sol, row: dict, samples: int, draws: int, hops: int, progress: Progress) -> dict:
    """The first `draws` of the LQR's Monte Carlo identified from their first hops and re-planned
    (`mjhop.studies.adaptive`): the cost a controller that learns the hopper pays after the switch."""
    t0 = time.perf_counter()
    _, options, found = _own_law_draws(
        sol, row, samples, draws, hops, progress, "identified", adaptive.identified_hoppers
    )
    return {
        "of": identified_hopper_key(sol, draws, options),
        **_hoppers_summary(found, hops),
        "learn_hops": adaptive.LEARN_HOPS,
        "identification_error": max((f.identification_error for f in found if f.converged), default=float("nan")),
        "wall_s": time.perf_counter() - t0,
    }


def per_draw_measures(sol, row: dict, samples: int, draws: int, hops: int, progress: Progress) -> tuple:
    """The measurements of a row made draw by draw, in order (each may need the one before): (row field,
    whether the row needs it, the key of what it is computed from, the computation), each lazy. The floor is
    needed where the LQR misses its cost bound (a ballscrew polish is slow: not made where the bound is met),
    the known and identified hoppers where the floor is within it."""
    cost_fn = sol.problem.cost_fn
    return (
        (
            "cost_floor",
            lambda: _over_cost_bound(row, cost_fn),
            lambda: _floor_key(sol, draws),
            lambda: cost_floor(sol, samples, draws, progress),
        ),
        (
            "known_hopper",
            lambda: _needs_known_hopper(row, cost_fn),
            lambda: known_hopper_key(sol, draws, known_hopper_options(row, hops)),
            lambda: known_hopper(sol, row, samples, draws, hops, progress),
        ),
        (
            "identified_hopper",
            lambda: _needs_known_hopper(row, cost_fn),
            lambda: identified_hopper_key(sol, draws, known_hopper_options(row, hops)),
            lambda: identified_hopper(sol, row, samples, draws, hops, progress),
        ),
    )


def _needs_known_hopper(row: dict, cost_fn: str) -> bool:
    """Whether a row's cost miss needs the known-hopper measurement: the LQR misses its bound while the floor
    is within it (a floor above the bound settles the miss already)."""
    least = (row.get("cost_floor") or {}).get("median_increase")
    bound = verdicts.ROBUSTNESS[verdicts.cost_increase_key(cost_fn)]
    return _over_cost_bound(row, cost_fn) and least is not None and np.isfinite(least) and least <= bound


def _over_p95_bound(row: dict) -> bool:
    return not verdicts.steady_p95_met(row["monte_carlo"]["lqr"].get("apex_error_p95_steady"))


def p95_verdict(row: dict) -> str:
    """Whether the LQR's steady p95 meets its bound and, where not, whether it is out of reach: the p95 of
    the other side's hops alone meets the bound (`robustness.steady_p95_by_side`) while the torque limit
    closes the correction towards this side's hops (`reach`, as in `reach_verdict`)."""
    if not _over_p95_bound(row):
        return "within the bound"
    sides, r = row.get("p95_sides"), row["reach"]
    if not sides:
        return "not shown out of reach (no p95 by side)"
    bound = verdicts.ROBUSTNESS["steady_p95"]
    for side, other, way, verb in (("low", "high", "raise", "raising"), ("high", "low", "lower", "lowering")):
        if sides[other] <= bound and r[way]["mujoco"] < r["band"]:
            return (
                f"out of reach (the too-{side} hops, {verb} closed by the torque limit; without them "
                f"{sides[other]:.1%})"
            )
    return "not shown out of reach"


def _p95_cells(row: dict) -> str:
    sides = row.get("p95_sides")
    return f"{_pct(sides['low'], '.1%')} / {_pct(sides['high'], '.1%')}" if sides else "–"


def _pct(v, spec=".0%") -> str:
    return "–" if v is None or not np.isfinite(v) else format(v, spec)


def _m(v) -> str:
    return "–" if v is None else f"{v:.3f}"


def markdown(results: dict, samples: dict[str, int], hops: int) -> str:
    lqr_option = f" --lqr-samples {samples['lqr']}" if samples["lqr"] != samples["open-loop"] else ""
    draws = f"{samples['open-loop']} draws" + (f" ({samples['lqr']} under the LQR)" if lqr_option else "")
    lines = [
        f"# Robustness of the 18 optima (MuJoCo {mujoco.__version__}, native gear friction)",
        "",
        f"Made by `python tools/robustness_study.py --samples {samples['open-loop']}{lqr_option} --hops {hops} "
        "--out docs/robustness` "
        "from `models/optima` (each row keyed by the optimum's content hash). Controllers: open loop (T_m(t) "
        "on the clock), the baseline (SEA: PD with re-indexing; PEA: feed-forward on the clock with the "
        "stance energy pump) and the periodic hybrid LQR of `mjhop.sim.lqr` (the same design for both, its "
        "weight scale picked per optimum on draws apart from the reported ones: see below).",
        "",
        f"Monte Carlo: {draws} of 5 % normal errors on k, zeta, m1, m2, j_rot, T_f (seed 0), "
        f"{hops} hops. Survival: every hop made, of any height. On target: every apex of hops 3-{hops} "
        "within 5 % of the fall height (apex minus the optimum's touchdown body height). Steady p95: the "
        f"95th percentile of the apex error over hops 3-{hops}, of the apex height. Cost: the median per-hop "
        "cost per unit of the hop's fall energy, against the optimum's.",
        "",
        "## Nominal (100 hops) and Monte Carlo",
        "",
        f"The nominal LQR hop runs at the step that resolves it: dt {rb.NOMINAL_TIMESTEP:g} "
        "(`robustness.NOMINAL_TIMESTEP`) halved until halving moves the cost of "
        f"{rb.RESOLUTION_HOPS} nominal hops by less than {rb.RESOLUTION:.0%} (`robustness.resolved_nominal`; "
        "those cost ratios, coarsest first, beside it). The Monte Carlo runs at dt "
        f"{rb.MONTE_CARLO_TIMESTEP:g} (`robustness.MONTE_CARLO_TIMESTEP`) where the nominal LQR hop's cost there "
        f"({rb.RESOLUTION_HOPS} hops) is within {rb.MONTE_CARLO_RESOLUTION:.0%} of its cost at the nominal check's "
        "step, the nominal check's own margin, and otherwise at the coarsest step of that ladder which is "
        "(`robustness.monte_carlo_step`: a grazing touchdown needs a finer step); the open loop and the baseline "
        f"at {rb.MONTE_CARLO_TIMESTEP:g}. The LQR Monte Carlo's step is the fourth column, with the nominal LQR "
        f"hop's cost ratio there ({NOMINAL_HOPS} hops) and, where the step is finer, at "
        f"{rb.MONTE_CARLO_TIMESTEP:g} ({rb.RESOLUTION_HOPS} hops).",
        "",
        "| optimum | nominal LQR: hops / apex err / cost ratio | its step (ladder) | LQR Monte Carlo's step "
        f"(nominal cost ratio there; at {rb.MONTE_CARLO_TIMESTEP:g}) | "
        f"nominal baseline (dt {rb.MONTE_CARLO_TIMESTEP:g}) | "
        "MC open loop: survival / on target / steady p95 / cost | MC baseline | MC LQR | +-10 % failures under "
        "the LQR |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, r in results.items():
        cells = []
        for mode in ("lqr", "tracking"):
            n = r["nominal"][mode]
            cells.append(f"{n['hops']} / {_pct(n['apex_error_max'], '.2%')} / {n['cost_ratio']:.3f}")
            if mode == "lqr":
                cells.append(_ladder_cell(n))
                cells.append(_monte_carlo_step_cell(r))
        for mode in CONTROLLERS:
            mc = r["monte_carlo"][mode]
            cells.append(
                f"{_pct(mc['survival'])} / {_pct(mc['on_target_fall_steady'])} / "
                f"{_pct(mc['apex_error_p95_steady'], '.1%')} / "
                f"{_pct(mc['cost_per_energy_increase_median'], '+.1%')}"
            )
        lines.append(
            f"| {name}{'' if r['converged'] else ' (NOT CONVERGED)'} | "
            + " | ".join(cells)
            + f" | {', '.join(r['single_failures_lqr']) or 'none'} |"
        )
    lines += _bands_section(results)
    lines += _checks_section(results)
    lines += _reach_section(results)
    lines += [
        "",
        "## Return-map multipliers (largest modulus)",
        "",
        "Open loop: the variational equations of the optimiser's model and central differences in MuJoCo "
        "(callback friction, dt 5e-5, difference step 1e-3, the study's floor: contact time constant 1e-3); "
        "where the two differ by more than 5 %, MuJoCo again on a stiffer floor nearer the optimiser's rigid one "
        f"(time constant {stability.STIFF_FLOOR[0]:g}, dt {stability.STIFF_TIMESTEP:g}) at difference steps "
        f"{', '.join(f'{s:g}' for s in stability.DIFFERENCE_STEPS)} until it agrees, and the optimiser's model's "
        f"own central differences at {stability.DIFFERENCE_STEPS[0]:g}, which tell a hop that is not linear over "
        "that step in both models from one where MuJoCo's alone is not (`stability.compare_maps`); "
        "closed loop: central differences in MuJoCo under the controller "
        f"(the baseline and the LQR at dt {stability.CLOSED_LOOP_TIMESTEP:g}, `stability.CLOSED_LOOP_TIMESTEP`: "
        "at coarser steps the texture of MuJoCo's contact on the step grid moves the multiplier with the "
        "difference step, `tools/hop_texture.py`, `tools/closed_loop_convergence.py`), under the LQR piece "
        "by piece of its per-hop correction (raising and lowering are two "
        "families, so the loop is piecewise linear at c = 0; `stability.closed_loop_map`), the largest piece, "
        "the correction's column of each piece a one-sided difference on the piece's own side (its mirror "
        "image is clipped where the stance sits at the torque limit). "
        "Below 1: the hop returns to the optimum by itself.",
        "",
        "| optimum | open loop (variational) | open loop (MuJoCo) | MuJoCo, stiff floor, by difference step | "
        f"optimiser's model's differences ({stability.DIFFERENCE_STEPS[0]:g}) | agree within 5 % | baseline | LQR |",
        "|---|---|---|---|---|---|---|---|",
    ]
    comparisons = {
        name: stability.MapComparison.from_dict(r["multipliers"]["open-loop comparison"]) for name, r in results.items()
    }
    for name, r in results.items():
        m, c = r["multipliers"], comparisons[name]
        stiff = ", ".join(f"{s:g}: {v:.3f}" for s, v in c.stiff.items()) or "–"
        lines.append(
            f"| {name} | {_m(c.variational)} | {_m(c.mujoco)} | {stiff} | {_m(c.model_at_study_step)} | "
            f"{_agreement(c)} | {_m(m['tracking MuJoCo'])} | {_m(m['lqr MuJoCo'])} |"
        )
    at_study = sum(c.agrees(c.mujoco) for c in comparisons.values())
    stiff_only = sum(c.agreed_step is not None and not c.agrees(c.mujoco) for c in comparisons.values())
    lines += [
        "",
        f"The open-loop maps agree on {at_study} of {len(comparisons)} optima at the study's MuJoCo settings and on "
        f"{stiff_only} more on the stiff floor"
        + (f"; {apart} do not agree." if (apart := len(comparisons) - at_study - stiff_only) else "; none disagrees."),
    ]
    lines += [
        "",
        "## The motor constant K (changes only the thermal loss)",
        "",
        "| optimum | C_therm at K -5 % / +5 % | C_el at K -5 % / +5 % |",
        "|---|---|---|",
    ]
    for name, r in results.items():
        k = r["motor_constant"]
        lines.append(
            f"| {name} | {k['-5%']['therm']:+.2%} / {k['+5%']['therm']:+.2%} | "
            f"{k['-5%']['el']:+.2%} / {k['+5%']['el']:+.2%} |"
        )
    lines += [
        "",
        "## PEA vs SEA under the same controller (the LQR): which is the more fragile?",
        "",
        "| transmission | cost | PEA on target / steady p95 / multiplier | SEA on target / steady p95 / "
        "multiplier | more robust (on target) |",
        "|---|---|---|---|---|",
    ]
    winners = {}
    for t in TRANSMISSIONS:
        for c in COST_FUNCTIONS:
            pea, sea = results.get(f"{t}-pea-{c}"), results.get(f"{t}-sea-{c}")
            if not (pea and sea):
                continue
            cells, scores = [], []
            for r in (pea, sea):
                mc = r["monte_carlo"]["lqr"]
                scores.append(mc["on_target_fall_steady"])
                cells.append(
                    f"{_pct(mc['on_target_fall_steady'])} / {_pct(mc['apex_error_p95_steady'], '.1%')} / "
                    f"{_m(r['multipliers']['lqr MuJoCo'])}"
                )
            verdict = "PEA" if scores[0] > scores[1] else ("SEA" if scores[1] > scores[0] else "equal")
            winners[(t, c)] = verdict
            lines.append(f"| {t} | {c} | {cells[0]} | {cells[1]} | {verdict} |")
    lines += ["", *_in_words(winners)]
    return "\n".join(lines) + "\n"


def _bands_section(results: dict) -> list[str]:
    """On target four ways per controller: the fall-height band and the apex-height band (5 % of the apex
    height: four times the fall height's band on a PEA optimum, about eight on a SEA one), each over hops 3 on
    (the check's count is the fall height's) and over all hops (hops 1 and 2 too, before the per-hop correction
    has acted)."""
    lines = [
        "",
        "On target, counted four ways (`robustness.summary`): within 5 % of the fall height over hops 3-20 (the "
        "check's count, above) / within 5 % of the fall height over all hops / within 5 % of the apex height over "
        "hops 3-20 / within 5 % of the apex height over all hops.",
        "",
        "| optimum | open loop | baseline | LQR |",
        "|---|---|---|---|",
    ]
    counts = ("on_target_fall_steady", "on_target_fall", "on_target_steady", "on_target")
    for name, r in results.items():
        cells = [" / ".join(_pct(r["monte_carlo"][mode][key]) for key in counts) for mode in CONTROLLERS]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return lines


def _agreement(c: stability.MapComparison) -> str:
    """The agreement cell: yes, where (the difference step on the stiff floor) and why not at the study's
    settings, or no."""
    if c.agrees(c.mujoco):
        return "yes"
    step = c.agreed_step
    off = f"at the study's settings {c.mujoco / c.variational - 1:+.0%}, {c.reason}"
    return f"on the stiff floor at step {step:g}; {off}" if step is not None else f"**no**; {off}"


def reach_verdict(row: dict) -> str:
    """Per way the LQR's misses needed the hop moved (too low: raise it; too high: lower it), whether that way
    is out of reach: the correction at its bound, as MuJoCo measures it, moves the apex that way by less
    than the band itself, so the torque limit, not the controller's design, keeps those draws off target."""
    mc, r = row["monte_carlo"]["lqr"], row["reach"]
    if mc["on_target_fall_steady"] >= rb.ON_TARGET_GOAL:
        return "on target"
    parts = []
    for share, way, word in (
        (mc.get("missed_low_steady", 0.0), "raise", "too low"),
        (mc.get("missed_high_steady", 0.0), "lower", "too high"),
    ):
        if share > 0:
            closed = r[way]["mujoco"] < r["band"]
            verb = "raising" if way == "raise" else "lowering"
            parts.append(
                f"{word} {share:.1%}: "
                + (f"out of reach ({verb} closed by the torque limit)" if closed else "not shown out of reach")
            )
    if len(parts) > 1 and target_out_of_reach(row):
        parts.append(f"the target out of reach: the closed way's misses alone leave at most {_best_on_target(row):.1%}")
    return "; ".join(parts) or "–"


def _closed_misses(row: dict) -> float:
    """The share of the LQR's Monte Carlo runs that miss the target the way the torque limit closes (`reach`)."""
    mc, r = row["monte_carlo"]["lqr"], row["reach"]
    ways = (("missed_low_steady", "raise"), ("missed_high_steady", "lower"))
    return sum(mc.get(key, 0.0) for key, way in ways if r[way]["mujoco"] < r["band"])


def _best_on_target(row: dict) -> float:
    """The most runs any controller within the torque limit could put on target: the survivors but those that
    miss the way the torque limit closes."""
    return row["monte_carlo"]["lqr"]["survival"] - _closed_misses(row)


def target_out_of_reach(row: dict) -> bool:
    """Whether the runs that miss the way the torque limit closes are alone too many for the on-target goal."""
    return _best_on_target(row) < rb.ON_TARGET_GOAL


def _over_cost_bound(row: dict, cost_fn: str) -> bool:
    """Whether the LQR's median cost increase misses its bound (nan, a study without it, counts as a miss)."""
    return not verdicts.cost_increase_met(row["monte_carlo"]["lqr"].get("cost_per_energy_increase_median"), cost_fn)


def cost_verdict(row: dict, cost_fn: str) -> str:
    """Whether the LQR's median cost increase meets its bound and, where not, whether the cost floor (the
    perturbed hoppers' own optima) is above the bound already, so that no controller meets it, and where it is
    not, what the LQR pays with the hopper known and identified; each median of draws with its 95 % interval
    and where the bound lies against it (`_interval_words`)."""
    bound = verdicts.ROBUSTNESS[verdicts.cost_increase_key(cost_fn)]
    floor_row = row.get("cost_floor") or {}
    least = floor_row.get("median_increase")
    if not _over_cost_bound(row, cost_fn):
        return "within the bound"
    if least is None or not np.isfinite(least):
        return "not shown out of reach (no floor)"
    if least > bound:
        return f"out of reach (the floor is above {bound:+.0%}; {_interval_words(floor_row, bound)})"
    known_row = row.get("known_hopper") or {}
    known = known_row.get("median_increase")
    if known is None or not np.isfinite(known):
        return "not shown out of reach"
    learned_row = row.get("identified_hopper") or {}
    learned = learned_row.get("median_increase")
    if learned is not None and np.isfinite(learned) and learned <= bound:
        return (
            f"not shown out of reach: in reach with the hopper known ({known:+.1%}; "
            f"{_interval_words(known_row, bound)}) and with it identified from its first hops ({learned:+.1%}; "
            f"{_interval_words(learned_row, bound)})"
        )
    if known <= bound:
        words = _interval_words(known_row, bound)
        return f"not shown out of reach: in reach with the hopper known ({known:+.1%}; {words})"
    return f"not shown out of reach (with the hopper known {known:+.1%})"


def _interval_words(measured: dict, bound: float) -> str:
    """A median's 95 % interval in words and where the bound lies against it, e.g. "95% interval +9.8% to
    +16.0%, the bound inside it: these draws do not settle the median's side of it"."""
    low, high = measured.get("median_interval", (float("nan"), float("nan")))
    if not (np.isfinite(low) and np.isfinite(high)):
        return "too few draws for a 95% interval"
    if high < bound:
        side = "below the bound"
    elif low > bound:
        side = "above the bound"
    else:
        side = "the bound inside it: these draws do not settle the median's side of it"
    return f"95% interval {low:+.1%} to {high:+.1%}, {side}"


def lqr_verdict(row: dict, cost_fn: str) -> verdicts.Verdict:
    """The robustness requirement (`verdicts.ROBUSTNESS`) applied to a row's LQR numbers."""
    return verdicts.robustness(
        row["nominal"]["lqr"],
        row["monte_carlo"]["lqr"],
        row["multipliers"].get("lqr MuJoCo"),
        cost_fn=cost_fn,
        converged=row["converged"],
    )


def _monte_carlo_step_cell(row: dict) -> str:
    """The LQR Monte Carlo's step with the nominal hop's cost ratio there and, where finer, at
    MONTE_CARLO_TIMESTEP, e.g. "6.25e-05 (1.038; 10.910)"."""
    step, there = row["monte_carlo_step"], row["nominal_at_monte_carlo_step"]["cost_ratio"]
    coarse = "" if step["timestep"] == rb.MONTE_CARLO_TIMESTEP else f"; {step['coarse']['cost_ratio']:.3f}"
    return f"{step['timestep']:g} ({there:.3f}{coarse})"


def _ladder_cell(run: dict) -> str:
    """A nominal LQR check's step and its ladder (`robustness.resolved_nominal`), e.g. "0.00025 (1.005, 1.001)"."""
    ladder = ", ".join(f"{r['cost_ratio']:.3f}" for r in run.get("ladder", [run]))
    return f"{run['timestep']:g}{'' if run.get('resolved') else ' not resolved'} ({ladder})"


def _checks_section(results: dict) -> list[str]:
    rows = {name: lqr_verdict(r, name.rsplit("-", 1)[1]) for name, r in results.items()}
    b = verdicts.ROBUSTNESS
    passed = [name for name, v in rows.items() if v.passes]
    lines = [
        "",
        "## The checks, under the LQR",
        "",
        f"`mjhop.verify.verdicts.ROBUSTNESS`: nominal {b['nominal_hops']:.0f} hops (at the step that resolves them) "
        f"with every apex of hops 3 on "
        f"within {b['nominal_apex']:.1%} and the per-hop cost at most {b['nominal_cost_ratio']:g}x the "
        f"optimiser's; Monte Carlo survival {b['survival']:.0%}, on target at least {b['on_target']:.0%}, steady "
        f"p95 at most {b['steady_p95']:.0%}, median cost-per-energy increase at most {b['cost_increase']:.0%} "
        f"(C_therm, C_el) / {b['cost_increase_mech']:.0%} (C_mech); closed-loop multiplier (dt "
        f"{stability.CLOSED_LOOP_TIMESTEP:g}) at most {b['multiplier']:g}. **{len(passed)} of {len(rows)} pass**"
        + (f": {', '.join(passed)}." if passed else ".")
        + _reach_summary(results, rows),
        "",
        "| optimum | verdict | the misses: out of reach? (next section) |",
        "|---|---|---|",
    ]
    for name, v in rows.items():
        reach = _misses_reach(results[name], name.rsplit("-", 1)[1], v)
        cells = (
            ("PASS", "–") if v.passes else ("; ".join(v.reasons()), "; ".join(f"{k}: {w}" for k, w in reach.items()))
        )
        lines.append(f"| {name} | {cells[0]} | {cells[1]} |")
    return lines


MISS_WORDS = {"on_target": "on target", "steady_p95": "steady p95"}


def _misses_reach(row: dict, cost_fn: str, verdict: verdicts.Verdict) -> dict[str, str]:
    """Per check the LQR misses, in words, whether the study shows it out of reach of any controller within the
    torque limit: on target by `target_out_of_reach`, the steady p95 by `p95_verdict`, the cost by `cost_verdict`
    (its floor; where that is within the bound, the verdict's words on the hopper known); a miss of another
    check, an unconverged optimum or an unresolved nominal hop is not."""
    failed = verdicts.robustness_failed(verdict.measured, verdict.bounds)
    out = {}
    for key in failed:
        if key == "on_target":
            words = "out of reach" if target_out_of_reach(row) else "not shown out of reach"
        elif key == "steady_p95":
            words = "out of reach" if p95_verdict(row).startswith("out of reach") else "not shown out of reach"
        elif key.startswith("cost_increase"):
            words = cost_verdict(row, cost_fn)
            words = "out of reach" if words.startswith("out of reach") else words
        else:
            words = "not shown out of reach"
        out[MISS_WORDS.get(key, key.replace("_", " "))] = words
    if len(verdict.reasons()) > len(failed):  # not converged, or the nominal hop not resolved
        out["other"] = "not shown out of reach"
    return out


def _reach_summary(results: dict, rows: dict[str, verdicts.Verdict]) -> str:
    """The optima that miss only checks shown out of reach, and those that miss one not shown so."""
    reach = {n: _misses_reach(results[n], n.rsplit("-", 1)[1], v) for n, v in rows.items() if not v.passes}
    beyond = [n for n, r in reach.items() if set(r.values()) == {"out of reach"}]
    open_ = [n for n in reach if n not in beyond]
    text = ""
    if beyond:
        verb = "misses" if len(beyond) == 1 else "miss"
        text += f" {len(beyond)} more {verb} only checks the study shows out of reach: {', '.join(beyond)}."
    if open_:
        verb = "misses" if len(open_) == 1 else "miss"
        text += f" {len(open_)} {verb} a check not shown out of reach: {', '.join(open_)}."
    return text


def _reach_section(results: dict) -> list[str]:
    lines = [
        "",
        "## The LQR's weight, and where the target is out of reach",
        "",
        f"The LQR's weight scale is picked per optimum (`tuning.WeightTuning`: {TUNING.samples} draws with "
        f"seed {TUNING.seed}, not the reported seed 0; scales {', '.join(f'{s:g}' for s in TUNING.scales)}; the "
        f"first scale that meets the goals the weight decides is kept: at least {rb.ON_TARGET_GOAL:.0%} on target "
        f"and the median cost increase at most {TUNING.cost_increase_limit:+.0%} "
        f"({TUNING.cost_increase_limit_mech:+.0%} for C_mech) in those draws, run at dt "
        f"{rb.MONTE_CARLO_TIMESTEP:g} whatever the Monte Carlo's step, "
        f"the nominal hop ({TUNING.hops} hops, at the step that resolves it from dt {TUNING.check_timestep:g}, "
        f"as the study checks it) at most {TUNING.cost_limit:g}x the optimiser's cost and the closed "
        f"loop's largest multiplier (dt {TUNING.multiplier_timestep:g}) at most {TUNING.max_multiplier:g}; "
        f"where none does, the default {TUNING.scales[0]:g} unless "
        f"a scale within the cost limit beats it on target by {TUNING.margin:.0%}). Misses: runs of the Monte "
        "Carlo above that survive off target, by the sign of "
        "their worst steady apex error. Reach: how far the per-hop correction at its "
        "bound moves the apex, raising and lowering, in MuJoCo at the Monte Carlo's step; band: 5 % of the fall "
        "height. A direction "
        "whose reach is below the band is closed by the torque limit (the feed-forward sits at T_mmax in the "
        "share of stance shown); where the runs that miss a closed way are alone more than "
        f"{1 - rb.ON_TARGET_GOAL:.0%} of the runs, no controller within the torque limit puts "
        f"{rb.ON_TARGET_GOAL:.0%} on target, and the target is out of reach (`target_out_of_reach`). Foot at "
        "touchdown: the foot's speed as a share of the body's "
        "(`lqr.touchdown_foot_speed`); near 0 the touchdown is grazing (the leg brings the foot to rest "
        "as it arrives, sparing the impact loss) and its timing is ill-conditioned in every error that moves "
        "the foot. Steady p95 by side, where the steady p95 misses its bound: the p95 with only the too-low "
        "hops counted (each too-high one as on the apex) and with only the too-high ones; where the other side's "
        "alone meets the bound and the torque limit closes the way back from this side, that p95 is out of "
        "reach. Cost floor: the median cost increase of the first draws of the Monte Carlo above, each "
        "optimised again as a hopper of its own at the optimum's design (`mjhop.studies.floor`: the best hop "
        "the optimiser finds for it next to the optimum's motion), against the LQR's median increase per unit "
        "of fall energy, where that misses its bound; a floor above the bound puts it out of any controller's "
        "reach. Each median of draws comes with its distribution-free 95 % interval in brackets "
        "(`floor.median_interval`: order statistics). With the hopper known, where the floor is within the "
        "bound: the same draws under the LQR designed "
        "along each draw's own optimum and run on that hopper (`floor.known_hopper`), its median cost increase, "
        "on target, and the Monte Carlo's LQR (along the optimum's motion) on the same draws; the first is what "
        "the LQR reaches knowing the hopper, the gap to the last the price of not knowing it. Identified: the same "
        f"draws hop {adaptive.LEARN_HOPS} hops under the Monte Carlo's LQR, their errors are identified from "
        "those steps (`mjhop.sim.identify`, the full state measured without noise; the largest miss of an "
        "identified error beside it), and the LQR along the identified hopper's own optimum takes over "
        "(`mjhop.studies.adaptive`); its median cost increase over the hops after the switch, and on target.",
        "",
        "| optimum | weight scale (tuning: on target / cost increase / nominal cost ratio at its resolving step / "
        "multiplier per scale) | "
        "misses low / high | "
        "reach raise / lower [l0] | "
        "band [l0] | stance at T_mmax | foot at touchdown | verdict | steady p95: too low / too high only | "
        "p95 verdict | cost: LQR / floor (draws) | with the hopper known: cost (draws; on target; the LQR on "
        "those draws) | identified: cost (draws; on target; largest miss) | cost verdict |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, row in results.items():
        w, mc, r = row["lqr_weights"], row["monte_carlo"]["lqr"], row["reach"]
        fl = row.get("cost_floor") or {}
        tuning = ", ".join(
            f"{s}: {_pct(v)} / {_pct(w.get('cost_increase', {}).get(s), '+.1%')} / "
            f"{w['nominal_cost_ratio'][s]:.3f} / {_m(w['multiplier'][s])}"
            for s, v in w["on_target"].items()
        )
        lines.append(
            f"| {name} | {w['scale']:g} ({tuning}) | {_pct(mc.get('missed_low_steady'))} / "
            f"{_pct(mc.get('missed_high_steady'))} | {r['raise']['mujoco']:.4f} / {r['lower']['mujoco']:.4f} | "
            f"{r['band']:.4f} | {r['stance_at_limit']:.0%} | {_pct(row.get('touchdown_foot_speed'), '.1%')} | "
            f"{reach_verdict(row)} | {_p95_cells(row)} | {p95_verdict(row)} | "
            f"{_pct(mc.get('cost_per_energy_increase_median'), '+.1%')} / "
            + (f"{_median_cell(fl)} ({fl['converged']} of {fl['draws']})" if fl else "–")
            + f" | {_known_cell(row.get('known_hopper'))} | {_identified_cell(row.get('identified_hopper'))}"
            + f" | {cost_verdict(row, name.rsplit('-', 1)[1])} |"
        )
    return lines


def _known_cell(known: dict | None) -> str:
    """A row's known-hopper measurement: its median cost increase (converged of the draws; on target; the
    Monte Carlo's LQR on the same draws), or a dash where none was needed."""
    if not known:
        return "–"
    return (
        f"{_median_cell(known)} ({known['converged']} of {known['draws']}; "
        f"{_pct(known['on_target'])}; {_pct(known['unknown_median_increase'], '+.1%')})"
    )


def _identified_cell(learned: dict | None) -> str:
    """A row's identified-hopper measurement: its median cost increase (converged of the draws; on target; the
    largest miss of an identified error), or a dash where none was needed."""
    if not learned:
        return "–"
    return (
        f"{_median_cell(learned)} ({learned['converged']} of {learned['draws']}; "
        f"{_pct(learned['on_target'])}; {learned['identification_error']:.1e})"
    )


def _median_cell(measured: dict) -> str:
    """A median increase of draws with its 95 % interval (`floor.median_interval`), e.g. "+13.5% [+9.8, +16.0%]"."""
    low, high = measured.get("median_interval", (float("nan"), float("nan")))
    interval = f" [{low:+.1%}, {high:+.1%}]".replace("%,", ",") if np.isfinite(low) and np.isfinite(high) else ""
    return _pct(measured["median_increase"], "+.1%") + interval


def _in_words(winners: dict[tuple[str, str], str]) -> list[str]:
    """The PEA-vs-SEA table in sentences, counted from it: overall, by cost function, by transmission."""
    if not winners:
        return []

    def count(keys) -> str:
        tally = {a: sum(winners[k] == a for k in keys) for a in ("PEA", "SEA", "equal")}
        parts = [f"{a} {n}" for a, n in tally.items() if n]
        return ", ".join(parts) + ("," if len(parts) > 1 else "") + f" of {len(keys)}"

    pea = sum(v == "PEA" for v in winners.values())
    sea = sum(v == "SEA" for v in winners.values())
    ties = sum(v == "equal" for v in winners.values())
    equal = f" (equal in {ties})" if ties else ""
    by_cost = "; ".join(f"C_{c}: {count([k for k in winners if k[1] == c])}" for c in COST_FUNCTIONS)
    by_transmission = "; ".join(f"{t}: {count([k for k in winners if k[0] == t])}" for t in TRANSMISSIONS)
    return [
        f"In words: with the same controller on both, PEA is on target more often in {pea} of the "
        f"{len(winners)} (transmission, cost) pairs and SEA in {sea}{equal}; the conjecture that PEA's energy-optimal "
        f"motions are the more fragile holds in the {sea} where SEA is ahead. By cost function: {by_cost}. By "
        f"transmission: {by_transmission}."
    ]


def _fresh(row: dict, sol, fingerprints: dict, summary_code: str, measure: str, samples: dict[str, int]) -> bool:
    """Whether a published row is of this optimum, today's code and settings, and these sample sizes."""
    return (
        row.get("content_sha256") == sol.content_sha256()
        and row.get("controllers") == fingerprints
        and row.get("summary_code") == summary_code
        and _tuned_as(row, TUNING)
        and "reach" in row
        and row["multipliers"].get("lqr MuJoCo timestep") == stability.CLOSED_LOOP_TIMESTEP
        and row["multipliers"].get("measure") == measure
        and all(row["monte_carlo"][m].get("runs") == samples[m] for m in CONTROLLERS)
        and _stepped_as_ruled(row)
    )


def _stepped_as_ruled(row: dict) -> bool:
    """Whether a row's Monte Carlos ran at the steps today's rule gives from the runs it records: the LQR's at
    `robustness.monte_carlo_step`'s, the others at `robustness.MONTE_CARLO_TIMESTEP`."""
    step = row.get("monte_carlo_step") or {}
    ruled = rb.recorded_monte_carlo_step(row["nominal"]["lqr"], step)
    steps = {m: row["monte_carlo"][m].get("timestep") for m in CONTROLLERS}
    expected = {"open-loop": rb.MONTE_CARLO_TIMESTEP, "tracking": rb.MONTE_CARLO_TIMESTEP, "lqr": ruled}
    return ruled is not None and step["timestep"] == ruled and steps == expected


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--optima", type=Path, default=Path("models/optima"))
    ap.add_argument("--out", type=Path, default=Path("results/robustness"))
    ap.add_argument("--samples", type=int, default=200)
    ap.add_argument("--lqr-samples", type=int, help="draws under the LQR (default: --samples)")
    ap.add_argument("--hops", type=int, default=20)
    ap.add_argument("--floor-draws", type=int, default=FLOOR_DRAWS, help="draws re-optimised for the cost floor")
    ap.add_argument(
        "--runs",
        type=Path,
        default=Path("results/robustness-runs"),
        help="folder of the saved Monte Carlo runs, resumed from and kept per optimum and controller",
    )
    args = ap.parse_args()
    for name in ("samples", "lqr_samples", "hops", "floor_draws"):
        value = getattr(args, name)
        if value is not None and value < 1:
            ap.error(f"--{name.replace('_', '-')} {value}: need at least 1")
    samples = {mode: args.samples for mode in CONTROLLERS} | {"lqr": args.lqr_samples or args.samples}
    sols = load_dir(args.optima)
    path = args.out / "robustness.json"
    results = json.loads(path.read_text()) if path.exists() else {}
    order = [f"{t}-{a}-{c}" for t in TRANSMISSIONS for a in ACTUATORS for c in COST_FUNCTIONS]
    args.out.mkdir(parents=True, exist_ok=True)
    fingerprints = {mode: rb.controller_fingerprint(mode) for mode in CONTROLLERS}
    measure = rb.measurement_fingerprint()
    summary_code = rb.summary_fingerprint()
    names = [n for n in order if n in sols]
    with Progress() as progress:
        rows = progress.add_task("rows", total=len(names))
        for name in names:
            row = results.get(name, {})
            progress.update(rows, description=name)
            if not _fresh(row, sols[name], fingerprints, summary_code, measure, samples):
                t0 = time.perf_counter()
                results[name] = study(sols[name], samples, args.hops, row or None, args.runs / name)
                results[name]["wall_s"] = time.perf_counter() - t0
                results[name]["mujoco"] = mujoco.__version__  # also in the fingerprints: shown for the reader
                progress.console.print(name, f"{results[name]['wall_s']:.0f} s")
                atomic_write_text(path, dumps(results, indent=1))
            progress.advance(rows)
    results = {n: results[n] for n in order if n in results and n in sols}
    for name, row in results.items():  # a property of the optimum itself: cheap, always from the shipped one
        row["touchdown_foot_speed"] = lqr.touchdown_foot_speed(sols[name])
    with Progress() as progress:
        for name, row in results.items():
            for field, needed, key, compute in per_draw_measures(
                sols[name], row, samples["lqr"], args.floor_draws, args.hops, progress
            ):
                if not needed():
                    row.pop(field, None)
                elif (row.get(field) or {}).get("of") != key():
                    row[field] = compute()
                    atomic_write_text(path, dumps(results, indent=1))
    atomic_write_text(path, dumps(results, indent=1))
    atomic_write_text(args.out / "robustness.md", markdown(results, samples, args.hops))
    print(args.out / "robustness.md")


if __name__ == "__main__":
    main()
