"""Log-likelihood -> percent, learned from held-out expert demonstrations (``Calibration``),
and the percents of a scored sequence at every level (``level_percents``)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from poppy_coach.analysis.features import BODY_PART_NAMES
from poppy_coach.analysis.scoring import LEVELS, Scored

TAIL_QUANTILE = 0.05  # below the experts' 5th percentile frame, the score decays smoothly

# How much lower, in the experts' own spreads (``Calibration.spread``), the median pair of a
# correct execution by someone else scores than that of a held-out repetition of the one
# person a model was learned from, printed by `poppy-coach cross-subject --one-person
# --index ../shared/data/uiprmd/index.csv` (docs/analysis.md): about the arm that moves,
# 2.62 (the trunk and a still arm, taken from their rest, shift 0.06-0.24). A model learned
# from one person grants it to every pair, so that its tolerance is nearer that of a new
# person than of the demonstrator repeating himself: a stranger's correct execution scores
# about 77 % (the median shift, 0.24, would put it at 53 % for 0.02 of detection AUC).
ONE_PERSON_ALLOWANCE = 2.3


@dataclass
class Calibration:
    """Log-likelihood -> percent, learned from held-out expert demonstrations.

    The unit is the pair (frame, ideal step) of the alignment path (``Scored.pair_scores``:
    the frame's log-likelihood at that step's time), so that every part of the ideal
    movement counts at least by its length in the experts' time (a frame matched to many
    steps counts for each) and every frame of the execution at least once. Each expert demo
    is scored by a model fitted without it (leave-one-out), exactly as any recording is;
    its pairs' log-likelihoods at each level form ``loo_pairs``: how an unseen correct
    execution scores. A pair scores 100 * min(1, 2 F), F being the fraction of those
    held-out expert pairs that scored lower: 100 % from the experts' median up, 10 % at
    their 5th percentile. Below it the score keeps falling, never reaching 0 (so that two
    poor executions are still told apart): 10 % / (1 + d / s), with d the distance below
    the 5th percentile and s the experts' own spread (median - 5th percentile): 5 % one
    spread below, 1 % nine spreads below. A recording or a segment scores the mean over its
    pairs and its ideal steps never reached (open-end alignment), which score 0: the share
    of the movement done as well as the experts. No constant in log-likelihood units is set
    by hand; only the experts' own scores are used.
    """

    loo_pairs: np.ndarray  # (n_pairs, len(LEVELS)) held-out expert pair log-likelihoods
    loo_scores: np.ndarray  # (n_demos, len(LEVELS)) their means per demo
    train_scores: np.ndarray  # (n_demos, len(LEVELS)) in-sample means per demo
    # Global percent of the worst held-out expert demo: an execution scoring at least this
    # is as good as an expert's, and gets no error advice (see assessment.recognise_error).
    pass_score: float = float("inf")
    # (len(LEVELS),) log-likelihood granted to every pair before it is compared with the
    # experts': zero when the experts are several people (their held-out scores already are
    # those of unseen people); for one person, ``ONE_PERSON_ALLOWANCE`` of their spread.
    allowance: np.ndarray | None = None

    def __post_init__(self) -> None:
        self._sorted = np.sort(np.asarray(self.loo_pairs, dtype=float), axis=0)
        self._q05, self._median = np.quantile(self._sorted, [TAIL_QUANTILE, 0.5], axis=0)
        if self.allowance is None:
            self.allowance = np.zeros(len(LEVELS))

    @property
    def spread(self) -> np.ndarray:
        """(len(LEVELS),) median - 5th percentile of the held-out pairs: their own scale."""
        return np.maximum(self._median - self._q05, 1e-9)

    def pair_percent(self, level: str, pair_scores: float | np.ndarray) -> np.ndarray:
        """Pair log-likelihood(s) at a level -> percent(s), same shape."""
        k = LEVELS.index(level)
        x = np.asarray(pair_scores, dtype=float) + self.allowance[k]
        fraction = np.searchsorted(self._sorted[:, k], x) / len(self._sorted)
        body = 100.0 * np.minimum(1.0, 2.0 * fraction)
        spread = self.spread[k]
        tail = 200.0 * TAIL_QUANTILE / (1.0 + np.maximum(self._q05[k] - x, 0.0) / spread)
        return np.where(x >= self._q05[k], np.maximum(body, 200.0 * TAIL_QUANTILE), tail)

    def percent(self, level: str, pair_scores: np.ndarray, missing: int = 0) -> float:
        """Log-likelihoods of the pairs of a movement (or segment) at a level (NaN: unknown,
        left out), and its number of ideal steps never reached (scoring 0) -> percent."""
        x = np.asarray(pair_scores, dtype=float)
        x = x[~np.isnan(x)]
        total = len(x) + missing
        return float(np.sum(self.pair_percent(level, x)) / total) if total > 0 else 0.0


def with_global_of_parts(percents: dict[str, float]) -> dict[str, float]:
    """{level: percent} with the global score set to the mean of the body parts' scores, so
    that the therapist reads one number the parts explain (never above them all, nor below
    them all). Each part is calibrated on its own marginal log-likelihood, so a part done as
    well as the experts scores high whatever the others did. Measured on UI-PRMD, leave one
    subject out (`scripts/compare_global_scores.py`; docs/analysis.md), this told unseen
    people's correct executions from erroneous ones better than the joint log-likelihood of
    all joints (detection AUC mean 0.81 against 0.77 over m07-m10) and better than the
    lowest part (0.73), whose correct scores also fell to 44-65 %. The joint log-likelihood
    (``LEVELS[0]``'s pairs) still scores the temporal segments."""
    out = dict(percents)
    out["global"] = float(np.mean([percents[p] for p in BODY_PART_NAMES]))
    return out


def level_percents(calibration: Calibration, scored: Scored) -> dict[str, float]:
    """{level: percent} of a scored sequence under a calibration (``with_global_of_parts``)."""
    return with_global_of_parts({lv: calibration.percent(lv, scored.pair_scores[:, k],
                                                         scored.missing)
                                 for k, lv in enumerate(LEVELS)})


def calibration_from(loo: list[Scored], train: np.ndarray | None = None,
                     allowance_spreads: float = 0.0) -> Calibration:
    """The calibration of held-out expert demos ``loo`` (each scored by a model fitted
    without it): their pairs, and the worst one's global percent as the pass score;
    ``allowance_spreads``: the between-person allowance, in spreads (one-person models)."""
    empty = np.zeros((0, len(LEVELS)))
    calibration = Calibration(np.concatenate([s.pair_scores for s in loo]),
                              np.array([s.scores for s in loo]),
                              empty if train is None else train)
    calibration.allowance = allowance_spreads * calibration.spread
    calibration.pass_score = min(level_percents(calibration, s)["global"] for s in loo)
    return calibration
