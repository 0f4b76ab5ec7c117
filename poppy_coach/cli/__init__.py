"""The ``poppy-coach`` command: argument parsing only; each command calls into the package.

Commands are grouped by area, one module each, and every module has ``register(subparsers)``
that adds its commands with ``set_defaults(run=function)``. Only the area of the command
given is imported (``AREA_OF``); ``--help`` and an unknown command import them all. Heavy
imports (numpy, pypot, zenoh) happen inside the command functions.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import sys
from collections.abc import Sequence

# One BLAS thread, set before numpy loads (nothing above imports it; the environment may
# say otherwise): the matrices here are small (d ~ 70), and OpenBLAS threads only cost their
# start-up, their memory and, on a busy board, waits for a free core (gmm.single_thread_blas).
for _variable in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")

from poppy_coach import __version__  # noqa: E402 (after the BLAS threads are set)
from poppy_coach.errors import InputError, TransientError  # noqa: E402

# The module of poppy_coach.cli that registers each command, in the order of --help
# (tests/test_startup.py checks it against what the modules register).
AREA_OF = {
    "learn": "analysis", "assess": "analysis", "evaluate": "analysis",
    "cross-subject": "analysis",
    "teach": "robot", "play": "robot", "import-keraal": "robot", "motions": "robot",
    "host": "link", "record": "link",
    "config": "session", "report": "session", "serve": "session", "demo": "session",
    "kimore-study": "live", "live-agreement": "live",
    "credentials": "security",
    "benchmark": "benchmark", "live-benchmark": "benchmark", "link-benchmark": "benchmark",
    "parts-benchmark": "benchmark", "robot-benchmark": "benchmark",
    "robot-model-study": "robot_model",
    "programme": "programme",
}


def _command(argv: Sequence[str]) -> str | None:
    """The command named in ``argv``: its first word that is no option (the top-level
    options take no value)."""
    return next((a for a in argv if not a.startswith("-")), None)


def build_parser(argv: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The parser of every command or, given the ``argv`` to parse and a known command in
    it, of that command's area only (so that one command does not import all of them)."""
    parser = argparse.ArgumentParser(
        prog="poppy-coach", description="A Poppy robot coach for low-back-pain rehabilitation.")
    parser.add_argument("--version", action="version", version=f"poppy-coach {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="log debug messages")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    command = None if argv is None else _command(argv)
    areas = [AREA_OF[command]] if command in AREA_OF else dict.fromkeys(AREA_OF.values())
    for area in areas:
        importlib.import_module(f"poppy_coach.cli.{area}").register(commands)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    args = build_parser(argv).parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format="%(levelname)s %(name)s: %(message)s", stream=sys.stderr)
    if not args.verbose:
        # pypot narrates every motor it instantiates and each start and stop of its sync
        # loop (about 20 lines per robot opened); its warnings and errors still show.
        logging.getLogger("pypot").setLevel(logging.WARNING)
    try:
        return int(args.run(args) or 0)
    except InputError as e:
        print(f"poppy-coach: error: {e}", file=sys.stderr)
        return 2
    except TransientError as e:  # worth a retry (systemd's Restart=on-failure does)
        print(f"poppy-coach: error: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        # The reader of our output went away (`poppy-coach motions | head`): not an error.
        # Point stdout at /dev/null so that flushing it at exit does not fail again.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
