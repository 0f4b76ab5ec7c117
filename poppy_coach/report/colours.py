"""One colour scale for scores, shared by the HTML tables and the matplotlib charts.

Red (0 %) through yellow (50 %) to green (100 %), the anchors of ColorBrewer's RdYlGn, so a
score looks the same in a table cell, a segment bar and a chart.
"""

from __future__ import annotations

ANCHORS = ((0.0, (0xD7, 0x30, 0x27)), (50.0, (0xFE, 0xE0, 0x8B)), (100.0, (0x1A, 0x98, 0x50)))
MISSING = "#d9d9d9"  # no score (not computed)


def score_rgb(score: float) -> tuple[float, float, float]:
    """The colour of a score in percent, as (r, g, b) in 0-1."""
    score = min(max(float(score), 0.0), 100.0)
    for (s0, c0), (s1, c1) in zip(ANCHORS, ANCHORS[1:]):
        if score <= s1:
            w = (score - s0) / (s1 - s0)
            return tuple((a + w * (b - a)) / 255 for a, b in zip(c0, c1))
    raise AssertionError("unreachable: the score is clamped to 0-100")


def score_hex(score: float | None) -> str:
    if score is None:
        return MISSING
    return "#" + "".join(f"{round(c * 255):02x}" for c in score_rgb(score))
