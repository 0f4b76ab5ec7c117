"""Error classifier: which known error (and body part) a deviation from the ideal movement is.

Each recording is summarised by its mean tangent-space deviation from the ideal movement
in each phase of it (the poses, aligned in time, projected on the tangent space at the ideal
pose of their time step: ``deviation.phase_deviations``). A linear SVM (scikit-learn
``LinearSVC``) separates the known labels, "correct" included (the expert demonstrations, scored
leave-one-out, so their deviations look like an unseen correct execution's). Labels are
"E1:left_arm" style: error and body part.

Confidence is a softmax of the SVM decision values with one temperature, fitted by
leave-one-out on the training recordings (likelihood of the held-out labels, smoothed by
Laplace's rule so that a perfect score on few recordings does not mean certainty), so it
reflects how separable the known errors were. Below ``min_confidence`` the prediction is
"unknown" and no advice is given.

Only plain arrays are kept (scaler, coef_, intercept_, temperature): predicting is a matrix
product and never trains, and the parameters go into the model file without pickle.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from poppy_coach.analysis.logdomain import log_softmax

CORRECT = "correct"
UNKNOWN = "unknown"
DEFAULT_MIN_CONFIDENCE = 0.5
# With one recording of a class, leaving it out leaves none: that class is never predicted
# right out of sample. Three is the least that makes the leave-one-out figures mean much.
MIN_PER_CLASS = 3
_SVM_C = 1.0
log = logging.getLogger(__name__)


def make_label(error: str, body_part: str) -> str:
    return f"{error}:{body_part}"


def split_label(label: str) -> tuple[str, str]:
    """"E1:left_arm" -> ("E1", "left_arm")."""
    error, _, part = label.partition(":")
    return error, part


@dataclass(frozen=True)
class Prediction:
    """One classified recording. ``label`` is a known label, CORRECT or UNKNOWN."""

    label: str
    confidence: float
    probabilities: dict[str, float]

    @property
    def is_error(self) -> bool:
        return self.label not in (CORRECT, UNKNOWN)


def _fit_svm(x: np.ndarray, y: np.ndarray, n_classes: int) -> tuple[np.ndarray, np.ndarray]:
    """(coef (C, d), intercept (C,)) of a one-vs-rest linear SVM; two classes as +-w."""
    from sklearn.svm import LinearSVC

    present = np.unique(y)
    coef = np.zeros((n_classes, x.shape[1]))
    intercept = np.full(n_classes, -1e3)  # a class absent from this fold never wins
    if len(present) == 1:
        intercept[present[0]] = 0.0
        return coef, intercept
    # A fixed seed: the dual solver visits the samples in a random order, so that without
    # one two `learn`s of the same recordings wrote models differing by ~1e-5.
    svm = LinearSVC(C=_SVM_C, dual="auto", max_iter=20000, random_state=0).fit(x, y)
    if len(present) == 2:
        coef[present[1]], intercept[present[1]] = svm.coef_[0], svm.intercept_[0]
        coef[present[0]], intercept[present[0]] = -svm.coef_[0], -svm.intercept_[0]
    else:
        coef[present], intercept[present] = svm.coef_, svm.intercept_
    return coef, intercept


class ErrorClassifier:
    """Linear SVM over deviation features with a calibrated confidence.

    Learned attributes (plain arrays): ``classes_`` (labels), ``mean_``/``scale_`` (feature
    standardisation), ``coef_`` (C, d), ``intercept_`` (C,), ``temperature_`` (softmax of
    decision values), ``loo_accuracy_`` (leave-one-out accuracy on the training set).
    """

    def __init__(self, min_confidence: float = DEFAULT_MIN_CONFIDENCE):
        self.min_confidence = float(min_confidence)

    def fit(self, features: np.ndarray, labels: list[str]) -> "ErrorClassifier":
        # Imported here: only learning needs the optimiser (applying is a matrix product).
        from scipy.optimize import minimize_scalar

        x = np.asarray(features, dtype=float)
        self.classes_ = sorted(set(labels))
        counts = {c: labels.count(c) for c in self.classes_}
        few = [f"{c} ({n})" for c, n in counts.items() if n < MIN_PER_CLASS]
        if few:
            log.warning("classifier: fewer than %d recordings of %s: its leave-one-out "
                        "accuracy (and so its confidence) says little; record more of each "
                        "error", MIN_PER_CLASS, ", ".join(few))
        y = np.array([self.classes_.index(label) for label in labels])
        self.mean_ = x.mean(axis=0)
        self.scale_ = np.maximum(x.std(axis=0), 1e-6 + 1e-3 * x.std(axis=0).max())
        z = (x - self.mean_) / self.scale_
        self.coef_, self.intercept_ = _fit_svm(z, y, len(self.classes_))
        # Leave-one-out decision values calibrate the confidence (with few recordings there is
        # no separate validation set).
        held_out = np.zeros((len(y), len(self.classes_)))
        for i in range(len(y)):
            keep = np.arange(len(y)) != i
            coef, intercept = _fit_svm(z[keep], y[keep], len(self.classes_))
            held_out[i] = z[i] @ coef.T + intercept
        self.loo_accuracy_ = float(np.mean(held_out.argmax(axis=1) == y))

        # Soft targets: with n held-out predictions of which w were wrong, Laplace's rule
        # puts the error rate at (w + 1) / (n + 2), never 0; so perfectly separated training
        # recordings do not make the confidence infinite.
        n_classes = len(self.classes_)
        eps = (np.sum(held_out.argmax(axis=1) != y) + 1) / (len(y) + 2)
        targets = np.full((len(y), n_classes), eps / max(n_classes - 1, 1))
        targets[np.arange(len(y)), y] = 1 - eps

        def nll(log_t: float) -> float:
            return -float(np.sum(targets * log_softmax(np.exp(log_t) * held_out, axis=1)))

        res = minimize_scalar(nll, bounds=(np.log(1e-3), np.log(1e3)), method="bounded")
        self.temperature_ = float(np.exp(res.x))
        log.debug("classifier: %d classes, LOO accuracy %.2f, temperature %.2f",
                  len(self.classes_), self.loo_accuracy_, self.temperature_)
        return self

    def probabilities(self, features: np.ndarray) -> np.ndarray:
        """(n, d) or (d,) features -> (n, C) or (C,) class probabilities."""
        z = (np.asarray(features, dtype=float) - self.mean_) / self.scale_
        decision = z @ self.coef_.T + self.intercept_
        return np.exp(log_softmax(self.temperature_ * decision, axis=-1))

    def predict(self, features: np.ndarray) -> Prediction:
        """Classify one recording's (d,) features."""
        p = self.probabilities(features)
        k = int(np.argmax(p))
        confidence = float(p[k])
        # Below the confidence "correct" is doubted too: the execution missed the pass score,
        # and telling an erroneous one it was fine is a wrong verdict as much as wrong advice.
        label = self.classes_[k] if confidence >= self.min_confidence else UNKNOWN
        return Prediction(label, confidence, dict(zip(self.classes_, map(float, p))))

    # -- plain arrays for the model file ---------------------------------------------------

    def to_arrays(self) -> tuple[dict[str, np.ndarray], dict]:
        """Arrays for np.savez and JSON-able metadata (class labels, threshold)."""
        arrays = {"mean": self.mean_, "scale": self.scale_, "coef": self.coef_,
                  "intercept": self.intercept_, "temperature": np.array(self.temperature_)}
        meta = {"classes": list(self.classes_), "min_confidence": self.min_confidence,
                "loo_accuracy": self.loo_accuracy_}
        return arrays, meta

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], meta: dict) -> "ErrorClassifier":
        """Inverse of ``to_arrays``; raises KeyError/ValueError on inconsistent input."""
        self = cls(float(meta["min_confidence"]))
        self.classes_ = [str(c) for c in meta["classes"]]
        self.loo_accuracy_ = float(meta["loo_accuracy"])
        self.mean_ = np.asarray(arrays["mean"], dtype=float)
        self.scale_ = np.asarray(arrays["scale"], dtype=float)
        self.coef_ = np.asarray(arrays["coef"], dtype=float)
        self.intercept_ = np.asarray(arrays["intercept"], dtype=float)
        self.temperature_ = float(arrays["temperature"])
        d, c = self.mean_.shape[0], len(self.classes_)
        if (self.scale_.shape != (d,) or self.coef_.shape != (c, d)
                or self.intercept_.shape != (c,)):
            raise ValueError(f"classifier arrays do not fit {c} classes x {d} features")
        return self
