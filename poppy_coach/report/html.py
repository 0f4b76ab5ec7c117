"""The report page: one self-contained HTML file (CSS inline, charts embedded as PNG data).

Tables carry the information on their own (cells and segment bars coloured by score), so the
page is complete without matplotlib; charts, when given, come on top.
"""

from __future__ import annotations

import base64
from datetime import datetime, timezone
from html import escape
from typing import Sequence

from poppy_coach import __version__
from poppy_coach.report.colours import score_hex
from poppy_coach.report.summary import SegmentSpan, SessionSummary, ordered_body_parts

STYLE = """
body { font-family: sans-serif; margin: 1.5em; color: #222; max-width: 80em; }
h1 { font-size: 1.5em; } h2 { border-bottom: 2px solid #444; margin-top: 2em; }
h3 { margin-top: 1.6em; }
table { border-collapse: collapse; margin: 0.6em 0; font-size: 0.92em; }
th, td { border: 1px solid #bbb; padding: 0.25em 0.55em; text-align: left; }
th { background: #eee; }
td.score { text-align: right; font-weight: bold; }
.bar { display: flex; width: 14em; height: 1.1em; border: 1px solid #888; }
.bar span { display: block; height: 100%; }
.bar span.hold { background-image: repeating-linear-gradient(45deg, transparent 0 3px,
  rgba(255,255,255,.55) 3px 5px); }
.legend span { display: inline-block; padding: 0 0.6em; margin-right: 0.2em; }
.muted { color: #777; } img { max-width: 100%; display: block; margin: 0.5em 0; }
"""


def score_cell(score: float | None) -> str:
    if score is None:
        return '<td class="score muted">-</td>'
    return f'<td class="score" style="background:{score_hex(score)}">{score:.0f}</td>'


def segment_bar(segments: Sequence[SegmentSpan]) -> str:
    """A repetition's temporal segments as one bar of spans coloured by score."""
    if not segments:
        return '<span class="muted">-</span>'
    spans = "".join(
        f'<span class="{"hold" if s.kind == "hold" else ""}" '
        f'style="width:{100 * (s.end - s.start):.2f}%;background:{score_hex(s.score)}" '
        f'title="{escape(s.kind or "segment")}: '
        f'{"-" if s.score is None else f"{s.score:.0f} %"}"></span>' for s in segments)
    return f'<div class="bar">{spans}</div>'


def image(png: bytes | None, alt: str) -> str:
    if png is None:
        return ""
    data = base64.b64encode(png).decode("ascii")
    return f'<img alt="{escape(alt)}" src="data:image/png;base64,{data}">'


def progress_table(summaries: list[SessionSummary]) -> str:
    exercises = list(dict.fromkeys(e for s in summaries for e in s.exercises()))
    parts = ordered_body_parts(p for s in summaries for p in s.body_parts())
    head = "".join(f"<th>{escape(x)}</th>" for x in
                   ["session", "ended", "repetitions", "mean score"] + exercises
                   + [p.replace("_", " ") for p in parts])
    rows = []
    for s in summaries:
        cells = [f"<td>{escape(s.label)}</td>", f"<td>{escape(s.status)}</td>",
                 f"<td>{len(s.rows)}</td>", score_cell(s.mean_score())]
        cells += [score_cell(s.mean_score(e)) for e in exercises]
        cells += [score_cell(s.mean_body_part(p)) for p in parts]
        rows.append("<tr>" + "".join(cells) + "</tr>")
    return f"<table><tr>{head}</tr>{''.join(rows)}</table>"


def repetitions_table(summary: SessionSummary) -> str:
    parts = summary.body_parts()
    head = "".join(f"<th>{escape(x)}</th>" for x in
                   ["#", "exercise", "repetition", "score"] + [p.replace("_", " ") for p in parts]
                   + ["segments", "error", "advice given", "feedback", "duration (s)"])
    rows = []
    for n, r in enumerate(summary.rows, 1):
        cells = [f"<td>{n}</td>", f"<td>{escape(r.exercise)}</td>", f"<td>{r.repetition}</td>",
                 score_cell(r.score)]
        cells += [score_cell(r.body_parts.get(p)) for p in parts]
        cells += [f"<td>{segment_bar(r.segments)}</td>", f"<td>{escape(r.error)}</td>",
                  f"<td>{escape(r.advice)}</td>", f"<td>{escape(r.feedback)}</td>",
                  f"<td>{'' if r.duration is None else f'{r.duration:.1f}'}</td>"]
        rows.append("<tr>" + "".join(cells) + "</tr>")
    if not rows:
        return '<p class="muted">No repetition recorded in this session.</p>'
    return f"<table><tr>{head}</tr>{''.join(rows)}</table>"


def legend() -> str:
    return ('<p class="legend">Scores (%): ' + "".join(
        f'<span style="background:{score_hex(s)}">{s}</span>' for s in (0, 25, 50, 75, 100))
        + ' - segment bars: one repetition from start to end, hatched parts are held '
          'postures.</p>')


def page(patients: dict[str, list[SessionSummary]], charts: dict[str, bytes | None],
         praise: float, replay: float) -> str:
    """The whole page; ``charts`` maps chart ids (see ``chart_id``) to PNG bytes."""
    generated = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    body = [f"<h1>poppy-coach report</h1><p class='muted'>Generated {generated} by "
            f"poppy-coach {__version__}. Praise at {praise:.0f} % and above, demonstration "
            f"replayed below {replay:.0f} %.</p>", legend()]
    for patient, summaries in patients.items():
        first, last = summaries[0], summaries[-1]
        body.append(f"<h2>Patient {escape(patient)}</h2><p>{len(summaries)} session(s), "
                    f"{escape(first.label)} to {escape(last.label)}.</p>")
        body.append("<h3>Across sessions</h3>" + progress_table(summaries))
        body.append(image(charts.get(chart_id(patient, None, "progress")),
                          f"{patient}: scores across sessions"))
        for s in reversed(summaries):  # the latest session first
            stem = s.session.path.stem
            body.append(f"<h3>Session {escape(s.label)} <span class='muted'>"
                        f"({escape(s.status)}; {escape(s.session.path.name)})</span></h3>")
            body.append(image(charts.get(chart_id(patient, stem, "scores")),
                              f"{patient} {s.label}: scores per repetition"))
            body.append(repetitions_table(s))
            body.append(image(charts.get(chart_id(patient, stem, "segments")),
                              f"{patient} {s.label}: temporal segments"))
    return ("<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
            "<title>poppy-coach report</title>"
            f"<style>{STYLE}</style></head><body>{''.join(body)}</body></html>\n")


def chart_id(patient: str, session_stem: str | None, kind: str) -> str:
    """The chart's file name stem beside the page."""
    return f"{session_stem}_{kind}" if session_stem else f"{patient}_{kind}"
