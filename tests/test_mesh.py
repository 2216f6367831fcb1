"""Non-uniform meshes: the grid's widths, the transcription on them, the files that keep them, and the local
error estimate that says where to refine."""

from __future__ import annotations

import json
from dataclasses import replace

import casadi as ca
import numpy as np
import pytest

from mjhop.model.params import ParameterError
from mjhop.model.trajectory import Grid
from mjhop.ocp import mesh, solver
from mjhop.ocp.collocation import Transcription
from mjhop.ocp.options import SolverOptions
from mjhop.solution import SolutionFileError, load
from mjhop.verify import accuracy

from .conftest import COARSE


def _objective_and_constraints(tc: Transcription, solution) -> tuple[float, np.ndarray]:
    nlp = tc.nlp["nlp"]
    x = tc.pack(solution.trajectory, solution.params.T_mmax)
    par = tc.parameters(solution.problem.params, solution.problem.cost_fn, sigma=solution.sigma, alpha=solution.alpha)
    f, g = ca.Function("fg", [nlp["x"], nlp["p"]], [nlp["f"], nlp["g"]])(x, par)
    return float(f), np.asarray(g).ravel()


def test_grid_widths_are_checked_and_normalised():
    assert Grid.with_widths([[1, 1], [1, 3], [2, 2, 4]]).widths == ((0.5, 0.5), (0.25, 0.75), (0.25, 0.25, 0.5))
    with pytest.raises(ParameterError, match="one width per interval"):
        Grid((2, 2, 2), widths=((0.5, 0.5), (0.5, 0.5), (1.0,)))
    with pytest.raises(ParameterError, match="summing to 1"):
        Grid((2, 2, 2), widths=((0.5, 0.5), (0.6, 0.6), (0.5, 0.5)))
    uniform = Grid((4, 2, 2))
    assert np.allclose(uniform.nodes(0), [0, 0.25, 0.5, 0.75, 1]) and uniform.widths is None


def test_equal_widths_are_the_uniform_mesh(coarse_solution):
    """The same mesh written as explicit equal widths gives the uniform mesh's NLP: the same objective and
    constraints at the same point."""
    grid = coarse_solution.grid
    explicit = Grid.with_widths([np.ones(n) for n in grid.intervals], grid.degree)
    f_u, g_u = _objective_and_constraints(Transcription("pea", grid), coarse_solution)
    f_w, g_w = _objective_and_constraints(Transcription("pea", explicit), coarse_solution)
    assert f_w == pytest.approx(f_u, rel=1e-12)
    assert np.allclose(g_w, g_u, rtol=1e-10, atol=1e-12)


def test_the_estimate_is_large_where_the_mesh_misses_the_dynamics(coarse_solution):
    """Collocation holds at the Radau points; moving one interior Radau state off the optimum's polynomial breaks
    the dynamics in that interval, and the estimate of that interval (and only its neighbourhood) grows."""
    before = mesh.interval_errors(coarse_solution)
    traj = coarse_solution.trajectory
    moved_x = traj.phases[1].x.copy()
    i, d = 3, coarse_solution.grid.degree
    moved_x[i * d + 1] *= 1.05
    phases = list(traj.phases)
    phases[1] = type(phases[1])(phases[1].tau, moved_x)
    moved = replace(coarse_solution, trajectory=replace(traj, phases=tuple(phases)))
    after = mesh.interval_errors(moved)
    assert after[1][i] > 10 * before[1][i]
    assert np.allclose(np.delete(after[1], i), np.delete(before[1], i))
    assert np.array_equal(after[0], before[0]) and np.array_equal(after[2], before[2])


def test_refining_where_the_estimate_concentrates_lowers_the_reintegration_error(coarse_solution, tmp_path):
    """The coarse optimum solved again on its mesh split where the estimate is within a tenth of its worst (not
    every interval) re-integrates closer to the optimiser's own numbers (miss 0.096 -> 0.036 when written); its
    file keeps the non-uniform mesh."""
    grid = mesh.refined_grid(coarse_solution, share=0.1, split=3)
    assert grid.widths is not None
    assert sum(coarse_solution.grid.intervals) < sum(grid.intervals) < 3 * sum(coarse_solution.grid.intervals)
    out = solver.release(coarse_solution.problem, coarse_solution.trajectory, grid, COARSE)
    assert out.record.converged
    refined = solver.finish(coarse_solution.problem, out, COARSE, [], 0.0)
    assert refined.grid == grid
    assert refined.max_violation < 1e-6
    before, after = accuracy.check(coarse_solution), accuracy.check(refined)
    assert accuracy.miss(after) < accuracy.miss(before)
    path = refined.save(tmp_path)
    again = load(path)
    assert again.grid == grid and again.content_sha256() == refined.content_sha256()


def test_a_file_with_bad_widths_is_refused(coarse_solution, tmp_path):
    grid = Grid.with_widths([np.arange(1, n + 1) for n in coarse_solution.grid.intervals])
    tc = solver.transcription("pea", grid)
    traj = tc.unpack_numeric(tc.pack(coarse_solution.trajectory, coarse_solution.params.T_mmax), 1.0)
    path = replace(coarse_solution, trajectory=replace(coarse_solution.trajectory, phases=traj.phases), grid=grid).save(
        tmp_path
    )
    meta = json.loads(path.read_text())
    meta["grid"]["widths"][1] = [1.0] * len(meta["grid"]["widths"][1])
    path.write_text(json.dumps(meta))
    with pytest.raises(SolutionFileError, match="widths"):
        load(path)


def test_a_polish_on_the_default_options_runs_on_the_uniform_mesh():
    """The search's meshes stay uniform: nothing in the default options asks for widths."""
    options = SolverOptions()
    assert all(g is None or g.widths is None for g in (options.grid, options.fine_grid, options.refine_grid))


def test_a_refinement_below_a_share_of_the_worst_leaves_the_worst_intervals_whole(coarse_solution):
    """`below` splits the intervals whose estimate is at least `share` and under `below` of the worst: the
    worst interval keeps its width, the others of that band are split as without `below`."""
    errors = mesh.interval_errors(coarse_solution)
    worst = max(e.max() for e in errors)
    full = mesh.refined_grid(coarse_solution, share=0.01, split=2)
    spared = mesh.refined_grid(coarse_solution, share=0.01, split=2, below=0.5)
    for ph, e in enumerate(errors):
        widths = coarse_solution.grid.fractions(ph)
        expect_full = sum(2 if err >= 0.01 * worst else 1 for err in e)
        expect_spared = sum(2 if 0.01 * worst <= err < 0.5 * worst else 1 for err in e)
        assert full.intervals[ph] == expect_full and spared.intervals[ph] == expect_spared
        if e.max() == worst:
            assert np.isclose(max(spared.fractions(ph)), widths[int(np.argmax(e))]) and expect_spared < expect_full


def test_the_split_share_counts_the_intervals_a_refinement_splits(coarse_solution):
    """`split_share` is the share of the intervals whose estimate is at least `share` of the worst: all of them
    at share 0, only the worst (and its ties) at share 1."""
    errors = np.concatenate(mesh.interval_errors(coarse_solution))
    total = len(errors)
    assert mesh.split_share(coarse_solution, share=0.0, split=4) == 1.0
    assert mesh.split_share(coarse_solution, share=1.0, split=2) == np.sum(errors >= errors.max()) / total
    expect = np.sum(errors >= 0.1 * errors.max()) / total
    assert np.isclose(mesh.split_share(coarse_solution, share=0.1, split=3), expect)
