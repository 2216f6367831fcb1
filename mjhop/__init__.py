"""mjhop: energy-optimal hopping of parallel- and series-elastic monopeds, optimised and validated in MuJoCo."""

import os

# MuJoCo picks its OpenGL backend when first imported; off-screen EGL unless the user chose one.
os.environ.setdefault("MUJOCO_GL", "egl")
