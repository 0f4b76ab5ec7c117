"""Options, argument types and inputs shared by the command modules.

Every option that several commands take is defined here once: the configuration file, the
language (the phrase book's), the robot's body parts, the robot to open, the motions and
models directories, and the index CSV of labelled recordings with its reader; so is loading
a model file. Heavy modules (numpy, the robot package) are imported only when a value is
needed.
"""

from __future__ import annotations

import argparse
import csv
from collections import defaultdict
from pathlib import Path
from typing import TYPE_CHECKING, Iterator

from poppy_coach.errors import InputError
from poppy_coach.paths import MODELS_DIR, MOTIONS_DIR, SHARED_DATA_DIR
from poppy_coach.phrases import LANGUAGES

if TYPE_CHECKING:
    from poppy_coach.analysis.model import ExerciseModel
    from poppy_coach.cli.progress import Progress

DEFAULT_INDEX = SHARED_DATA_DIR / "keraal" / "index.csv"
INDEX_COLUMNS = ("file", "exercise", "label")  # and optionally error, body_part, subject


def add_config_option(parser: argparse.ArgumentParser, applies: str = "") -> None:
    """``--config PATH``; ``applies``: which part of the file the command uses."""
    parser.add_argument("--config", metavar="PATH",
                        help=f"configuration file{applies} (default: $POPPY_COACH_CONFIG, "
                             "else /etc/poppy-coach/config.toml)")


def add_language_option(parser: argparse.ArgumentParser, *names: str,
                        what: str = "language of the output") -> None:
    """``--language`` (or ``names``): one of the phrase book's languages."""
    parser.add_argument(*(names or ("--language",)), choices=LANGUAGES, default="en",
                        help=f"{what} (default: %(default)s)")


def add_models_dir_option(parser: argparse.ArgumentParser, what: str) -> None:
    """``--models-dir DIR``: where the exercise models (<EXERCISE>.npz) are."""
    parser.add_argument("--models-dir", type=Path, default=MODELS_DIR,
                        help=f"{what} (default: %(default)s)")


def add_motions_dir_option(parser: argparse.ArgumentParser,
                           what: str = "where moves and exercises live") -> None:
    """``--motions-dir DIR``: where the moves (NAME.json) and exercises are."""
    parser.add_argument("--motions-dir", type=Path, default=MOTIONS_DIR,
                        help=f"{what} (default {MOTIONS_DIR})")


def add_robot_options(parser: argparse.ArgumentParser) -> None:
    """The robot to open (``cli.robot.with_robot``): --simulator, --port, --wrists, and
    --motions-dir."""
    parser.add_argument("--simulator", choices=["dummy"], help="use pypot's dummy simulator")
    parser.add_argument("--port", default="auto",
                        help="serial port of the motor bus (default auto)")
    parser.add_argument("--wrists", action="store_true",
                        help="the robot has the KERAAL wrist motors (ids 45, 46, 55, 56)")
    add_motions_dir_option(parser)


def add_index_option(parser: argparse.ArgumentParser, what: str = "index CSV",
                     default: Path | None = DEFAULT_INDEX) -> None:
    """``--index CSV``: labelled recordings (``read_index``); default the KERAAL data's."""
    parser.add_argument("--index", type=Path, default=default,
                        help=f"{what} (default: {default})" if default else
                        f"{what} (e.g. {DEFAULT_INDEX})")


class _BodyParts:
    """The robot's body parts (``poppy_coach.robot.parts.PARTS``) as argparse choices, read
    when first needed (a --parts given, --help): importing the robot package would slow
    down every command. Options using it need a ``metavar``, or argparse reads it at once."""

    def __iter__(self) -> Iterator[str]:
        from poppy_coach.robot.parts import PARTS
        return iter(PARTS)

    def __contains__(self, name: object) -> bool:
        return name in tuple(self)


BODY_PARTS = _BodyParts()


def positive_float(text: str) -> float:
    """An argparse type: a number above zero (argparse reports anything else, exit 2)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a positive number, not {text}")
    return value


def positive_int(text: str) -> int:
    """An argparse type: a whole number above zero."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, not {text}")
    return value


def read_csv(path: Path, columns: tuple[str, ...]) -> list[dict]:
    """Rows of a CSV file with a header holding at least ``columns``."""
    try:
        with open(path, newline="", encoding="utf-8") as f:
            reader = csv.DictReader(f)
            missing = [c for c in columns if c not in (reader.fieldnames or [])]
            if missing:
                raise InputError(path, f"missing column(s) {', '.join(missing)}", where="row 1")
            return list(reader)
    except FileNotFoundError:
        raise InputError(path, "no such file") from None
    except UnicodeDecodeError:
        raise InputError(path, "not a UTF-8 text file") from None


def read_index(path: Path) -> list[dict]:
    """Rows of an index CSV, each with its file resolved against the CSV's folder."""
    rows = []
    for number, row in enumerate(read_csv(path, INDEX_COLUMNS), start=2):
        if row["label"] not in ("correct", "error"):
            raise InputError(path, f"label {row['label']!r} is not correct or error",
                             where=f"row {number}")
        if row["label"] == "error" and bool(row.get("error")) != bool(row.get("body_part")):
            raise InputError(path, "an error row needs both error and body_part, or neither",
                             where=f"row {number}")
        rows.append(dict(row, file=path.parent / row["file"]))
    return rows


def index_rows(index: Path, exercises: list[str] | None) -> list[dict]:
    """The rows of the index CSV of the chosen exercises (all when None)."""
    rows = [r for r in read_index(index) if not exercises or r["exercise"] in exercises]
    if not rows:
        raise InputError(index, "no recordings of the chosen exercises")
    return rows


def read_rows(rows: list[dict], progress: "Progress | None" = None) -> dict[str, list]:
    """{exercise: [(row, recording)]}, each row's recording read."""
    from poppy_coach.recordings import read_recording

    out: dict[str, list] = defaultdict(list)
    for row in rows:
        if progress is not None:
            progress.step(f"reading {Path(row['file']).name}")
        out[row["exercise"]].append((row, read_recording(row["file"])))
    return dict(out)


def load_model(path: Path, exercise: str | None = None) -> "ExerciseModel":
    """The exercise model in ``path`` (``exercise``, when given, must be its exercise)."""
    from poppy_coach.analysis.model import ExerciseModel

    return ExerciseModel.load(path, exercise)
