"""What the report shows, computed from session records: plain data, no drawing, no HTML."""

from __future__ import annotations

from dataclasses import dataclass, field
from datetime import datetime
from statistics import fmean
from typing import Iterable

from poppy_coach.records import Session, finite_or_none

# Body parts in the order a therapist reads them; others found in records follow, sorted.
BODY_PART_ORDER = ("spine", "left_arm", "right_arm")


@dataclass(frozen=True)
class SegmentSpan:
    """A temporal segment as a fraction [start, end) of its repetition, and its score."""
    start: float
    end: float
    score: float | None
    kind: str = ""


@dataclass(frozen=True)
class RepetitionRow:
    exercise: str
    repetition: int            # within its exercise, as the coach numbers it
    score: float | None
    body_parts: dict[str, float | None]
    segments: tuple[SegmentSpan, ...]
    error: str                 # "" when none was recognised
    advice: str
    feedback: str
    duration: float | None     # seconds, when the record has start and end


@dataclass
class SessionSummary:
    session: Session
    rows: list[RepetitionRow] = field(default_factory=list)

    @property
    def started(self) -> datetime:
        return self.session.started

    @property
    def label(self) -> str:
        return f"{self.started:%Y-%m-%d %H:%M}"

    def exercises(self) -> list[str]:
        return list(dict.fromkeys(r.exercise for r in self.rows))

    def mean_score(self, exercise: str | None = None) -> float | None:
        return _mean(r.score for r in self.rows if exercise in (None, r.exercise))

    def mean_body_part(self, part: str, exercise: str | None = None) -> float | None:
        return _mean(r.body_parts.get(part) for r in self.rows
                     if exercise in (None, r.exercise))

    def body_parts(self) -> list[str]:
        return ordered_body_parts(p for r in self.rows for p in r.body_parts)

    @property
    def status(self) -> str:
        """How the session ended, as the therapist needs to know it."""
        if self.session.torn or not self.session.complete:
            return "interrupted (power cut or crash)"
        end = self.session.of_type("session_end")[-1]
        return str(end.get("reason", "completed"))


def summarise(session: Session) -> SessionSummary:
    """The report's rows of one session's repetition records."""
    summary = SessionSummary(session)
    for record in session.repetitions:
        start, end = finite_or_none(record.get("start")), finite_or_none(record.get("end"))
        error = record.get("error") or {}
        error_text = " / ".join(str(error[k]) for k in ("label", "body_part") if error.get(k)) \
            if isinstance(error, dict) else str(error)
        summary.rows.append(RepetitionRow(
            exercise=str(record["exercise"]), repetition=int(record["repetition"]),
            score=finite_or_none(record["global_score"]),
            body_parts={str(k): finite_or_none(v)
                        for k, v in (record.get("body_parts") or {}).items()},
            segments=segment_spans(record.get("segments") or []),
            error=error_text, advice=str(record.get("advice_given") or ""),
            feedback=str(record.get("feedback") or ""),
            duration=(end - start) if start is not None and end is not None else None))
    return summary


def segment_spans(segments: list) -> tuple[SegmentSpan, ...]:
    """Segments as fractions of the repetition.

    Records hold ``{"start", "end", "score", "kind"}`` items (times in any one unit); bare
    scores are accepted too, drawn as equal parts. Items with unusable times fall back to
    equal parts for the whole repetition, so a bad value never hides the others.
    """
    if not segments:
        return ()
    items = [s if isinstance(s, dict) else {"score": s} for s in segments]
    scores = [finite_or_none(s.get("score")) for s in items]
    starts = [finite_or_none(s.get("start")) for s in items]
    ends = [finite_or_none(s.get("end")) for s in items]
    kinds = [str(s.get("kind") or "") for s in items]
    if None in starts or None in ends or min(starts) >= max(ends):
        n = len(items)
        return tuple(SegmentSpan(i / n, (i + 1) / n, sc, k)
                     for i, (sc, k) in enumerate(zip(scores, kinds)))
    origin, span = min(starts), max(ends) - min(starts)
    return tuple(SegmentSpan((a - origin) / span, (b - origin) / span, sc, k)
                 for a, b, sc, k in zip(starts, ends, scores, kinds))


def ordered_body_parts(parts: Iterable[str]) -> list[str]:
    """The distinct parts, in BODY_PART_ORDER first, then any others sorted."""
    found = set(parts)
    return [p for p in BODY_PART_ORDER if p in found] + sorted(found - set(BODY_PART_ORDER))


def _mean(values: Iterable[float | None]) -> float | None:
    values = [v for v in values if v is not None]
    return fmean(values) if values else None
