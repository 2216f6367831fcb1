"""models/ is what tools/make_models.py writes from models/optima: regenerate and compare."""

from __future__ import annotations

from pathlib import Path

import mujoco

from mjhop.sim.mjcf import model_xml
from mjhop.solution import load_dir

MODELS = Path(__file__).resolve().parent.parent / "models"


def test_models_are_regenerated_identically():
    sols = load_dir(MODELS / "optima")
    assert len(sols) == 18
    for name, sol in sols.items():
        assert (MODELS / f"{name}.xml").read_text() == model_xml(sol), f"models/{name}.xml is stale"


def test_model_files_load_in_plain_mujoco():
    """The written files need no mjhop: MuJoCo loads them, with the optimum's gear and spring."""
    sols = load_dir(MODELS / "optima")
    for name, sol in sols.items():
        m = mujoco.MjModel.from_xml_path(str(MODELS / f"{name}.xml"))
        assert abs(m.actuator_gear[0, 0] - sol.n) < 1e-5 * sol.n
        assert abs(m.tendon_stiffness[0] - sol.k) < 1e-5 * sol.k
