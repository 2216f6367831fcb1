"""Problems are named by what they solve and refuse what cannot be solved."""

from __future__ import annotations

from dataclasses import replace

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


def test_the_same_nlp_is_told_apart_from_another_by_its_parameters_not_its_guesses():
    """`Problem.same_nlp`: rounding of a parameter and the default k, n_r (guess seeds of a free design) leave
    the NLP the same; a parameter changed by 1e-6, another cost function, or a held design make another."""
    p = make_problem("sea", "therm", "knee")
    rounded = replace(p, params=p.params.replace(j_rot=p.params.j_rot * (1 + 1e-13), k=3.0, n_r=77.0))
    assert p.same_nlp(rounded) and rounded.same_nlp(p)
    assert not p.same_nlp(replace(p, params=p.params.replace(m1=p.params.m1 * (1 + 1e-6))))
    assert not p.same_nlp(replace(p, cost_fn="el"))
    assert not p.same_nlp(replace(p, fix_k=p.params.k))
