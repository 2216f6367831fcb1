"""A hop as data: the provenance of a trajectory (`Origin`) reads back from the label it writes."""

import json

import pytest

from mjhop.model.params import ParameterError
from mjhop.model.trajectory import Origin, Step
from tests.conftest import OPTIMA


def _labels() -> list[str]:
    labels = []
    for path in sorted(OPTIMA.glob("*.json")):
        meta = json.loads(path.read_text())
        labels += [meta["label"], *(s["label"] for s in meta["starts"])]
    return labels


def test_every_shipped_label_parses_to_an_origin_that_writes_it_back():
    labels = _labels()
    assert len(labels) > 18 * 8
    for label in labels:
        assert str(Origin.parse(label)) == label


def test_an_origin_is_its_chain_of_steps():
    """A polish of a warm start from another problem: the steps read from the outside in, down to the root."""
    origin = Origin.parse("release[refine[polish[warm[knee-sea-mech]]]]")
    steps = []
    o = origin
    while o is not None:
        steps.append(o.step)
        o = o.parent
    assert steps == [Step.RELEASE, Step.REFINE, Step.POLISH, Step.WARM]
    assert origin.root == Origin(Step.WARM, "knee-sea-mech")
    guess = Origin.parse("passive(k=40, n_r=1, l_td=0.95) alpha0=sharp")
    assert guess.step is Step.GUESS and guess.sharp and guess.source == "passive(k=40, n_r=1, l_td=0.95)"
    assert guess.then(Step.POLISH) == Origin.parse("polish[passive(k=40, n_r=1, l_td=0.95) alpha0=sharp]")


def test_an_origin_refuses_a_step_without_what_it_derives_from():
    with pytest.raises(ParameterError, match="needs parent"):
        Origin(Step.POLISH, "x")
    with pytest.raises(ParameterError, match="takes no parent"):
        Origin(Step.WARM, "x", parent=Origin())
    with pytest.raises(ParameterError, match="sharp"):
        Origin(Step.POLISH, parent=Origin(), sharp=True)
