"""mjhop: energy-optimal hopping of parallel- and series-elastic monopeds, optimised and validated in MuJoCo.

The names a script needs are here (imported on first use, so `import mjhop` stays light); the layers they
come from are in ARCHITECTURE.md:

    params = mjhop.HopperParams()                         # the paper's hopper, normalised units
    problem = mjhop.make_problem("sea", "el", "ballscrew")
    solution = mjhop.solve(problem)                       # multistart + polish: a Solution
    mjhop.reintegrate(solution)                           # independent re-integration
    mjhop.replay(solution)                                # one open-loop hop in MuJoCo, energy books
    runs = mjhop.simulate(solution, mjhop.monte_carlo(100, 0, mjhop.DEFAULT_SPREAD),
                          mjhop.StudyOptions(mode="lqr"))  # robustness under the periodic LQR
"""

import importlib
import os

# MuJoCo picks its OpenGL backend when first imported; off-screen EGL unless the user chose one.
os.environ.setdefault("MUJOCO_GL", "egl")

# One BLAS / OpenMP thread per process unless the user chose otherwise, set before numpy or CasADi load them:
# IPOPT's linear algebra then sums in one order, so an optimum does not depend on the machine's core count or on
# the executor (local processes, Dask workers, which also default to one thread). Measured: with two threads one
# cold start of an n_l = 150 SEA C_mech problem stops at IPOPT's iteration limit, with one it converges.
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

_PUBLIC = {
    "UserInputError": "mjhop.errors",
    "HopperParams": "mjhop.model.params",
    "ParameterError": "mjhop.model.params",
    "Units": "mjhop.model.params",
    "Problem": "mjhop.model.problem",
    "make_problem": "mjhop.model.problem",
    "all_problems": "mjhop.model.problem",
    "Solution": "mjhop.solution",
    "load": "mjhop.solution",
    "load_dir": "mjhop.solution",
    "SolverOptions": "mjhop.ocp.options",
    "Budget": "mjhop.ocp.options",
    "Status": "mjhop.solution",
    "solve": "mjhop.ocp.search",
    "reintegrate": "mjhop.verify.integrate",
    "build_model": "mjhop.sim.mjcf",
    "replay": "mjhop.sim.replay",
    "ReplayOptions": "mjhop.sim.replay",
    "StudyOptions": "mjhop.sim.batch",
    "simulate": "mjhop.sim.batch",
    "run_study": "mjhop.studies.robustness",
    "monte_carlo": "mjhop.studies.robustness",
    "one_at_a_time": "mjhop.studies.robustness",
    "DEFAULT_SPREAD": "mjhop.studies.robustness",
    "variational_map": "mjhop.studies.stability",
    "mujoco_map": "mjhop.studies.stability",
}
__all__ = sorted(_PUBLIC)


def __getattr__(name: str):
    """The public names, imported from their module on first use (PEP 562)."""
    if name not in _PUBLIC:
        raise AttributeError(f"module 'mjhop' has no attribute {name!r}")
    value = getattr(importlib.import_module(_PUBLIC[name]), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_PUBLIC))
