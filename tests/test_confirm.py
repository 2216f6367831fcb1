"""MuJoCo confirmation of a PEA-vs-SEA comparison (MuJoCo's costs against the optimiser's)."""

from __future__ import annotations

import pytest

from mjhop.solution import load
from mjhop.studies import confirm
from tests.conftest import OPTIMA


def test_mujoco_orders_pea_and_sea_as_the_optimiser_does():
    """Frictionless C_el: SEA (0.119) is cheaper than PEA (0.254); MuJoCo measures both within 2 %."""
    c = confirm.compare_in_mujoco(
        "frictionless el", load(OPTIMA / "frictionless-pea-el.json"), load(OPTIMA / "frictionless-sea-el.json"), hops=5
    )
    assert c.sign("optimiser") == 1 and c.confirmed
    for e in (c.pea, c.sea):
        assert e.tracking_hops == 5
        assert e.open_loop == pytest.approx(e.optimiser, rel=0.02)
        assert e.tracking == pytest.approx(e.optimiser, rel=0.05)
    assert c.to_dict()["confirmed"] is True


def test_compare_refuses_a_mismatched_pair():
    pea = load(OPTIMA / "frictionless-pea-el.json")
    with pytest.raises(ValueError, match="a PEA and a SEA optimum of one cost function"):
        confirm.compare_in_mujoco("x", pea, load(OPTIMA / "frictionless-sea-mech.json"))
