"""mjhop: energy-optimal hopping of parallel- and series-elastic monopeds, optimised and validated in MuJoCo."""

import os

# MuJoCo picks its OpenGL backend when first imported; off-screen EGL unless the user chose one.
os.environ.setdefault("MUJOCO_GL", "egl")

# One BLAS / OpenMP thread per process unless the user chose otherwise, set before numpy or CasADi load them:
# IPOPT's linear algebra then sums in one order, so an optimum does not depend on the machine's core count or on
# the executor (local processes, Dask workers, which also default to one thread). Measured: with two threads one
# cold start of an n_l = 150 SEA C_mech problem stops at IPOPT's iteration limit, with one it converges.
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
