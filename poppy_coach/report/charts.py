"""The report's charts as PNG bytes, drawn with matplotlib (the optional extra "report").

matplotlib is imported by the drawing functions here only, never at package import. Figures
are made with ``matplotlib.figure.Figure`` and the Agg canvas, not pyplot: no global state,
no display needed, safe in a service thread.
"""

from __future__ import annotations

import importlib.util
import io

from poppy_coach.report.colours import ANCHORS, MISSING, score_rgb
from poppy_coach.report.summary import SessionSummary

DPI = 100
PART_STYLES = {"spine": ("#4d4d4d", "s"), "left_arm": ("#2166ac", "^"),
               "right_arm": ("#b2182b", "v")}


def charts_available() -> bool:
    """Whether matplotlib is installed (looked up, not imported)."""
    return importlib.util.find_spec("matplotlib") is not None


def _figure(width: float, height: float):
    from matplotlib.figure import Figure

    return Figure(figsize=(width, height), dpi=DPI, layout="constrained")


def _png(figure) -> bytes:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(figure)
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png")
    return buffer.getvalue()


def _colormap():
    from matplotlib.colors import LinearSegmentedColormap

    return LinearSegmentedColormap.from_list(
        "score", [(s / 100, tuple(c / 255 for c in rgb)) for s, rgb in ANCHORS])


def session_scores_png(summary: SessionSummary, praise: float, replay: float) -> bytes:
    """Global score per repetition (bars coloured by score) and body parts (lines)."""
    rows = summary.rows
    fig = _figure(max(6.0, 0.45 * len(rows) + 2.5), 3.6)
    ax = fig.add_subplot()
    x = list(range(1, len(rows) + 1))
    ax.bar(x, [r.score or 0 for r in rows], width=0.7, label="global",
           color=[score_rgb(r.score) if r.score is not None else MISSING for r in rows],
           edgecolor="#555555", linewidth=0.5)
    for part in summary.body_parts():
        colour, marker = PART_STYLES.get(part, ("#7f7f7f", "o"))
        values = [r.body_parts.get(part) for r in rows]
        ax.plot(x, [float("nan") if v is None else v for v in values], marker=marker,
                color=colour, linewidth=1.2, markersize=4, label=part.replace("_", " "))
    ax.axhline(praise, color="#1a9850", linestyle="--", linewidth=0.8)
    ax.axhline(replay, color="#d73027", linestyle="--", linewidth=0.8)
    start = 0
    for exercise in summary.exercises():
        n = sum(1 for r in rows if r.exercise == exercise)
        if start:
            ax.axvline(start + 0.5, color="#999999", linewidth=0.8)
        ax.text(start + 0.6, 103, exercise, fontsize=9, va="bottom")
        start += n
    ax.set_xticks(x, [str(r.repetition) for r in rows])
    ax.set_xlim(0.4, len(rows) + 0.6)
    ax.set_ylim(0, 112)
    ax.set_xlabel("repetition")
    ax.set_ylabel("score (%)")
    fig.legend(loc="outside upper center", fontsize=8, ncols=4, frameon=False)
    return _png(fig)


def segments_png(summary: SessionSummary) -> bytes:
    """One bar per repetition, its temporal segments coloured by score (as in KERAAL's paper)."""
    rows = [r for r in summary.rows if r.segments]
    fig = _figure(7.0, 0.32 * len(rows) + 1.3)
    ax = fig.add_subplot()
    for i, row in enumerate(rows):
        y = len(rows) - 1 - i
        for seg in row.segments:
            ax.broken_barh([(seg.start, seg.end - seg.start)], (y - 0.4, 0.8),
                           facecolors=score_rgb(seg.score) if seg.score is not None else MISSING,
                           edgecolors="white", linewidth=1.0,
                           hatch="//" if seg.kind == "hold" else None)
    ax.set_yticks(range(len(rows)),
                  [f"{r.exercise} {r.repetition}" for r in reversed(rows)], fontsize=8)
    ax.set_xlim(0, 1)
    ax.set_ylim(-0.6, len(rows) - 0.4)
    ax.set_xlabel("time within the repetition (hatched: holding a posture)")
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize

    fig.colorbar(ScalarMappable(Normalize(0, 100), _colormap()), ax=ax, label="segment score (%)")
    return _png(fig)


def progress_png(summaries: list[SessionSummary]) -> bytes:
    """Mean score per session: per exercise (left), per body part (right)."""
    fig = _figure(9.0, 3.4)
    left, right = fig.subplots(1, 2, sharey=True)
    # One place per session, labelled with its date: sessions come at uneven intervals and
    # the therapist reads them in order, not on a calendar.
    dates = list(range(len(summaries)))
    exercises = list(dict.fromkeys(e for s in summaries for e in s.exercises()))
    for exercise in exercises:
        means = [s.mean_score(exercise) for s in summaries]
        left.plot(dates, [float("nan") if m is None else m for m in means], marker="o",
                  label=exercise)
    parts = list(dict.fromkeys(p for s in summaries for p in s.body_parts()))
    for part in parts:
        colour, marker = PART_STYLES.get(part, ("#7f7f7f", "o"))
        means = [s.mean_body_part(part) for s in summaries]
        right.plot(dates, [float("nan") if m is None else m for m in means], marker=marker,
                   color=colour, label=part.replace("_", " "))
    for ax, title in ((left, "mean score per exercise"), (right, "mean score per body part")):
        ax.set_title(title, fontsize=10)
        ax.set_ylim(0, 105)
        ax.legend(fontsize=8, loc="lower right")
        ax.set_xticks(dates, [f"{s.started:%d %b}" for s in summaries])
        ax.set_xlim(-0.3, len(summaries) - 0.7)
        ax.tick_params(axis="x", labelrotation=30, labelsize=8)
    left.set_ylabel("score (%)")
    return _png(fig)
