"""Sums of probabilities kept in the log domain: ``logsumexp`` and ``log_softmax``.

The same results as scipy.special's, in numpy alone: scoring a model (``poppy-coach
assess``, the live assessor) then imports no scipy, whose special functions pull in its
array-API layer (about 0.2 s of start-up). Both shift by the maximum so that no ``exp``
overflows; a slice of -inf only gives -inf, as scipy's does.
"""

from __future__ import annotations

import numpy as np


def logsumexp(a: np.ndarray, axis: int = -1, keepdims: bool = False) -> np.ndarray:
    """log(sum(exp(a))) along ``axis``."""
    a = np.asarray(a, dtype=float)
    top = np.max(a, axis=axis, keepdims=True)
    top = np.where(np.isfinite(top), top, 0.0)  # all -inf (or an inf): no shift
    with np.errstate(divide="ignore"):  # log(0) of an all -inf slice is -inf
        out = np.log(np.sum(np.exp(a - top), axis=axis, keepdims=True)) + top
    return out if keepdims else np.squeeze(out, axis=axis)


def log_softmax(a: np.ndarray, axis: int = -1) -> np.ndarray:
    """log(exp(a) / sum(exp(a))) along ``axis``."""
    a = np.asarray(a, dtype=float)
    return a - logsumexp(a, axis=axis, keepdims=True)
