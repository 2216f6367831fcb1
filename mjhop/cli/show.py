"""The commands that show: `mjhop replay` (a Rerun recording), `video`, `report`, `model` (the MJCF)."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import typer

from mjhop.cli.app import (
    DEFAULT_OUT,
    app,
    fail,
    load_all,
    not_optimum_note,
)
from mjhop.model.params import Actuator, TransmissionName


def _replay_for_show(solution: Path, hops: int, mode: str, actuation: str):
    """(solution, replay, verdict) of an open-loop replay for a recording or a video."""
    from mjhop.sim.replay import ReplayOptions, replay
    from mjhop.verify import verdicts

    if mode != "open-loop":
        fail(
            f"--mode {mode!r}: recordings and videos are of open-loop replays (tracking control runs in "
            "`mjhop robustness --mode tracking`)"
        )
    options = ReplayOptions(hops=hops, form=actuation)
    (sol,) = load_all([solution])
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
        f"{sol.name}{not_optimum_note(sol)}: {len(result.hops)} of {hops} hops, {verdict.line()} -> {path} "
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
        fail(f"--gl {gl!r}: use egl or osmesa")
    if "mujoco" not in sys.modules:
        os.environ["MUJOCO_GL"] = gl  # read by MuJoCo when it is first imported, just below
    from mjhop.present import video as vid

    check_output_file(out)
    options = vid.VideoOptions(width=width, height=height, fps=fps, speed=speed)
    sol, result, verdict = _replay_for_show(solution, hops, "open-loop", "native")
    try:
        path = vid.write(result, sol, out, options)
    except vid.RenderingError as exc:
        fail(str(exc))
    typer.echo(f"{sol.name}{not_optimum_note(sol)}: {len(result.hops)} of {hops} hops, {verdict.line()} -> {path}")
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
        fail(f"{directory}: no such folder (run `mjhop reproduce --out {directory}` first)")
    check_output_folder(directory)
    try:
        files = build(directory, media=media)
    except FileNotFoundError as exc:
        fail(str(exc))
    typer.echo(
        f"wrote {files.report} with {len(files.figures)} figures, {len(files.videos)} videos, "
        f"{len(files.recordings)} recordings"
    )
    for note in files.notes:
        typer.echo(f"note: {note}", err=True)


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
    from mjhop.sim.mjcf import SimOptions, build_spec

    check_output_file(out)
    if solution is not None:
        (sol,) = load_all([solution])
        act, params = sol.problem.actuator, sol.params
    else:
        if actuator is None or k is None or n_r is None:
            fail("give a SOLUTION.json, or all of --actuator, --k and --n-r")
        act, params = actuator.value, HopperParams(k=k, n_r=n_r, transmission=tr(transmission.value))
    xml = build_spec(act, params, SimOptions()).to_xml()
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out, xml)
    typer.echo(f"wrote {out}")
