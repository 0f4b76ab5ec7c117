"""Evaluation in the layout of the paper's Table I: every correct and erroneous recording of
an exercise, global and body-part scores, plus detection AUC and body-part accuracy.

No recording is scored by a model that saw it. The folds are the fit's calibration folds
(``fitting.calibration_folds``: one per demo up to five demos of one person, one per subject
when the demos name several): fold k is the model fitted without fold k's demos, its
percent calibrated on the other folds' held-out pairs only, within the people the demos are
of (no one-person allowance: Table I asks how well one person's executions are told
apart). The demos of fold k are scored by fold k; every erroneous recording by every fold
(the table shows the mean), so correct and erroneous
recordings meet the same models and calibrations (as in the paper: trained on some
executions, tested on others). Error labels are predicted by a classifier refitted without
the recording at hand, unless the recording scored as well as the worst held-out demo of the
fold (then "correct", as ``assessment.recognise_error`` does).
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from poppy_coach.analysis.assessment import label_the_scores_allow
from poppy_coach.analysis.classifier import CORRECT, UNKNOWN, ErrorClassifier
from poppy_coach.analysis.cross_subject import detection_auc
from poppy_coach.analysis.features import BODY_PART_NAMES
from poppy_coach.analysis.calibration import calibration_from, level_percents
from poppy_coach.analysis.model import ExerciseModel
from poppy_coach.analysis.scoring import LEVELS
from poppy_coach.skeleton.orientation import with_derived_orientations
from poppy_coach.skeleton.recording import Recording

ARMS = ("left_arm", "right_arm")


@dataclass(frozen=True)
class Row:
    name: str
    label: str  # "correct" or "error"
    error: str  # e.g. "E1" ("" when correct)
    body_part: str  # at fault ("" when correct)
    global_score: float
    body_parts: dict[str, float]
    predicted: str  # classifier label: "correct", "E1:left_arm", ... or "unknown"
    confidence: float


@dataclass(frozen=True)
class ExerciseResult:
    exercise: str
    rows: list[Row]
    worst_error_by_fold: list[float]  # per correct row: highest erroneous score under its fold

    @property
    def correct(self) -> list[Row]:
        return [r for r in self.rows if r.label == "correct"]

    @property
    def erroneous(self) -> list[Row]:
        return [r for r in self.rows if r.label != "correct"]

    @property
    def auc(self) -> float:
        """P(a correct recording scores above an erroneous one), ties counting half."""
        return detection_auc([r.global_score for r in self.correct],
                             [r.global_score for r in self.erroneous])

    @property
    def separated(self) -> bool:
        """Every correct recording scores above every erroneous one: in the table, and
        under each fold model (demo k above every erroneous recording scored by fold k)."""
        in_table = min(r.global_score for r in self.correct) > max(
            r.global_score for r in self.erroneous)
        return in_table and all(r.global_score > w for r, w in
                                zip(self.correct, self.worst_error_by_fold))

    @property
    def body_part_hits(self) -> tuple[int, int]:
        """(hits, cases): single-arm errors whose faulty arm has the lower arm score."""
        cases = [r for r in self.erroneous if r.body_part in ARMS]
        hits = sum(min(ARMS, key=lambda a: r.body_parts[a]) == r.body_part for r in cases)
        return hits, len(cases)

    @property
    def wrong_advice(self) -> int:
        """Recordings given a confident error label that is not theirs (wrong advice)."""
        return sum(r.predicted not in (CORRECT, UNKNOWN, t)
                   for r, t in zip(self.rows, self._truth))

    @property
    def _truth(self) -> list[str]:
        return [CORRECT if r.label == "correct" else f"{r.error}:{r.body_part}"
                for r in self.rows]

    @property
    def errors_named_or_unknown(self) -> tuple[int, int]:
        """(n, of): erroneous recordings whose error is named right or left "unknown" (no
        advice), not given another error's advice nor told they were correct."""
        pairs = [(r, t) for r, t in zip(self.rows, self._truth) if r.label != "correct"]
        return sum(r.predicted in (t, UNKNOWN) for r, t in pairs), len(pairs)

    @property
    def classifier_accuracy(self) -> float:
        return float(np.mean([r.predicted == t for r, t in zip(self.rows, self._truth)]))


def labelled(items: list[tuple[dict, Recording]]
             ) -> tuple[list[tuple[str, Recording]], list[tuple[str, Recording, str, str]]]:
    """Index rows with their recordings (``cli.options.read_rows``) -> ``evaluate_exercise``'s
    ``correct`` and ``errors``."""
    correct = [(Path(r["file"]).name, rec) for r, rec in items if r["label"] == "correct"]
    errors = [(Path(r["file"]).name, rec, r["error"], r["body_part"])
              for r, rec in items if r["label"] == "error"]
    return correct, errors


def _held_out_label(features: list[np.ndarray], labels: list[str], k: int,
                    x: np.ndarray, percents: dict[str, float], passed: bool
                    ) -> tuple[str, float]:
    """Label of recording k by a classifier fitted without it, as
    ``assessment.recognise_error`` gives it: "correct" when its score passed, "unknown"
    when it names an arm its ``percents`` contradict (``label_the_scores_allow``)."""
    if passed:
        return CORRECT, 1.0
    keep = [i for i in range(len(labels)) if i != k]
    if len({labels[i] for i in keep}) < 2:
        return UNKNOWN, 0.0
    clf = ErrorClassifier().fit(np.array([features[i] for i in keep]), [labels[i] for i in keep])
    p = clf.predict(x)
    return label_the_scores_allow(p.label, percents), p.confidence


def evaluate_exercise(exercise: str, correct: list[tuple[str, Recording]],
                      errors: list[tuple[str, Recording, str, str]], positions_only: bool = False,
                      **hyper) -> ExerciseResult:
    """Table I rows of one exercise. ``correct``: (name, recording); ``errors``: (name,
    recording, error code, body part). ``hyper``: ExerciseModel.fit_report's.

    Fold k is the model fitted without correct demo k, calibrated on the other demos'
    held-out (frame, ideal step) pairs. Demo k is scored by fold k; an erroneous recording
    by every fold (the mean is reported), so that correct and erroneous recordings meet the
    same models. ``positions_only``: every recording scored on its joint positions alone
    (orientations derived, as from a camera) and calibrated so; the error labels still come
    from the classifier on the full deviations.
    """
    # The recordings scored are of the people the model learned from (KERAAL: one person):
    # the question is how well the method tells that person's executions apart, so the
    # calibration is theirs, without the allowance a one-person model grants strangers.
    hyper.setdefault("allowance_spreads", 0.0)
    model, report = ExerciseModel.fit_report(
        exercise, [r for _, r in correct], [(r, e, p) for _, r, e, p in errors], **hyper)
    features = report.error_features + report.loo_features
    labels = report.error_labels + [CORRECT] * len(report.loo_features)
    n_err = len(errors)
    n_folds = len(report.fold_cores)
    allowance = model.meta["allowance_spreads"]
    loo = report.loo_positions if positions_only else report.loo
    folds = [calibration_from([s for s, g in zip(loo, report.fold_of) if g != f],
                              allowance_spreads=allowance) for f in range(n_folds)]
    rows, fold_scores = [], []
    for k, (name, _) in enumerate(correct):
        fold = folds[report.fold_of[k]]
        pct = level_percents(fold, loo[k])
        predicted, confidence = _held_out_label(features, labels, n_err + k,
                                                report.loo_features[k], pct,
                                                pct["global"] >= fold.pass_score)
        rows.append(Row(name, "correct", "", "", pct["global"],
                        {p: pct[p] for p in BODY_PART_NAMES}, predicted, confidence))
    for k, (name, rec, error, part) in enumerate(errors):
        if positions_only:
            rec = with_derived_orientations(rec)
        per_fold = [level_percents(cal, model.score_with(core, rec)[1])
                    for core, cal in zip(report.fold_cores, folds)]
        fold_scores.append([p["global"] for p in per_fold])
        pct = {lv: float(np.mean([p[lv] for p in per_fold])) for lv in LEVELS}
        passed = np.mean([p["global"] >= cal.pass_score for p, cal in zip(per_fold, folds)])
        predicted, confidence = _held_out_label(features, labels, k, report.error_features[k],
                                                pct, passed > 0.5)
        rows.append(Row(name, "error", error, part, pct["global"],
                        {p: pct[p] for p in BODY_PART_NAMES}, predicted, confidence))
    worst_by_fold = np.max(fold_scores, axis=0) if fold_scores else np.full(n_folds, -np.inf)
    return ExerciseResult(exercise, rows, [float(worst_by_fold[g]) for g in report.fold_of])


def _summary(result: ExerciseResult) -> str:
    hits, cases = result.body_part_hits
    named, erroneous = result.errors_named_or_unknown
    return (f"detection AUC {result.auc:.2f}; correct above every error: "
            f"{'yes' if result.separated else 'no'}; faulty arm lowest: {hits}/{cases}; "
            f"error label (held out): {result.classifier_accuracy:.0%} right, "
            f"{result.wrong_advice} confidently wrong; erroneous recordings named right or "
            f"unknown: {named}/{erroneous}")


def to_markdown(results: list[ExerciseResult]) -> str:
    """Table I layout: one table per exercise, then its summary line."""
    out = []
    for res in results:
        out += [f"### {res.exercise}", "",
                "| recording | label | body part at fault | global % | left arm % | "
                "right arm % | spine % | predicted error (confidence) |",
                "|---|---|---|---:|---:|---:|---:|---|"]
        for r in res.rows:
            out.append(f"| {r.name} | {r.label if not r.error else r.error} | "
                       f"{r.body_part or '-'} | {r.global_score:.1f} | "
                       f"{r.body_parts['left_arm']:.1f} | {r.body_parts['right_arm']:.1f} | "
                       f"{r.body_parts['spine']:.1f} | {r.predicted} ({r.confidence:.2f}) |")
        out += ["", _summary(res), ""]
    return "\n".join(out)


def to_csv(results: list[ExerciseResult]) -> str:
    buffer = io.StringIO()
    w = csv.writer(buffer, lineterminator="\n")
    w.writerow(["exercise", "recording", "label", "error", "body_part", "global", "left_arm",
                "right_arm", "spine", "predicted", "confidence"])
    for res in results:
        for r in res.rows:
            w.writerow([res.exercise, r.name, r.label, r.error, r.body_part,
                        f"{r.global_score:.2f}"] +
                       [f"{r.body_parts[p]:.2f}" for p in ("left_arm", "right_arm", "spine")] +
                       [r.predicted, f"{r.confidence:.3f}"])
    return buffer.getvalue()

