"""Rendering speed of the hopper video, frames per second at 640x480, EGL and OSMesa, in one run.

python tools/bench_render.py [--frames 60]

MuJoCo picks its OpenGL backend at import, so each backend runs in its own subprocess. Frames are those of
`mjhop video` (display model, no shadows), plus the same with shadows for comparison.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

OPTIMUM = "models/optima/frictionless-sea-el.json"


def child(frames: int, shadows: bool) -> None:
    from mjhop.present import video
    from mjhop.sim.replay import ReplayOptions, replay
    from mjhop.solution import load

    sol = load(OPTIMUM)
    result = replay(sol, ReplayOptions(hops=3, form="native"))
    opts = video.VideoOptions(width=640, height=480, fps=max(1, int(frames / result.trace.t[-1]) + 1), shadows=shadows)
    gen = video.frames(result, sol, opts)
    next(gen)  # the first frame compiles shaders
    t0 = time.perf_counter()
    n = sum(1 for _, _ in zip(range(frames), gen, strict=False))
    print(json.dumps({"fps": n / (time.perf_counter() - t0), "frames": n}))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--child", choices=["plain", "shadows"])
    args = ap.parse_args()
    if args.child:
        child(args.frames, args.child == "shadows")
        return
    print("| backend | shadows | frames/s at 640x480 |\n|---|---|---|")
    for backend in ("egl", "osmesa"):
        for mode in ("plain", "shadows"):
            env = {**os.environ, "MUJOCO_GL": backend, "PYOPENGL_PLATFORM": backend}
            proc = subprocess.run(
                [sys.executable, __file__, "--child", mode, "--frames", str(args.frames)],
                env=env,
                capture_output=True,
                text=True,
            )
            if proc.returncode != 0:
                print(f"| {backend} | {mode == 'shadows'} | failed: {proc.stderr.strip().splitlines()[-1]} |")
                continue
            print(f"| {backend} | {mode == 'shadows'} | {json.loads(proc.stdout.splitlines()[-1])['fps']:.1f} |")


if __name__ == "__main__":
    main()
