"""The passes after the multistart: a held design, or a sibling's, set free reaches the free optimum."""

from dataclasses import replace

import pytest

from mjhop.model.problem import make_problem
from mjhop.solution import Status


def test_a_held_design_set_free_reaches_the_free_optimum(coarse_solution, held_solution):
    """The optimum of the same problem with k held at 1.5x the free optimum's is feasible for the free problem;
    released from it (k, n_r free, one IPOPT call at the paper's smoothing) IPOPT converges to the free
    optimum, cheaper than the held one. A release that stops at its iteration limit only joins the record."""

    from mjhop.ocp.fallbacks import release_many, release_sources
    from tests.conftest import COARSE

    free, held = coarse_solution, held_solution
    assert held.converged and held.cost > free.cost * (1 + 1e-3)
    failed = replace(free, converged=False, status=Status.MAX_CPU_TIME)
    assert release_sources(failed, [free, held], siblings=False) == [(held, False)]
    assert release_sources(free, [held], siblings=False) == [] and release_sources(held, [held], siblings=True) == []
    got = release_many({free.name: failed}, [held], COARSE)[free.name]
    assert got.converged and got.status == Status.SOLVE_SUCCEEDED and got.problem == free.problem
    assert got.cost == pytest.approx(free.cost, rel=1e-4) and got.k == pytest.approx(free.k, rel=1e-2)
    assert got.starts[:-1] == failed.starts and got.starts[-1].label == f"release[{held.trajectory.label}]"
    stopped = release_many({free.name: failed}, [held], replace(COARSE, release=replace(COARSE.release, max_iter=1)))[
        free.name
    ]
    assert not stopped.converged and stopped.trajectory is failed.trajectory
    assert stopped.starts[-1].status == "Maximum_Iterations_Exceeded"
    assert (
        release_many({free.name: failed}, [held], replace(COARSE, release=replace(COARSE.release, max_cpu_s=0))) == {}
    )


def test_a_sibling_optimum_is_held_for_this_cost_then_released(coarse_solution):
    """With release_siblings, a free optimum of another cost function (C_el) is a source for an unconverged
    C_therm problem: re-solved for C_therm at the C_el design (held), then set free. The result is a converged
    C_therm optimum no dearer than the C_el design costs in C_therm, and its record says both calls."""

    from mjhop.ocp.fallbacks import release_many, release_sources
    from tests.conftest import COARSE

    el = coarse_solution
    therm = make_problem("pea", "therm", "frictionless")
    failed = replace(el, problem=therm, converged=False, status=Status.MAX_CPU_TIME)
    assert release_sources(failed, [el], siblings=False) == []
    assert release_sources(failed, [el], siblings=True) == [(el, True)]
    got = release_many({therm.name: failed}, [el], replace(COARSE, release_siblings=True))[therm.name]
    assert got.converged and got.problem == therm
    assert got.cost <= el.costs_smoothed["therm"] * (1 + 1e-9) and got.k != el.k
    assert got.starts[-1].label == f"release[hold[{el.trajectory.label}]]"
