"""Problems are named by what they solve and refuse what cannot be solved."""

from __future__ import annotations

import pytest

from mjhop.model.params import ParameterError
from mjhop.model.problem import all_problems, make_problem


def test_the_papers_eighteen_problems_have_distinct_names():
    """3 transmissions x 2 actuators x 3 cost functions, each named transmission-actuator-cost."""
    names = [p.name for p in all_problems()]
    assert len(names) == len(set(names)) == 18 and "knee-sea-therm" in names


def test_a_fixed_design_is_in_the_name_and_must_lie_in_the_bounds():
    """fix_k / fix_nr hold the design (named -k / -nr); a value outside the parameter bounds is refused."""
    p = make_problem("sea", "mech", "ballscrew", fix_k=23.3, fix_nr=1.28)
    assert p.is_fixed and p.name == "ballscrew-sea-mech-k23.3-nr1.28"
    with pytest.raises(ParameterError, match="fix_k"):
        make_problem("sea", "mech", "ballscrew", fix_k=-1.0)
    with pytest.raises(ParameterError):
        make_problem("sea", "speed", "ballscrew")
    with pytest.raises(ParameterError):
        make_problem("hydraulic", "mech", "ballscrew")
