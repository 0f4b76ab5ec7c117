"""analysis.logdomain against scipy.special, whose functions it stands in for."""

import numpy as np
import pytest
from scipy import special

from poppy_coach.analysis.logdomain import log_softmax, logsumexp


@pytest.mark.parametrize("axis", [0, 1, -1])
def test_logsumexp_is_scipys_even_for_values_whose_exp_overflows(axis):
    a = np.random.default_rng(0).normal(size=(40, 6)) * 500.0
    np.testing.assert_allclose(logsumexp(a, axis=axis), special.logsumexp(a, axis=axis),
                               rtol=1e-12)
    np.testing.assert_allclose(logsumexp(a, axis=axis, keepdims=True),
                               special.logsumexp(a, axis=axis, keepdims=True), rtol=1e-12)


def test_logsumexp_of_impossible_events_is_minus_infinity():
    a = np.array([[-np.inf, -np.inf], [0.0, -np.inf]])
    with np.errstate(all="raise"):  # no warning either
        assert logsumexp(a, axis=1).tolist() == [-np.inf, 0.0]


def test_log_softmax_is_scipys_and_sums_to_one():
    a = np.random.default_rng(1).normal(size=(30, 5)) * 100.0
    out = log_softmax(a, axis=1)
    np.testing.assert_allclose(out, special.log_softmax(a, axis=1), atol=1e-10)
    np.testing.assert_allclose(np.exp(out).sum(axis=1), 1.0, rtol=1e-12)
