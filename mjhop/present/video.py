"""Off-screen video of a MuJoCo replay: `mujoco.Renderer`, written to mp4 by mediapy.

The OpenGL backend is MuJoCo's, chosen by the MUJOCO_GL environment variable when mujoco is first imported:
`import mjhop` sets it to "egl" unless it is already set; "osmesa" is the alternative (Debian package
libosmesa6). mediapy writes with the ffmpeg binary that imageio-ffmpeg ships, so no system ffmpeg is needed.

The frames show the recorded states of the replay (nothing is simulated again) in a display copy of the
model: a height ruler beside the hopper (ticks every 0.1 l0, long ones every 0.5 l0, the apex target in red),
the spring drawn as a spatial tendon, a checkered floor, and a camera that follows the body's height halfway
(so the floor stays in view). Video time is
simulated time divided by `speed` (1 time unit sqrt(l0/g) per second of video by default; for the paper's
0.4 m leg a time unit is 0.20 s, so the default is 5x slow motion).
"""

from __future__ import annotations

import os
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from mjhop.fileio import atomic_path, termination_held
from mjhop.model.params import ParameterError
from mjhop.sim.mjcf import build_spec
from mjhop.sim.replay import ReplayResult
from mjhop.solution import Solution

GL_BACKENDS = ("egl", "osmesa")


class RenderingError(RuntimeError):
    """Off-screen rendering could not start; the message says what to install."""


@dataclass(frozen=True)
class VideoOptions:
    width: int = 640
    height: int = 480
    fps: int = 30
    speed: float = 1.0  # time units of simulation per second of video
    shadows: bool = False  # MuJoCo's shadows cost 3x the frame rate on a CPU renderer

    def __post_init__(self) -> None:
        if not (16 <= self.width <= 4096 and 16 <= self.height <= 4096):
            raise ParameterError(f"video size {self.width}x{self.height}: use 16 to 4096 pixels each way")
        if not 1 <= self.fps <= 240:
            raise ParameterError(f"fps {self.fps}: use 1 to 240")
        if not self.speed > 0:
            raise ParameterError(f"speed {self.speed}: must be positive")


def display_model(solution: Solution) -> mujoco.MjModel:
    """The hopper of `solution` with the visual extras (see module doc); for kinematics only."""
    params = solution.params
    spec = build_spec(solution.problem.actuator, params, friction="none")
    spec.visual.global_.offwidth, spec.visual.global_.offheight = 1920, 1080
    spec.add_texture(
        name="grid",
        type=mujoco.mjtTexture.mjTEXTURE_2D,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
        width=256,
        height=256,
        rgb1=[0.85, 0.85, 0.85],
        rgb2=[0.65, 0.65, 0.7],
    )
    spec.add_material(name="grid", textures=["", "grid"], texrepeat=[10, 10], reflectance=0.0)
    spec.add_texture(
        name="sky",
        type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
        width=256,
        height=256,
        rgb1=[0.75, 0.85, 0.95],
        rgb2=[0.25, 0.3, 0.4],
    )
    floor = spec.geom("floor")
    floor.material = "grid"
    floor.size = [5.0, 5.0, 0.05]
    world = spec.worldbody
    world.add_geom(
        name="ruler",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[0.005, 0.005, 0.8],
        pos=[0.4, 0, 0.8],
        rgba=[0.2, 0.2, 0.2, 1],
        contype=0,
        conaffinity=0,
    )
    for i in range(17):
        z, long = 0.1 * i, i % 5 == 0
        world.add_geom(
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[0.05 if long else 0.025, 0.004, 0.003],
            pos=[0.4 - (0.05 if long else 0.025), 0, z],
            rgba=[0.2, 0.2, 0.2, 1],
            contype=0,
            conaffinity=0,
        )
    world.add_geom(
        name="apex_target",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[0.12, 0.004, 0.004],
        pos=[0.4 - 0.12, 0, params.apex_height],
        rgba=[0.9, 0.2, 0.2, 1],
        contype=0,
        conaffinity=0,
    )
    top = spec.body("motor" if solution.problem.actuator == "sea" else "body")
    top.add_site(name="spring_top", pos=[0, 0, 0])
    spec.body("foot").add_site(name="spring_bottom", pos=[0, 0, 0.03])
    spring = spec.add_tendon(name="spring_visual", width=0.015, rgba=[0.95, 0.75, 0.2, 1])
    spring.wrap_site("spring_top")
    spring.wrap_site("spring_bottom")
    return spec.compile()


def frames(result: ReplayResult, solution: Solution, options: VideoOptions | None = None):
    """Yield the video's frames (height x width x 3 uint8) of the recorded replay."""
    opt = options or VideoOptions()
    model = display_model(solution)
    data = mujoco.MjData(model)
    renderer = _renderer(model, opt)
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_FREE
    camera.distance, camera.azimuth, camera.elevation = 3.2, 90.0, -6.0
    trace = result.trace
    times = np.arange(trace.t[0], trace.t[-1], opt.speed / opt.fps)
    try:
        for t in times:
            for j in range(trace.qpos.shape[1]):
                data.qpos[j] = np.interp(t, trace.t, trace.qpos[:, j])
            mujoco.mj_forward(model, data)
            camera.lookat[:] = [0.1, 0.0, 0.5 * data.qpos[0] + 0.1]  # follows the hop, keeps the floor in view
            renderer.update_scene(data, camera)
            renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = opt.shadows
            yield renderer.render()
    finally:
        renderer.close()


def write(result: ReplayResult, solution: Solution, path: str | Path, options: VideoOptions | None = None) -> Path:
    """Render the replay to an mp4 at `path` (atomically: an interrupted or failed render leaves the previous
    file as it was and no partial file); returns the path."""
    import imageio_ffmpeg
    import mediapy

    opt = options or VideoOptions()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    mediapy.set_ffmpeg(imageio_ffmpeg.get_ffmpeg_exe())
    with atomic_path(path) as tmp, ExitStack() as stack:
        with termination_held():  # ffmpeg started and its close registered, or neither: no orphan writes tmp
            writer = stack.enter_context(mediapy.VideoWriter(tmp, shape=(opt.height, opt.width), fps=opt.fps))
        for frame in frames(result, solution, opt):
            writer.add_image(frame)
    return path


def _renderer(model: mujoco.MjModel, opt: VideoOptions) -> mujoco.Renderer:
    backend = os.environ.get("MUJOCO_GL", "")
    try:
        return mujoco.Renderer(model, height=opt.height, width=opt.width)
    except Exception as exc:  # the GL backends raise several types (ImportError, RuntimeError, mujoco.FatalError)
        raise RenderingError(
            f"off-screen rendering failed with MUJOCO_GL={backend!r} ({exc}). Install Mesa's EGL "
            "(apt-get install libegl1 libgl1-mesa-dri) or OSMesa (apt-get install libosmesa6) and set "
            "MUJOCO_GL=egl or MUJOCO_GL=osmesa before mujoco is imported (mjhop video --gl osmesa)."
        ) from exc
