"""Commands of the session area: the configuration and the therapist's report.

Each command is one ``_add_<name>(commands)`` function called by ``register``; add new ones
(serve, demo) the same way.
"""

from __future__ import annotations

import argparse
import sys


def register(commands: argparse._SubParsersAction) -> None:
    """Add this area's commands to the parser."""
    _add_config(commands)
    _add_report(commands)


def _add_config_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", metavar="PATH",
                        help="configuration file (default: $POPPY_COACH_CONFIG, else "
                             "/etc/poppy-coach/config.toml)")


def _add_config(commands: argparse._SubParsersAction) -> None:
    parser = commands.add_parser(
        "config", help="check and print the effective configuration as TOML",
        description="Print the effective configuration (file values and defaults) as "
                    "commented TOML; exit 2 with one line per bad key if it is invalid.")
    _add_config_option(parser)
    parser.set_defaults(run=_run_config)


def _run_config(args: argparse.Namespace) -> int:
    from poppy_coach.config import config_errors, dumps_config, load_config

    errors = config_errors(args.config)
    if errors:
        for error in errors:
            print(f"poppy-coach: error: {error}", file=sys.stderr)
        return 2
    print(dumps_config(load_config(args.config)), end="")
    return 0


def _add_report(commands: argparse._SubParsersAction) -> None:
    parser = commands.add_parser(
        "report", help="turn session records into a report for the therapist",
        description="Write report.html (and PNG charts when matplotlib is installed) from "
                    "session records.")
    parser.add_argument("inputs", nargs="*", metavar="DATA_DIR|FILE",
                        help="data directories or session record files (default: "
                             "records.data_dir of the configuration)")
    parser.add_argument("--out", metavar="DIR", help="output directory (default: "
                                                     "<data_dir>/report)")
    parser.add_argument("--patient", help="only this patient's sessions")
    parser.add_argument("--no-charts", action="store_true", help="HTML tables only")
    _add_config_option(parser)
    parser.set_defaults(run=_run_report)


def _run_report(args: argparse.Namespace) -> int:
    from pathlib import Path

    from poppy_coach.config import load_config
    from poppy_coach.report import write_report

    config = load_config(args.config)
    data_dir = Path(config.records.data_dir)
    inputs = [Path(p) for p in args.inputs] or [data_dir]
    out = Path(args.out) if args.out else data_dir / "report"
    result = write_report(inputs, out, patient=args.patient, charts=not args.no_charts,
                          praise=config.session.praise_threshold,
                          replay=config.session.replay_threshold)
    print(f"report: {result.html}")
    if not result.charts:
        print("(no charts: install the 'report' extra, pip install 'poppy-coach[report]')")
    return 0
