"""The commands that check: `mjhop check` (re-integration), `validate` (MuJoCo replay), `robustness` (a study)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from mjhop.cli.app import (
    SOLUTIONS_HELP,
    ProgressBar,
    app,
    check_executor,
    fail,
    load_all,
    not_optimum_note,
)

if TYPE_CHECKING:
    from mjhop.solution import Solution


@app.command()
def check(
    solutions: Annotated[list[Path], typer.Argument(help=SOLUTIONS_HELP)],
    as_json: Annotated[bool, typer.Option("--json", help="print one JSON object per solution, one per line")] = False,
) -> None:
    """Re-integrate optima with an adaptive stiff integrator; exit 1 unless each one converged and meets the
    re-integration requirement (`mjhop.verify.verdicts.REINTEGRATION`: apex within 0.01 %, cost within 0.1 %)."""
    from mjhop.fileio import dumps
    from mjhop.verify import accuracy

    failed = 0
    for path, sol in zip(solutions, load_all(solutions), strict=True):
        record = accuracy.check(sol)
        verdict = accuracy.verdict(record, converged=sol.converged)
        failed += not verdict.passes
        if as_json:
            numbers = {k: v for k, v in record.items() if k != "error"}
            typer.echo(dumps({"name": sol.name, "file": str(path), **numbers, **verdict.to_dict()}))
        elif "apex_error" not in record:
            typer.echo(f"{sol.name}{not_optimum_note(sol)}: {verdict.line()}")
        else:
            cost = record["costs_smoothed"][sol.problem.cost_fn]
            typer.echo(
                f"{sol.name}{not_optimum_note(sol)}: apex {record['apex_height']:.5f} ({record['apex_error']:+.2e}), "
                f"cost {cost:.5f} vs {sol.cost:.5f} ({record['cost_rel_error']:+.2e}); {verdict.line()}"
            )
    if failed:
        raise typer.Exit(1)


@app.command()
def validate(
    solutions: Annotated[list[Path], typer.Argument(help=SOLUTIONS_HELP)],
    hops: Annotated[int, typer.Option(help="hops to replay open loop")] = 1,
    actuation: Annotated[str, typer.Option(help="callback (the optimiser's smoothed friction) or native")] = "callback",
    timestep: Annotated[float, typer.Option(help="largest time step [time units]")] = 1e-4,
    as_json: Annotated[bool, typer.Option("--json", help="print one JSON object per solution, one per line")] = False,
) -> None:
    """Replay optima open loop in MuJoCo and compare apex, period, costs and energy books; exit 1 unless each
    one converged, completed every hop, and its first hop meets the MuJoCo requirement (`mjhop.verify.verdicts.REPLAY`:
    apex within 0.5 %, every cost within 2 %, energy books closed to 1e-3)."""
    from mjhop.fileio import dumps
    from mjhop.sim.mjcf import SimOptions
    from mjhop.sim.replay import ReplayOptions, replay, replay_sim
    from mjhop.verify import verdicts

    options = ReplayOptions(hops=hops, form=actuation, sim=SimOptions(timestep=timestep))
    loaded = load_all(solutions)
    for sol in loaded:  # every step checked before any replay prints (a diverging step reads as wrong physics)
        replay_sim(sol, options)
    failed = 0
    for path, sol in zip(solutions, loaded, strict=True):
        summary = replay(sol, options).summary()
        verdict = verdicts.replay(summary, converged=sol.converged)
        failed += not verdict.passes
        if as_json:
            typer.echo(
                dumps(
                    {
                        **summary,
                        "file": str(path),
                        "converged": sol.converged,
                        "status": sol.status,
                        **verdict.to_dict(),
                    }
                )
            )
        else:
            typer.echo(_validation_text(sol.name + not_optimum_note(sol), summary))
            typer.echo(f"  {verdict.line()}")
    if failed:
        raise typer.Exit(1)


def _validation_text(name: str, s: dict) -> str:
    lines = [f"{name} ({s['actuation']} actuation, dt {s['timestep']:.3g}):"]
    for hop in s["hops"]:
        errs = " ".join(f"{k} {v:+.2%}" for k, v in hop["cost_rel_errors"].items() if v is not None)
        lines.append(
            f"  hop {hop['index']}: apex {hop['apex_height']:.5f} ({hop['apex_error']:+.2e}) "
            f"period {hop['period']:.4f} td foot v {hop['touchdown_foot_velocity']:+.4f} "
            f"costs vs optimiser: {errs}; energy residual {hop['books']['residual_rel']:+.1e}"
        )
    if "books_vs_optimiser" in s:
        terms = " ".join(f"{k} {v['sim']:.4f} ({v['opt']:.4f})" for k, v in s["books_vs_optimiser"].items())
        lines.append(f"  energy books of hop 0, MuJoCo (optimiser): {terms}")
        lines.append(
            f"  touchdown loss {s['touchdown_loss']:.4f} ({s['touchdown_loss_opt']:.4f}), "
            f"soft contact returns {s['stance_contact_work']:.4f} in stance"
        )
    if s.get("growth_per_hop") is not None:
        lines.append(f"  open-loop growth per hop: {s['growth_per_hop']:.3g}")
    if s["failure"]:
        lines.append(f"  FAILED: {s['failure']}")
    if s["warnings"]:
        lines.append(f"  MuJoCo warnings: {', '.join(s['warnings'])}")
    return "\n".join(lines)


@app.command()
def robustness(
    solution: Annotated[Path, typer.Argument(help="a solution .json")],
    mode: Annotated[str, typer.Option(help="open-loop, tracking (the baselines) or lqr")] = "tracking",
    param: Annotated[list[str] | None, typer.Option(help="one-at-a-time grid NAME=FROM:TO:COUNT (relative)")] = None,
    samples: Annotated[
        int, typer.Option(help="Monte Carlo samples (5 % normal errors on k, zeta, m1, m2, j_rot, T_f)")
    ] = 0,
    hops: Annotated[int, typer.Option(help="hops per run")] = 20,
    seed: Annotated[int, typer.Option(help="Monte Carlo seed")] = 0,
    timestep: Annotated[float, typer.Option(help="time step [time units]")] = 1e-3,
    resolve_step: Annotated[
        bool,
        typer.Option(
            help="run at the step that resolves the nominal hop under the LQR instead (--mode lqr; the robustness "
            "study's rule: 1e-3 unless the hop needs a finer one)"
        ),
    ] = False,
    weight_scale: Annotated[
        float | None,
        typer.Option(help="the LQR's weight scale (--mode lqr; the study's tuned scale is in docs/robustness)"),
    ] = None,
    executor: Annotated[str, typer.Option(help="local or dask")] = "local",
    address: Annotated[str | None, typer.Option(help="Dask scheduler, e.g. tcp://host:8786")] = None,
    out: Annotated[Path | None, typer.Option(help="folder for resumable chunks and the table")] = None,
    require_survival: Annotated[
        float | None, typer.Option(help="exit 1 unless at least this fraction of runs survives every hop")
    ] = None,
    require_on_target: Annotated[
        float | None,
        typer.Option(
            help="exit 1 unless at least this fraction of runs keeps every apex within 5 % of the apex height"
        ),
    ] = None,
    require_on_target_fall: Annotated[
        float | None,
        typer.Option(
            help="exit 1 unless at least this fraction of runs keeps every apex of hops 3 on within 5 % of the fall "
            "height (the robustness study's check)"
        ),
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="print one JSON object")] = False,
) -> None:
    """Robustness of an optimum to parameter errors, open loop or under tracking control; with a
    --require-* option, a verdict: exit 1 when the study misses it."""
    from dataclasses import replace

    import numpy as np

    from mjhop.fileio import atomic_write_text, check_output_folder, dumps
    from mjhop.sim import lqr
    from mjhop.studies import robustness as rb

    check_executor(executor, address)
    given = {
        "survival": ("--require-survival", require_survival),
        "on_target": ("--require-on-target", require_on_target),
        "on_target_fall_steady": ("--require-on-target-fall", require_on_target_fall),
    }
    requirements = {key: value for key, (_, value) in given.items() if value is not None}
    for key, value in requirements.items():
        if not 0 <= value <= 1:
            fail(f"{given[key][0]} {value}: give a fraction in [0, 1]")
    if samples < 0:
        fail(f"--samples {samples}: give 0 or more")
    if out is not None:
        check_output_folder(out)
    if weight_scale is not None and mode != "lqr":
        fail(f"--weight-scale {weight_scale:g}: only the LQR has a weight (add --mode lqr)")
    (sol,) = load_all([solution])
    weights = lqr.Weights() if weight_scale is None else replace(lqr.Weights(), scale=weight_scale)
    options = rb.StudyOptions(mode=mode, hops=hops, timestep=timestep, weights=weights)
    if resolve_step:
        if mode != "lqr":  # open loop and the baselines drift off the nominal hop, so their ladder never settles
            fail(f"--resolve-step picks the step on the nominal hop under the LQR: add --mode lqr (not {mode})")
        if timestep != rb.MONTE_CARLO_TIMESTEP:
            fail(f"--resolve-step picks the step from {rb.MONTE_CARLO_TIMESTEP:g}: leave --timestep out")
        options = rb.at_monte_carlo_step(sol, options)
    grids = rb.parse_grids(param or [])
    rb.check_study_size(sum(len(v) for v in grids.values()) + samples, hops, sol.problem.actuator)
    parts = [rb.one_at_a_time(grids)] if grids else []
    if samples:
        parts.append(rb.monte_carlo(samples, seed, rb.DEFAULT_SPREAD))
    errors = np.vstack(parts) if parts else rb.errors_matrix([{}])
    rb.check_errors(errors, sol.params, options)
    with ProgressBar() as bar:
        runs = rb.run_study(solution, errors, options, out, executor=executor, address=address, progress=bar)
    summary = {
        "name": sol.name,
        "converged": sol.converged,
        "mode": mode,
        "hops": hops,
        "timestep": options.timestep,
        **rb.summary(runs, sol, hops),
    }
    misses = [f"{k} {summary[k]:.1%} below {v:.1%}" for k, v in requirements.items() if not summary[k] >= v]
    if requirements:
        summary.update(passes=not misses and sol.converged, requirements=requirements, misses=misses)
    rows = rb.table(runs, sol, hops)
    if out is not None:
        atomic_write_text(out / "summary.json", dumps({**summary, "runs_table": rows}, indent=1))
    if as_json:
        typer.echo(dumps(summary))
    else:
        typer.echo(
            f"{sol.name}{not_optimum_note(sol)} ({mode}, {hops} hops, dt {options.timestep:g}): survival "
            f"{summary['survival']:.1%}, on "
            f"target from hop {rb.STEADY_FROM + 1} {summary['on_target_fall_steady']:.1%} (within "
            f"{rb.ON_TARGET:.0%} of the fall height) / {summary['on_target_steady']:.1%} (of the apex height), apex "
            f"error p95 {_pct(summary['apex_error_p95'])}, median cost increase "
            f"{_pct(summary['cost_increase_median'], '+.2%')}, "
            f"{summary['steps_per_s']:.3g} steps/s"
        )
        if len(rows) <= 60:
            for r in rows:
                typer.echo(
                    f"  {r['errors']:>28}: {r['hops']}/{r['of']} hops, apex err max "
                    f"{_pct(r['apex_error_max'])}, cost {_pct(r['cost_increase'], '+.2%')}, at torque "
                    f"limit {r['saturated']:.0%}"
                )
        if requirements:
            typer.echo(
                "PASS"
                if summary["passes"]
                else "FAIL: " + "; ".join(misses + ([] if sol.converged else ["not converged, not an optimum"]))
            )
    if requirements and not summary["passes"]:
        raise typer.Exit(1)


def _pct(value: float, spec: str = ".2%") -> str:
    """A fraction as a percentage, or "–" where it is not a number (a run that made no hop)."""
    import math

    return format(value, spec) if isinstance(value, float) and math.isfinite(value) else "–"


@app.command()
def compare(
    study: Annotated[Path, typer.Argument(help="a folder of optima to judge, e.g. a `mjhop reproduce` folder")],
    reference: Annotated[Path, typer.Argument(help="a folder of reference optima")] = Path("models/optima"),
) -> None:
    """Judge a study's optima against reference optima of the same problems; exit 1 unless every reference
    problem has a converged optimum in STUDY of the same problem at most `verdicts.AS_GOOD` dearer (cheaper
    passes). Prints each one's cost, the reference's, the relative difference, k and n, and where the two
    differ (by more than 1e-6), both re-integrated: the verdict is on the optimiser's cost, while a difference
    smaller than the mesh's own error (up to `verdicts.REINTEGRATION`'s bound) can go the other way in the
    physics, so the line says which is cheaper there."""
    from mjhop.solution import load
    from mjhop.verify import verdicts

    refs = sorted(reference.glob("*.json")) if reference.is_dir() else []
    if not refs:
        fail(f"{reference}: no solution .json files there; give a folder of optima such as models/optima")
    if not study.is_dir():
        fail(f"{study}: not a folder; give the folder a study wrote its optima to (mjhop reproduce --out)")
    failed = 0
    tally = {"equal": 0, "cheaper": 0, "dearer": 0}
    for path in refs:
        ref = load(path)
        mine_path = study / path.name
        if not mine_path.exists():
            failed += 1
            typer.echo(f"{ref.name}: FAIL: no {path.name} in {study}")
            continue
        mine = load(mine_path)
        same = mine.problem.same_nlp(ref.problem) and (mine.sigma, mine.alpha) == (ref.sigma, ref.alpha)
        verdict = verdicts.as_good(mine.cost, ref.cost, converged=mine.converged, same_problem=same)
        failed += not verdict.passes
        excess = verdict.measured["cost"]
        tally["equal" if abs(excess) <= 1e-6 else "cheaper" if excess < 0 else "dearer"] += 1
        typer.echo(
            f"{ref.name}{not_optimum_note(mine)}: cost {mine.cost:.6g} vs {ref.cost:.6g} ({excess:+.2e}), "
            f"k {mine.k:.4g} ({ref.k:.4g}), n {mine.n:.4g} ({ref.n:.4g}); {verdict.line()}"
        )
        if same and mine.converged and abs(excess) > 1e-6:
            typer.echo(_reintegrated_line(mine, ref))
    typer.echo(
        f"{len(refs)} reference optima: {tally['equal']} equal to 1e-6, {tally['cheaper']} cheaper, "
        f"{tally['dearer']} dearer; {failed} failing"
    )
    if failed:
        raise typer.Exit(1)


def _reintegrated_line(mine: Solution, ref: Solution) -> str:
    """Both optima re-integrated (`verify.accuracy.check`: one hop from the apex by a dense integrator): each
    cost [m0 g l0] to the next apex, their relative difference, and each apex error [-] (a higher apex costs
    more, so the two are read together)."""
    from mjhop.verify.accuracy import check as reintegration

    got, want = reintegration(mine), reintegration(ref)
    if "error" in got or "error" in want:
        return f"  re-integrated: failed ({got.get('error') or want.get('error')})"
    cost, ref_cost = (r["costs_smoothed"][mine.problem.cost_fn] for r in (got, want))
    return (
        f"  re-integrated: cost {cost:.6g} vs {ref_cost:.6g} ({(cost - ref_cost) / abs(ref_cost):+.2e}), "
        f"apex error {got['apex_error']:+.1e} vs {want['apex_error']:+.1e}"
    )
