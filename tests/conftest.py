"""Shared fixtures: one coarse optimum solved once per test session."""

from __future__ import annotations

from pathlib import Path

import pytest

from mjhop.model.problem import make_problem
from mjhop.model.trajectory import Grid
from mjhop.ocp.options import SolverOptions
from mjhop.ocp.search import solve

OPTIMA = Path(__file__).resolve().parent.parent / "models" / "optima"  # the solutions behind models/
EXAMPLES = Path(__file__).resolve().parent.parent / "examples"  # the design files that ship
COARSE = SolverOptions(grid=Grid((10, 8, 10)), fine_grid=Grid((16, 12, 16)), starts=2, polish_candidates=2)


@pytest.fixture(scope="session")
def coarse_solution():
    """Frictionless PEA, C_el, on a coarse grid with two cold starts (in this process)."""
    return solve(make_problem("pea", "el", "frictionless"), COARSE, jobs=1)


@pytest.fixture(scope="session")
def held_solution(coarse_solution):
    """The same problem with k held at 1.5x the free optimum's (and n_r at its value): a dearer design."""
    free = coarse_solution
    return solve(make_problem("pea", "el", "frictionless", fix_k=1.5 * free.k, fix_nr=free.n_r), COARSE, jobs=1)
