"""Off-screen video: the mp4 decodes to the expected number and size of frames."""

from __future__ import annotations

from pathlib import Path

import imageio_ffmpeg
import mujoco
import numpy as np
import pytest

from mjhop.present import video
from mjhop.sim.replay import ReplayOptions, replay
from mjhop.solution import load

OPTIMUM = Path(__file__).resolve().parent.parent / "models" / "optima" / "frictionless-pea-mech.json"


@pytest.fixture(scope="module")
def hop():
    sol = load(OPTIMUM)
    return sol, replay(sol, ReplayOptions(hops=1, form="native"))


def test_mp4_has_the_frames_asked_for(hop, tmp_path):
    sol, result = hop
    opts = video.VideoOptions(width=160, height=120, fps=12, speed=2.0)
    path = video.write(result, sol, tmp_path / "hop.mp4", opts)
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    frames = [np.frombuffer(f, dtype=np.uint8) for f in reader]
    expected = len(np.arange(result.trace.t[0], result.trace.t[-1], opts.speed / opts.fps))
    assert tuple(meta["size"]) == (160, 120)
    assert len(frames) == expected
    assert all(f.size == 160 * 120 * 3 for f in frames)
    assert not list(tmp_path.glob(".*partial*"))  # written atomically


def test_frames_show_the_hopper_move(hop):
    """Frames at different heights differ (the camera follows halfway, the ruler and floor do not)."""
    sol, result = hop
    frames = list(video.frames(result, sol, video.VideoOptions(width=96, height=72, fps=4)))
    assert frames[0].shape == (72, 96, 3)
    assert np.abs(frames[0].astype(int) - frames[len(frames) // 2].astype(int)).mean() > 1.0


def test_a_renderer_that_cannot_start_says_what_to_install(hop, monkeypatch):
    sol, result = hop

    def broken(*args, **kwargs):
        raise mujoco.FatalError("no OpenGL")

    monkeypatch.setattr(mujoco, "Renderer", broken)
    with pytest.raises(video.RenderingError, match="apt-get install"):
        next(video.frames(result, sol))


def test_bad_video_options_are_refused():
    with pytest.raises(ValueError, match="video size"):
        video.VideoOptions(width=8)
    with pytest.raises(ValueError, match="fps"):
        video.VideoOptions(fps=0)
