"""Parsing numeric text tables row by row, so that a bad value is reported with its row."""

from __future__ import annotations

import gzip
import io
import re
import warnings
from pathlib import Path

import numpy as np

from poppy_coach.errors import RecordingError

_SEPARATORS = re.compile(r"[,\s]+")


def read_text(path: str | Path) -> str:
    """The text of a file, gunzipped when it ends in .gz."""
    path = Path(path)
    try:
        if path.suffix == ".gz":
            with gzip.open(path, "rt", encoding="utf-8") as f:
                return f.read()
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise RecordingError(path, "no such file") from None
    except (OSError, UnicodeDecodeError, EOFError) as e:
        raise RecordingError(path, f"cannot be read as text: {e}") from None


def parse_rows(path: str | Path, text: str, allowed_columns: tuple[int, ...]
               ) -> tuple[np.ndarray, np.ndarray]:
    """Rows of numbers separated by spaces or commas (trailing separators and blank lines ok).

    Returns (values, line_numbers): values (N, allowed_columns[0]) float64, rows wider than
    that (extra bodies) cut to it; line_numbers 1-based, for messages by callers.
    """
    uniform = _parse_uniform(text, allowed_columns[0])
    if uniform is not None:
        return uniform
    width = allowed_columns[0]
    rows, lines = [], []
    for number, line in enumerate(text.splitlines(), start=1):
        fields = [f for f in _SEPARATORS.split(line.strip()) if f]
        if not fields:
            continue
        if len(fields) not in allowed_columns:
            raise RecordingError(path, f"{len(fields)} value{'' if len(fields) == 1 else 's'}"
                                       f", expected {' or '.join(map(str, allowed_columns))}",
                                 where=f"row {number}")
        try:
            values = [float(f) for f in fields[:width]]
        except ValueError:
            bad = next(f for f in fields[:width] if not _is_float(f))
            raise RecordingError(path, f"non-numeric value {bad!r}",
                                 where=f"row {number}") from None
        if not np.isfinite(values).all():
            raise RecordingError(path, "NaN or infinite value", where=f"row {number}")
        rows.append(values)
        lines.append(number)
    if not rows:
        raise RecordingError(path, "no frames")
    return np.array(rows, dtype=float), np.array(lines)


def _parse_uniform(text: str, width: int) -> tuple[np.ndarray, np.ndarray] | None:
    """The usual file at C speed (numpy's loadtxt; the same float parsing): every row
    ``width`` finite numbers separated by spaces. None for anything else (commas, other
    widths, bad values), which the row-by-row parser then reads or reports with its row."""
    if "," in text:
        return None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "input contained no data": the parser says so
            values = np.loadtxt(io.StringIO(text), dtype=float, ndmin=2, comments=None)
    except ValueError:
        return None
    lines = np.array([n for n, line in enumerate(text.splitlines(), start=1) if line.strip()])
    if (values.shape[1:] != (width,) or len(values) != len(lines) or not len(values)
            or not np.isfinite(values).all()):
        return None
    return values, lines


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True
