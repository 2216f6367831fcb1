"""The `mjhop` application: error handling and exit codes, progress bars, and the options the commands share."""

from __future__ import annotations

import signal
import warnings
from pathlib import Path
from typing import Annotated

import typer
from typer.core import TyperGroup

from mjhop.errors import UserInputError
from mjhop.executor import local_jobs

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
            fail(f"{exc.format_message()} (see mjhop -h)")

    def invoke(self, ctx):
        import numpy as np

        with warnings.catch_warnings(record=True) as caught, np.errstate(all="ignore"):
            warnings.simplefilter("default")
            try:
                return super().invoke(ctx)
            except _click_lib.exceptions.UsageError as exc:
                where = f"mjhop {ctx.invoked_subcommand} -h" if ctx.invoked_subcommand else "mjhop -h"
                fail(f"{exc.format_message()} (see {where})")
            except UserInputError as exc:
                fail(str(exc).splitlines()[0] if str(exc) else type(exc).__name__)
            except OSError as exc:
                fail(f"{exc.filename}: {exc.strerror or exc}" if exc.filename else str(exc))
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


def fail(message: str, code: int = 2) -> None:
    typer.echo(f"mjhop: error: {message}", err=True)
    raise typer.Exit(code)


class ProgressBar:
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


def solver_options(starts: int, linear_solver: str = "mumps"):
    from mjhop.ocp.options import SolverOptions, check_linear_solver

    if starts < 1:
        fail(f"--starts {starts}: need at least 1 start")
    try:
        options = SolverOptions(starts=starts, linear_solver=linear_solver)
        check_linear_solver(linear_solver)
    except ValueError as exc:
        fail(f"--linear-solver: {exc}")
    return options


LINEAR_SOLVER_HELP = "IPOPT's linear solver: mumps (shipped), or ma27/ma57/... where HSL's libhsl.so is installed"


def check_executor(executor: str, address: str | None) -> None:
    from mjhop.executor import check_address

    if executor not in ("local", "dask") or (executor == "dask" and not address):
        fail(f"--executor {executor}: use local, or dask with --address tcp://HOST:PORT")
    if executor == "dask":
        check_address(address)


def job_count(jobs: int | None) -> int:
    if jobs is not None and jobs < 1:
        fail(f"--jobs {jobs}: need at least 1 job")
    return jobs or local_jobs()


SOLUTIONS_HELP = "solution .json files (each checked whole before any is simulated)"


def load_all(paths: list[Path]):
    """Every solution, loaded and checked before any work starts (a bad file stops the command at once)."""
    from mjhop.solution import load

    return [load(p) for p in paths]


def not_optimum_note(sol) -> str:
    return "" if sol.converged else f" [NOT CONVERGED ({sol.status}): not an optimum]"


def main() -> None:  # pragma: no cover - console entry
    """The installed `mjhop` command: the app, with SIGTERM turned into an orderly exit so that a killed run
    removes its temporary files and leaves every previous output as it was."""
    signal.signal(signal.SIGTERM, _terminate)
    app()


def _terminate(signum: int, frame) -> None:
    raise SystemExit(128 + signum)
