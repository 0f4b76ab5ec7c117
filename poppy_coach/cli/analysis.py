"""Commands of the analysis area."""

from __future__ import annotations

import argparse


def register(commands: argparse._SubParsersAction) -> None:
    """Add this area's commands to the parser."""
