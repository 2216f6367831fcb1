"""The cost integrands: C_mech counts positive mechanical power, C_therm the copper loss, C_el their sum's
positive part; the smoothed forms tend to the exact ones."""

from __future__ import annotations

import numpy as np
import pytest

from mjhop.model.costs import integrand, softplus
from mjhop.model.params import ParameterError


def test_exact_integrands_follow_their_definitions():
    mech = np.array([-2.0, -0.5, 0.0, 1.0])
    therm = np.array([1.0, 1.0, 0.5, 0.25])
    assert np.array_equal(integrand("mech", mech, therm, smoothed=False), [0.0, 0.0, 0.0, 1.0])
    assert np.array_equal(integrand("therm", mech, therm, smoothed=False), therm)
    assert np.array_equal(integrand("el", mech, therm, smoothed=False), [0.0, 0.5, 0.5, 1.25])
    with pytest.raises(ParameterError):
        integrand("speed", mech, therm, smoothed=False)


def test_softplus_is_an_upper_bound_within_sigma_log2_and_does_not_overflow():
    """max(x, 0) <= softplus(x, s) <= max(x, 0) + s log 2, equality in the limit; no overflow at x / s = 1e6."""
    x = np.linspace(-3, 3, 601)
    for sigma in (0.1, 0.01, 0.001):
        s = softplus(x, sigma)
        assert np.all(s >= np.maximum(x, 0)) and np.all(s <= np.maximum(x, 0) + sigma * np.log(2) + 1e-15)
    assert np.isfinite(softplus(np.array([1e3, -1e3]), 1e-3)).all()
