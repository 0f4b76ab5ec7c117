"""Options and argument types shared by the command modules."""

from __future__ import annotations

import argparse


def add_config_option(parser: argparse.ArgumentParser, applies: str = "") -> None:
    """``--config PATH``; ``applies``: which part of the file the command uses."""
    parser.add_argument("--config", metavar="PATH",
                        help=f"configuration file{applies} (default: $POPPY_COACH_CONFIG, "
                             "else /etc/poppy-coach/config.toml)")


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
