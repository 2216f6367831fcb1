"""Where a collocation mesh is too coarse, and the mesh refined there.

The error estimate of one mesh interval is its collocation residual between the collocation points: the
interval's state polynomial p (through its start and its Radau points) should satisfy p'(t) = f(p(t), T_m(t))
everywhere, and collocation makes it so only at the Radau points. Between them (at the midpoints of
consecutive points) the residual h |p' / h - f| [state units], each state relative to its range over the
phase, estimates the interval's local error (the mesh-refinement measure of Betts's "Practical Methods for
Optimal Control", ch. 4.7). It concentrates where the dynamics change fast for the mesh: at the friction
sign's switch where the motor sticks and slips, at touchdown and lift-off transients.

`refined_grid` splits every interval whose estimate is at least `share` of the hop's largest into `split`
equal parts; the rest of the mesh stays as it is, so the NLP grows only where it has to. Measured
(`tools/mesh_refinement.py`, BENCHMARKS.md "Accuracy of the optima"): where the error is the friction's
stick-slip it cut ballscrew SEA C_mech's re-integrated cost error 6x (4.4e-3 to 7.4e-4) with 18 % more
intervals, at the same optimum.
"""

from __future__ import annotations

import numpy as np

from mjhop.model.dynamics import param_vector
from mjhop.model.trajectory import Grid
from mjhop.ocp.collocation import lagrange_polynomials
from mjhop.ocp.solver import transcription
from mjhop.solution import Solution


def interval_errors(solution: Solution) -> list[np.ndarray]:
    """Per phase, each mesh interval's error estimate (module doc) [-]: the largest over the interval's test
    points and states of h |p'/h - f| / (the state's range over the phase)."""
    grid = solution.grid
    tc = transcription(solution.problem.actuator, grid)
    pv = param_vector(solution.params, solution.alpha)
    d = grid.degree
    test = 0.5 * (tc.tau[:-1] + tc.tau[1:])  # between consecutive points of [0, Radau points]
    basis = lagrange_polynomials(tc.tau)
    L = np.column_stack([poly(test) for poly in basis])
    dL = np.column_stack([np.polyder(poly)(test) for poly in basis])
    traj = solution.trajectory
    starts = solution.phase_bounds()
    out = []
    for ph in range(3):
        x = traj.phases[ph].x
        rhs = tc.phase_rhs(ph)
        scale = np.maximum(np.ptp(x, axis=0), 1e-6)
        dur = traj.durations[ph]
        nodes = grid.nodes(ph)
        errors = np.zeros(grid.intervals[ph])
        for i, width in enumerate(grid.fractions(ph)):
            block = x[i * d : i * d + d + 1]  # (d + 1, nx)
            h = dur * width
            p, dp = L @ block, dL @ block / h
            t = starts[ph] + dur * (nodes[i] + width * test)
            T = solution.torque(t)
            f = np.asarray(rhs.map(len(test))(p.T, T[None, :], pv)).T
            errors[i] = np.max(h * np.abs(dp - f) / scale)
        out.append(errors)
    return out


def refined_grid(solution: Solution, *, share: float = 0.1, split: int = 3, below: float = np.inf) -> Grid:
    """The solution's grid with every interval whose error estimate is at least `share` of the hop's largest,
    and under `below` of it, split into `split` equal intervals (`below` < 1 leaves the worst intervals whole)."""
    errors = interval_errors(solution)
    worst = max(e.max() for e in errors)
    widths = []
    for ph, e in enumerate(errors):
        w = []
        for width, err in zip(solution.grid.fractions(ph), e, strict=True):
            w += [width / split] * split if share * worst <= err < below * worst else [width]
        widths.append(w)
    return Grid.with_widths(widths, solution.grid.degree)


def split_share(solution: Solution, *, share: float = 0.1, split: int = 3, below: float = np.inf) -> float:
    """The share of the solution's intervals that `refined_grid` with these settings splits [-]: near 1 where the
    error estimate is spread over the whole hop, small where it concentrates."""
    added = sum(refined_grid(solution, share=share, split=split, below=below).intervals) - sum(solution.grid.intervals)
    return added / (split - 1) / sum(solution.grid.intervals)
