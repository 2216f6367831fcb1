"""The commands that solve: `mjhop optimize` (one problem), `reproduce` (the 18 optima), `sweep` (one parameter)."""

from __future__ import annotations

import json
import time
from dataclasses import asdict, replace
from pathlib import Path
from typing import Annotated

import typer

from mjhop.cli.app import (
    DEFAULT_OUT,
    LINEAR_SOLVER_HELP,
    ProgressBar,
    app,
    check_executor,
    fail,
    job_count,
    solver_options,
)
from mjhop.model.params import COST_FUNCTIONS, Actuator, CostFunction, TransmissionName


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
    options = solver_options(starts, linear_solver)
    check_output_folder(out)
    existing = load_dir(out) if out.exists() else {}
    warm = {problem.name: search.warm_guesses(problem, existing, related_only=False)}
    with ProgressBar() as bar:
        sols = search.solve_many(
            [problem], options, jobs=job_count(jobs), progress=bar, warm=warm, siblings=existing.values()
        )
    sol = sols.get(problem.name)
    if sol is None:
        fail("no start returned a trajectory", code=1)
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
        bool,
        typer.Option(
            help="solve each new optimum once more from its neighbours' polished optima (about 2 min on 2 cores; "
            "on the paper's problems it finds what the multistart does)"
        ),
    ] = False,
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
    """Solve the paper's 18 problems (resuming), the fixed-design checks, and write the summary; exit 1 while a
    problem is unconverged or an optimum fails its re-integration or MuJoCo check (each failure named on stderr)."""
    from mjhop.fileio import check_output_folder
    from mjhop.studies import reproduce as rep

    check_output_folder(out)
    t0 = time.perf_counter()
    with ProgressBar() as bar:
        options = solver_options(starts, linear_solver)
        refine_grid = options.refine_grid if refine else None
        options = replace(options, release_siblings=release_siblings, refine_grid=refine_grid)
        result = rep.run(
            out,
            options=options,
            jobs=job_count(jobs),
            force=force,
            progress=bar,
            retry_unconverged=retry_unconverged,
            chain=chain,
        )
    typer.echo(result.summary_markdown)
    from mjhop.present.report import build

    with result.clock.stage("report"):
        files = build(out)
    result.clock.write(out)
    for note in files.notes:
        typer.echo(f"note: {note}", err=True)
    typer.echo(
        f"wrote {out / 'summary.md'}, {out / 'summary.csv'} and {files.report} in {time.perf_counter() - t0:.0f} s"
    )
    failed = result.failed_checks()
    for line in failed:
        typer.echo(f"check failed: {line}", err=True)
    if not result.all_converged or failed:
        raise typer.Exit(1)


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
    mujoco: Annotated[bool, typer.Option(help="confirm each crossover's sides in MuJoCo")] = True,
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
        if bisections < 0 or long_polish_cpu < 0:
            raise ValueError(f"--bisections {bisections}, --long-polish-cpu {long_polish_cpu}: use 0 or more")
        values = sweep.log_points(start, stop, points)
        solver = solver_options(starts, linear_solver)
        solver = replace(solver, long_polish=replace(solver.long_polish, max_cpu_s=long_polish_cpu))
        opts = sweep.SweepOptions(
            quantity,
            sweep.with_cases(values, quantity) if cases else values,
            cost_fns=tuple(cost or COST_FUNCTIONS),
            solver=solver,
            descending=descending,
            retry_unconverged=retry_unconverged,
            refine=refine,
        )
    except ValueError as exc:
        fail(str(exc))
    check_executor(executor, address)
    out = check_output_folder(out or Path("results/sweep") / quantity)
    where = {"jobs": job_count(jobs), "executor": executor, "address": address}
    if solve:
        with ProgressBar() as bar:
            pts = sweep.run(out, opts, progress=bar, **where)
    else:
        pts = sweep.load_points(out, opts)
    found = sweep.crossovers(out, opts, pts, **where, max_bisections=bisections if solve else 0)
    agreement = sweep.case_agreement(pts, quantity, compare)
    checked = _confirm_crossovers(pts, found, quantity) if mujoco else []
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
        "mujoco_checks": [c.to_dict() for c in checked],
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
def design(
    file: Annotated[Path, typer.Argument(help="a design file (TOML, SI units; see examples/)")],
    out: Annotated[Path, typer.Option(help="directory for the optima, models and the answer")] = Path("results/design"),
    jobs: Annotated[int | None, typer.Option(help="worker processes (default: all cores)")] = None,
    force: Annotated[bool, typer.Option(help="re-solve problems already solved in OUT")] = False,
    starts: Annotated[int, typer.Option(help="cold starts per problem")] = 8,
    linear_solver: Annotated[str, typer.Option(help=LINEAR_SOLVER_HELP)] = "mumps",
    media: Annotated[bool, typer.Option(help="videos and a Rerun recording of the recommended optima")] = True,
    robustness_samples: Annotated[
        int, typer.Option(help="Monte Carlo draws per optimum under the LQR (0: no robustness study)")
    ] = 100,
    warm_from: Annotated[
        Path | None,
        typer.Option(
            help="a folder of optima (e.g. models/optima) whose motions start the search too; one of the same "
            "problem is solved again on its own grid"
        ),
    ] = None,
) -> None:
    """PEA or SEA for your own hopper: solve a design file's problems and answer in SI units (design.md).

    Exits 1 where an optimum did not converge, misses the accuracy or MuJoCo check, or a cost function's
    recommendation is undecided."""
    from mjhop.fileio import check_output_folder
    from mjhop.model.design import load_design
    from mjhop.present import design_report
    from mjhop.studies import recommend as study

    if robustness_samples < 0:
        fail(f"--robustness-samples {robustness_samples}: use 0 (no robustness study) or more")
    spec = load_design(file)
    check_output_folder(out)
    library = {}
    if warm_from is not None:
        from mjhop.solution import load_dir

        library = load_dir(warm_from) if warm_from.is_dir() else {}
        if not library:
            fail(f"--warm-from {warm_from}: no mjhop solutions there; give a folder of optima such as models/optima")
    t0 = time.perf_counter()
    with ProgressBar() as bar:
        answer = study.run(
            spec,
            out,
            options=solver_options(starts, linear_solver),
            jobs=job_count(jobs),
            progress=bar,
            force=force,
            robustness_samples=robustness_samples,
            library=library,
        )
    report = design_report.write(out, answer, media=media)
    for r in answer.recommendations:
        margin = f" by {r.margin:.1%} ({r.basis})" if r.actuator else ""
        typer.echo(f"{r.cost_fn}: {r.actuator or 'undecided'}{margin}")
    typer.echo(f"wrote {report} in {time.perf_counter() - t0:.0f} s")
    if not answer.complete:
        typer.echo("not every optimum is converged, accurate and confirmed in MuJoCo: see design.md", err=True)
        raise typer.Exit(1)
