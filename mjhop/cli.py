"""The `mjhop` command line: composes library calls, owns progress bars and exit codes.

Exit codes: 0 when the command did what it was asked and every check it makes passed; 1 when a check failed
(a verdict below the requirement in `mjhop.verify.verdicts`, an unconverged optimum, a replay that stopped hopping);
2 for a user error (a bad value, a bad file, an impossible output path, an unreachable scheduler): one line
on stderr, no traceback, raised from an option or from deep inside a library call alike (`_Commands`).
"""

from __future__ import annotations

import json
import signal
import sys
import time
import warnings
from dataclasses import asdict, replace
from pathlib import Path
from typing import Annotated

import typer
from typer.core import TyperGroup

from mjhop.errors import UserInputError
from mjhop.model.params import COST_FUNCTIONS, Actuator, CostFunction, TransmissionName

try:
    from typer import _click as _click_lib  # the click that Typer runs on: its own copy in newer Typer
except ImportError:  # pragma: no cover - Typer on the click package
    import click as _click_lib


class _Commands(TyperGroup):
    """Runs a command so that a user's error ends as one line and exit code 2: `UserInputError` (values,
    files, output paths, schedulers), the operating system's refusals (`OSError`: a path that cannot be
    read or written) and the command line's own usage errors (an unknown option, a value of the wrong type).
    Warnings that libraries raise are printed as one line each instead of their stack."""

    def make_context(self, info_name, args, parent=None, **extra):
        try:
            return super().make_context(info_name, args, parent=parent, **extra)
        except _click_lib.exceptions.UsageError as exc:
            _fail(f"{exc.format_message()} (see mjhop -h)")

    def invoke(self, ctx):
        import numpy as np

        with warnings.catch_warnings(record=True) as caught, np.errstate(all="ignore"):
            warnings.simplefilter("default")
            try:
                return super().invoke(ctx)
            except _click_lib.exceptions.UsageError as exc:
                where = f"mjhop {ctx.invoked_subcommand} -h" if ctx.invoked_subcommand else "mjhop -h"
                _fail(f"{exc.format_message()} (see {where})")
            except UserInputError as exc:
                _fail(str(exc).splitlines()[0] if str(exc) else type(exc).__name__)
            except OSError as exc:
                _fail(f"{exc.filename}: {exc.strerror or exc}" if exc.filename else str(exc))
            finally:
                for message in dict.fromkeys(f"{w.category.__name__}: {w.message}" for w in caught):
                    typer.echo(f"mjhop: warning: {message}", err=True)


app = typer.Typer(
    cls=_Commands,
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    context_settings={"help_option_names": ["-h", "--help"]},
    help="Energy-optimal hopping: PEA vs SEA.",
)

DEFAULT_OUT = Path("results")


def _version(value: bool) -> None:
    if value:
        from importlib.metadata import version

        typer.echo(f"mjhop {version('mjhop')}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[
        bool, typer.Option("--version", callback=_version, is_eager=True, help="print the version and exit")
    ] = False,
) -> None:
    """Energy-optimal hopping: PEA vs SEA."""


def _fail(message: str, code: int = 2) -> None:
    typer.echo(f"mjhop: error: {message}", err=True)
    raise typer.Exit(code)


class _Progress:
    """A rich progress bar per stage, on stderr."""

    def __init__(self) -> None:
        from rich.console import Console
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

        self._bar = Progress(
            TextColumn("{task.description:>14}"),
            BarColumn(),
            MofNCompleteColumn(),
            TimeElapsedColumn(),
            console=Console(stderr=True),
            transient=False,
        )
        self._tasks: dict[str, int] = {}

    def __enter__(self):
        self._bar.__enter__()
        return self

    def __exit__(self, *exc):
        return self._bar.__exit__(*exc)

    def __call__(self, stage: str, done: int, total: int) -> None:
        if stage not in self._tasks:
            self._tasks[stage] = self._bar.add_task(stage, total=total)
        self._bar.update(self._tasks[stage], completed=done, total=total)


def _options(starts: int, linear_solver: str = "mumps"):
    from mjhop.ocp.options import SolverOptions, check_linear_solver

    if starts < 1:
        _fail(f"--starts {starts}: need at least 1 start")
    try:
        options = SolverOptions(starts=starts, linear_solver=linear_solver)
        check_linear_solver(linear_solver)
    except ValueError as exc:
        _fail(f"--linear-solver: {exc}")
    return options


LINEAR_SOLVER_HELP = "IPOPT's linear solver: mumps (shipped), or ma27/ma57/... where HSL's libhsl.so is installed"


def _check_executor(executor: str, address: str | None) -> None:
    from mjhop.executor import check_address

    if executor not in ("local", "dask") or (executor == "dask" and not address):
        _fail(f"--executor {executor}: use local, or dask with --address tcp://HOST:PORT")
    if executor == "dask":
        check_address(address)


def _jobs(jobs: int | None) -> int:
    import os

    if jobs is not None and jobs < 1:
        _fail(f"--jobs {jobs}: need at least 1 job")
    return jobs or max(1, len(os.sched_getaffinity(0)))


@app.command()
def optimize(
    actuator: Annotated[Actuator, typer.Option(help="the actuator")],
    cost: Annotated[CostFunction, typer.Option(help="the cost function")],
    transmission: Annotated[TransmissionName, typer.Option(help="the paper's transmission")],
    starts: Annotated[int, typer.Option(help="cold starts")] = 8,
    fix_k: Annotated[float | None, typer.Option(help="hold the stiffness k [m0 g / l0]")] = None,
    fix_nr: Annotated[float | None, typer.Option(help="hold the gearbox ratio n_r [-]")] = None,
    out: Annotated[Path, typer.Option(help="directory for the solution files")] = DEFAULT_OUT,
    jobs: Annotated[int | None, typer.Option(help="worker processes (default: all cores)")] = None,
    linear_solver: Annotated[str, typer.Option(help=LINEAR_SOLVER_HELP)] = "mumps",
) -> None:
    """Optimise one hop; neighbouring solutions already in OUT serve as warm starts."""
    from mjhop.fileio import check_output_folder
    from mjhop.model.problem import make_problem
    from mjhop.ocp import search
    from mjhop.solution import load_dir

    problem = make_problem(actuator.value, cost.value, transmission.value, fix_k=fix_k, fix_nr=fix_nr)
    options = _options(starts, linear_solver)
    check_output_folder(out)
    existing = load_dir(out) if out.exists() else {}
    warm = {problem.name: search.warm_guesses(problem, existing, related_only=False)}
    with _Progress() as bar:
        sols = search.solve_many(
            [problem], options, jobs=_jobs(jobs), progress=bar, warm=warm, siblings=existing.values()
        )
    sol = sols.get(problem.name)
    if sol is None:
        _fail("no start returned a trajectory", code=1)
    path = sol.save(out)
    state = "converged" if sol.converged else f"NOT CONVERGED ({sol.status})"
    if not sol.converged and sol.feasible:
        state += f", not an optimum: the cheapest feasible design known is {sol.trajectory.label}"
    typer.echo(
        f"{problem.name}: {state}; cost {sol.cost:.4f} (exact {sol.cost_exact:.4f}) k {sol.k:.4g} "
        f"n {sol.n:.4g} period {sol.period:.3f} -> {path}"
    )
    if not sol.converged:
        raise typer.Exit(1)


@app.command()
def reproduce(
    out: Annotated[Path, typer.Option(help="directory for solutions, summary and report")] = DEFAULT_OUT,
    jobs: Annotated[int | None, typer.Option(help="worker processes (default: all cores)")] = None,
    force: Annotated[bool, typer.Option(help="re-solve problems already solved in OUT")] = False,
    starts: Annotated[int, typer.Option(help="cold starts per problem")] = 8,
    retry_unconverged: Annotated[
        bool,
        typer.Option(
            help="solve saved unconverged problems again; "
            "--no-retry-unconverged keeps them (as the cheapest feasible design known)"
        ),
    ] = True,
    chain: Annotated[
        bool, typer.Option(help="solve each new optimum once more from its neighbours' optima (about 16 min)")
    ] = True,
    release_siblings: Annotated[
        bool,
        typer.Option(
            help="release an unconverged problem from its siblings' optima too, each held first "
            "(two calls per sibling, each up to 2 x 5 CPU min)"
        ),
    ] = False,
    refine: Annotated[
        bool,
        typer.Option(help="re-solve an optimum whose re-integration misses the accuracy requirement on 72/60/72"),
    ] = True,
    linear_solver: Annotated[str, typer.Option(help=LINEAR_SOLVER_HELP)] = "mumps",
) -> None:
    """Solve the paper's 18 problems (resuming), the fixed-design checks, and write the summary."""
    from mjhop.fileio import check_output_folder
    from mjhop.studies import reproduce as rep

    check_output_folder(out)
    t0 = time.perf_counter()
    with _Progress() as bar:
        options = _options(starts, linear_solver)
        refine_grid = options.refine_grid if refine else None
        options = replace(options, release_siblings=release_siblings, refine_grid=refine_grid)
        result = rep.run(
            out,
            options=options,
            jobs=_jobs(jobs),
            force=force,
            progress=bar,
            retry_unconverged=retry_unconverged,
            chain=chain,
        )
    typer.echo(result.summary_markdown)
    from mjhop.present.report import build

    files = build(out)
    for note in files.notes:
        typer.echo(f"note: {note}", err=True)
    typer.echo(
        f"wrote {out / 'summary.md'}, {out / 'summary.csv'} and {files.report} in {time.perf_counter() - t0:.0f} s"
    )
    if not result.all_converged:
        raise typer.Exit(1)


SOLUTIONS_HELP = "solution .json files (each checked whole before any is simulated)"


def _load_all(paths: list[Path]):
    """Every solution, loaded and checked before any work starts (a bad file stops the command at once)."""
    from mjhop.solution import load

    return [load(p) for p in paths]


def _state(sol) -> str:
    return "" if sol.converged else f" [NOT CONVERGED ({sol.status}): not an optimum]"


@app.command()
def check(
    solutions: Annotated[list[Path], typer.Argument(help=SOLUTIONS_HELP)],
    as_json: Annotated[bool, typer.Option("--json", help="print one JSON object per solution, one per line")] = False,
) -> None:
    """Re-integrate optima with an adaptive stiff integrator; exit 1 unless each one converged and meets the
    re-integration requirement (`mjhop.verify.verdicts.REINTEGRATION`: apex within 0.1 %, cost within 0.5 %)."""
    from mjhop.fileio import dumps
    from mjhop.verify import verdicts
    from mjhop.verify.integrate import reintegrate

    failed = 0
    for path, sol in zip(solutions, _load_all(solutions), strict=True):
        try:
            res = reintegrate(sol)
        except RuntimeError as exc:
            res, verdict = None, verdicts.Verdict("re-integration", sol.converged, (str(exc),), verdicts.REINTEGRATION)
        else:
            verdict = verdicts.reintegration(res.apex_error, res.cost_rel_error, converged=sol.converged)
        failed += not verdict.passes
        if as_json:
            typer.echo(
                dumps({"name": sol.name, "file": str(path), **(asdict(res) if res else {}), **verdict.to_dict()})
            )
        elif res is None:
            typer.echo(f"{sol.name}{_state(sol)}: {verdict.line()}")
        else:
            cost = res.costs_smoothed[sol.problem.cost_fn]
            typer.echo(
                f"{sol.name}{_state(sol)}: apex {res.apex_height:.5f} ({res.apex_error:+.2e}), cost "
                f"{cost:.5f} vs {sol.cost:.5f} ({res.cost_rel_error:+.2e}); {verdict.line()}"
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
    from mjhop.sim.replay import ReplayOptions, replay
    from mjhop.verify import verdicts

    options = ReplayOptions(hops=hops, form=actuation, sim=SimOptions(timestep=timestep))
    failed = 0
    for path, sol in zip(solutions, _load_all(solutions), strict=True):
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
            typer.echo(_validation_text(sol.name + _state(sol), summary))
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


def _replay_for_show(solution: Path, hops: int, mode: str, actuation: str):
    """(solution, replay, verdict) of an open-loop replay for a recording or a video."""
    from mjhop.sim.replay import ReplayOptions, replay
    from mjhop.verify import verdicts

    if mode != "open-loop":
        _fail(
            f"--mode {mode!r}: recordings and videos are of open-loop replays (tracking control runs in "
            "`mjhop robustness --mode tracking`)"
        )
    options = ReplayOptions(hops=hops, form=actuation)
    (sol,) = _load_all([solution])
    result = replay(sol, options)
    return sol, result, verdicts.replay(result.summary(), converged=sol.converged)


@app.command("replay")
def replay_cmd(
    solution: Annotated[Path, typer.Argument(help="a solution .json")],
    hops: Annotated[int, typer.Option(help="hops to replay")] = 3,
    mode: Annotated[str, typer.Option(help="open-loop")] = "open-loop",
    actuation: Annotated[str, typer.Option(help="callback or native")] = "callback",
    rerun: Annotated[Path | None, typer.Option(help="write a Rerun recording (.rrd) here")] = None,
) -> None:
    """Replay an optimum in MuJoCo and log it (3-D scene, time series, energies, costs) to Rerun; exit 1
    unless the replay passes as in `mjhop validate` (the recording is written either way)."""
    from mjhop.fileio import check_output_file
    from mjhop.present.viz import log_replay

    if rerun is not None:
        check_output_file(rerun)
    sol, result, verdict = _replay_for_show(solution, hops, mode, actuation)
    path = check_output_file(rerun or Path(f"{sol.name}.rrd"))
    log_replay(result, sol, path)
    typer.echo(
        f"{sol.name}{_state(sol)}: {len(result.hops)} of {hops} hops, {verdict.line()} -> {path} "
        f"(open with `rerun {path}`)"
    )
    if not verdict.passes:
        raise typer.Exit(1)


@app.command()
def video(
    solution: Annotated[Path, typer.Argument(help="a solution .json")],
    out: Annotated[Path, typer.Option(help="mp4 file to write")] = Path("hop.mp4"),
    hops: Annotated[int, typer.Option(help="hops to show")] = 2,
    width: Annotated[int, typer.Option(help="pixels")] = 640,
    height: Annotated[int, typer.Option(help="pixels")] = 480,
    fps: Annotated[int, typer.Option(help="frames per second")] = 30,
    speed: Annotated[float, typer.Option(help="simulated time units per second of video")] = 1.0,
    gl: Annotated[str, typer.Option(help="MuJoCo's off-screen OpenGL backend: egl or osmesa")] = "egl",
) -> None:
    """Render an open-loop replay (native actuation) of an optimum off-screen to an mp4; exit 1 unless the
    replay passes as in `mjhop validate --actuation native` (the video is written either way)."""
    import os

    from mjhop.fileio import check_output_file

    if gl not in ("egl", "osmesa"):
        _fail(f"--gl {gl!r}: use egl or osmesa")
    if "mujoco" not in sys.modules:
        os.environ["MUJOCO_GL"] = gl  # read by MuJoCo when it is first imported, just below
    from mjhop.present import video as vid

    check_output_file(out)
    options = vid.VideoOptions(width=width, height=height, fps=fps, speed=speed)
    sol, result, verdict = _replay_for_show(solution, hops, "open-loop", "native")
    try:
        path = vid.write(result, sol, out, options)
    except vid.RenderingError as exc:
        _fail(str(exc))
    typer.echo(f"{sol.name}{_state(sol)}: {len(result.hops)} of {hops} hops, {verdict.line()} -> {path}")
    if not verdict.passes:
        raise typer.Exit(1)


@app.command()
def report(
    directory: Annotated[Path, typer.Argument(help="the output folder of `mjhop reproduce`")] = DEFAULT_OUT,
    media: Annotated[bool, typer.Option(help="render videos and a Rerun recording")] = True,
) -> None:
    """Rebuild DIR/report.md (figures, tables, videos) from saved results, without re-solving."""
    from mjhop.fileio import check_output_folder
    from mjhop.present.report import build

    if not directory.is_dir():
        _fail(f"{directory}: no such folder (run `mjhop reproduce --out {directory}` first)")
    check_output_folder(directory)
    try:
        files = build(directory, media=media)
    except FileNotFoundError as exc:
        _fail(str(exc))
    typer.echo(
        f"wrote {files.report} with {len(files.figures)} figures, {len(files.videos)} videos, "
        f"{len(files.recordings)} recordings"
    )
    for note in files.notes:
        typer.echo(f"note: {note}", err=True)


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
    executor: Annotated[str, typer.Option(help="local or dask")] = "local",
    address: Annotated[str | None, typer.Option(help="Dask scheduler, e.g. tcp://host:8786")] = None,
    out: Annotated[Path | None, typer.Option(help="folder for resumable chunks and the table")] = None,
    require_survival: Annotated[
        float | None, typer.Option(help="exit 1 unless at least this fraction of runs survives every hop")
    ] = None,
    require_on_target: Annotated[
        float | None, typer.Option(help="exit 1 unless at least this fraction of runs stays on target")
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="print one JSON object")] = False,
) -> None:
    """Robustness of an optimum to parameter errors, open loop or under tracking control; with a
    --require-* option, a verdict: exit 1 when the study misses it."""
    import numpy as np

    from mjhop.fileio import atomic_write_text, check_output_folder, dumps
    from mjhop.studies import robustness as rb

    _check_executor(executor, address)
    requirements = {
        k: v for k, v in (("survival", require_survival), ("on_target", require_on_target)) if v is not None
    }
    for name, value in requirements.items():
        if not 0 <= value <= 1:
            _fail(f"--require-{name.replace('_', '-')} {value}: give a fraction in [0, 1]")
    if samples < 0:
        _fail(f"--samples {samples}: give 0 or more")
    if out is not None:
        check_output_folder(out)
    (sol,) = _load_all([solution])
    options = rb.StudyOptions(mode=mode, hops=hops, timestep=timestep)
    grids = rb.parse_grids(param or [])
    rb.check_study_size(sum(len(v) for v in grids.values()) + samples, hops, sol.problem.actuator)
    parts = [rb.one_at_a_time(grids)] if grids else []
    if samples:
        parts.append(rb.monte_carlo(samples, seed, rb.DEFAULT_SPREAD))
    errors = np.vstack(parts) if parts else rb.errors_matrix([{}])
    rb.check_errors(errors, sol.params, options)
    with _Progress() as bar:
        runs = rb.run_study(solution, errors, options, out, executor=executor, address=address, progress=bar)
    summary = {"name": sol.name, "converged": sol.converged, "mode": mode, "hops": hops, **rb.summary(runs, sol, hops)}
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
            f"{sol.name}{_state(sol)} ({mode}, {hops} hops): survival {summary['survival']:.1%}, apex "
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


@app.command("sweep")
def sweep_cmd(
    quantity: Annotated[str, typer.Argument(help="n_l, apex or motor_mass")],
    start: Annotated[float, typer.Option("--from", help="first value")] = 1.0,
    stop: Annotated[float, typer.Option("--to", help="last value")] = 1000.0,
    points: Annotated[int, typer.Option(help="log-spaced points")] = 15,
    cost: Annotated[list[str] | None, typer.Option(help="cost functions (default: all three)")] = None,
    out: Annotated[Path | None, typer.Option(help="folder (resumable); default results/sweep/QUANTITY")] = None,
    starts: Annotated[int, typer.Option(help="cold starts at the rechecked points")] = 8,
    cases: Annotated[bool, typer.Option(help="add the paper's cases on this line as points")] = True,
    compare: Annotated[Path, typer.Option(help="mjhop reproduce folder to compare the cases with")] = Path("results"),
    descending: Annotated[bool, typer.Option(help="continue from the largest value down")] = False,
    engine: Annotated[bool, typer.Option(help="confirm each crossover's sides in MuJoCo")] = True,
    retry_unconverged: Annotated[bool, typer.Option(help="solve saved unconverged points again")] = False,
    refine: Annotated[
        bool, typer.Option(help="re-integrate every optimum, re-solve those that miss the accuracy on 72/60/72")
    ] = False,
    solve: Annotated[bool, typer.Option(help="--no-solve: report all saved points, solve none")] = True,
    bisections: Annotated[int, typer.Option(help="bisection steps per crossover")] = 6,
    long_polish_cpu: Annotated[float, typer.Option(help="CPU s per IPOPT call of a long polish (0: none)")] = 0.0,
    executor: Annotated[str, typer.Option(help="local or dask")] = "local",
    address: Annotated[str | None, typer.Option(help="Dask scheduler address, tcp://host:8786")] = None,
    jobs: Annotated[int | None, typer.Option(help="worker processes (default: all cores)")] = None,
    linear_solver: Annotated[str, typer.Option(help=LINEAR_SOLVER_HELP)] = "mumps",
) -> None:
    """Optimal PEA and SEA costs along one design quantity, and where the better actuator switches."""
    from mjhop.fileio import atomic_write_text, check_output_folder, jsonable
    from mjhop.present import figures
    from mjhop.studies import summary, sweep

    try:
        values = sweep.log_points(start, stop, points)
        solver = replace(_options(starts, linear_solver), long_polish_max_cpu_s=long_polish_cpu)
        opts = sweep.SweepOptions(
            quantity,
            sweep.with_cases(values, quantity) if cases else values,
            cost_fns=tuple(cost or COST_FUNCTIONS),
            solver=solver,
            descending=descending,
            retry_unconverged=retry_unconverged,
            refine=refine,
        )
        if bisections < 0 or long_polish_cpu < 0:
            raise ValueError(f"--bisections {bisections}, --long-polish-cpu {long_polish_cpu}: use 0 or more")
    except ValueError as exc:
        _fail(str(exc))
    _check_executor(executor, address)
    out = check_output_folder(out or Path("results/sweep") / quantity)
    where = {"jobs": _jobs(jobs), "executor": executor, "address": address}
    if solve:
        with _Progress() as bar:
            pts = sweep.run(out, opts, progress=bar, **where)
    else:
        pts = sweep.load_points(out, opts)
    found = sweep.crossovers(out, opts, pts, **where, max_bisections=bisections if solve else 0)
    agreement = sweep.case_agreement(pts, quantity, compare)
    checked = _confirm_crossovers(pts, found, quantity) if engine else []
    text = summary.sweep_markdown(quantity, opts.cost_fns, pts, found, agreement, checked)
    atomic_write_text(out / "sweep.md", text)
    record = {
        "quantity": quantity,
        "points": [
            {
                "value": p.value,
                **{k: {"cost": s.cost, "converged": s.converged, "k": s.k, "n": s.n} for k, s in p.solutions.items()},
            }
            for p in pts
        ],
        "crossovers": [asdict(x) for x in found],
        "cases": agreement,
        "engine": [c.to_dict() for c in checked],
    }
    atomic_write_text(out / "sweep.json", json.dumps(jsonable(record), indent=1))
    positions = {**({"frictionless": None} if quantity == "n_l" else {}), **sweep.case_values(quantity)}
    fig = figures.figure_sweep(pts, opts.cost_fns, quantity, found, agreement, summary.published(), positions)
    figures.save(fig, out / "sweep.png")
    typer.echo(text)


def _confirm_crossovers(points, crossovers, quantity: str):
    """MuJoCo's PEA-vs-SEA order at the sweep points on either side of each crossover."""
    from mjhop.studies import confirm

    checked = []
    for x in crossovers:
        for value in x.grid_bracket or ():
            point = next(p for p in points if p.value == value)
            pea, sea = point.solutions[f"pea-{x.cost_fn}"], point.solutions[f"sea-{x.cost_fn}"]
            checked.append(confirm.compare_in_mujoco(f"{x.cost_fn}, {quantity} = {value:.4g}", pea, sea))
    return checked


@app.command()
def model(
    solution: Annotated[Path | None, typer.Argument(help="a solution .json")] = None,
    actuator: Annotated[Actuator | None, typer.Option(help="the actuator")] = None,
    transmission: Annotated[TransmissionName, typer.Option(help="the paper's transmission")] = (
        TransmissionName.FRICTIONLESS
    ),
    k: Annotated[float | None, typer.Option(help="spring stiffness [m0 g / l0]")] = None,
    n_r: Annotated[float | None, typer.Option(help="gearbox ratio [-]")] = None,
    out: Annotated[Path, typer.Option(help="MJCF file to write")] = Path("hopper.xml"),
) -> None:
    """Write the MuJoCo model (MJCF) of a design or of an optimum."""
    from mjhop.fileio import atomic_write_text, check_output_file
    from mjhop.model.params import HopperParams
    from mjhop.model.params import transmission as tr
    from mjhop.sim.mjcf import build_spec

    check_output_file(out)
    if solution is not None:
        (sol,) = _load_all([solution])
        act, params = sol.problem.actuator, sol.params
    else:
        if actuator is None or k is None or n_r is None:
            _fail("give a SOLUTION.json, or all of --actuator, --k and --n-r")
        act, params = actuator.value, HopperParams(k=k, n_r=n_r, transmission=tr(transmission.value))
    xml = build_spec(act, params).to_xml()
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out, xml)
    typer.echo(f"wrote {out}")


def main() -> None:  # pragma: no cover - console entry
    """The installed `mjhop` command: the app, with SIGTERM turned into an orderly exit so that a killed run
    removes its temporary files and leaves every previous output as it was."""
    signal.signal(signal.SIGTERM, _terminate)
    app()


def _terminate(signum: int, frame) -> None:
    raise SystemExit(128 + signum)


if __name__ == "__main__":  # pragma: no cover
    main()
