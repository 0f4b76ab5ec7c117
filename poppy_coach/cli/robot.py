"""Commands of the robot area: teach, play, import-keraal, motions."""

from __future__ import annotations

import argparse
import sys
import threading
from pathlib import Path
from typing import TYPE_CHECKING, Callable

from poppy_coach.cli.options import (BODY_PARTS, add_language_option, add_motions_dir_option,
                                     add_robot_options, positive_float)

if TYPE_CHECKING:
    from poppy_coach.robot import Robot


def register(commands: argparse._SubParsersAction) -> None:
    """Add this area's commands to the parser."""
    p = commands.add_parser(
        "teach", help="record a move by moving the robot by hand",
        description="Make the chosen body parts compliant and record their motor angles "
                    "while the therapist moves them by hand, until they rest or Enter is "
                    "pressed: it needs the robot.")
    p.add_argument("name", help="saved as <motions-dir>/NAME.json (the old one kept)")
    p.add_argument("--parts", nargs="+", choices=BODY_PARTS, default=["both_arms"],
                   metavar="PART", help="body parts made compliant and recorded, of "
                                        "%(choices)s (default both_arms)")
    p.add_argument("--rate", type=positive_float, default=50.0,
                   help="samples per second (default 50)")
    p.add_argument("--idle-stop", type=float, default=3.0,
                   help="stop after this many seconds without motion (default 3)")
    p.add_argument("--max-duration", type=float, default=120.0,
                   help="stop after this many seconds in any case (default 120)")
    p.add_argument("--guide", nargs="+", metavar="MOVE",
                   help="with --simulator dummy: a simulated therapist's hand moves the "
                        "robot along these moves (files or names of moves), one after the "
                        "other, with tremor and a pause")
    add_robot_options(p)
    p.set_defaults(run=teach)

    p = commands.add_parser("play", help="play a move or an exercise on the robot")
    p.add_argument("name", help="a move (NAME.json) or an exercise (NAME.exercise.json)")
    p.add_argument("--speed", type=positive_float, default=1.0, help="speed factor (default 1)")
    p.add_argument("--mirror", action="store_true", help="swap left and right")
    p.add_argument("--reverse", action="store_true", help="play backwards")
    p.add_argument("--parts", nargs="+", choices=BODY_PARTS, metavar="PART",
                   help="play only these body parts of a move, of %(choices)s (default all)")
    p.add_argument("--after", choices=["hold", "rest"],
                   help="hold the last posture or go to rest (default: hold for a move, "
                        "rest for an exercise)")
    add_language_option(p, "--language", "--lang", what="language of the cues")
    add_robot_options(p)
    p.set_defaults(run=play)

    p = commands.add_parser("import-keraal",
                            help="import the KERAAL robot's moves and exercises")
    p.add_argument("dir", type=Path, help="a directory with mov/ and exo/ (KERAAL poppy data)")
    add_motions_dir_option(p)
    p.set_defaults(run=import_keraal)

    p = commands.add_parser("motions", help="list moves and exercises with their durations",
                            description="List the moves (NAME.json) and exercises "
                                        "(NAME.exercise.json) of the motions directory: "
                                        "kind, name, duration, then a move's samples and "
                                        "motors or an exercise's moves, pauses and title.")
    add_motions_dir_option(p)
    p.set_defaults(run=motions)


def with_robot(args: argparse.Namespace, body: Callable[[Robot], int], **options: object) -> int:
    """Open the robot of ``args``, run ``body(robot)`` and close it; a robot failure (the bus,
    a busy robot) is one line on stderr and exit status 1."""
    from poppy_coach.robot import RobotBusy, RobotError, open_robot
    try:
        robot = open_robot(args.simulator, port=args.port, wrists=args.wrists, **options)
    except RobotError as e:
        hint = "" if args.simulator else \
            " (no robot on this machine? add --simulator dummy for pypot's simulator)"
        return _robot_failure(e, hint)
    try:
        return body(robot)
    except (RobotError, RobotBusy) as e:
        return _robot_failure(e)
    finally:
        robot.close()


def _robot_failure(e: Exception, hint: str = "") -> int:
    print(f"poppy-coach: robot: {e}{hint}", file=sys.stderr)
    return 1


def teach(args: argparse.Namespace) -> int:
    from poppy_coach.robot import Teacher, load_move, save_move
    from poppy_coach.robot.moves import check_name
    from poppy_coach.robot.simulated_hand import SimulatedHand, chain
    check_name(args.name)
    guide = None
    if args.guide:
        if args.simulator != "dummy":
            print("poppy-coach: teach: --guide needs --simulator dummy (a real robot is "
                  "moved by real hands)", file=sys.stderr)
            return 2
        guide = chain([load_move(_guide_file(g, args.motions_dir)) for g in args.guide])

    def record(robot: Robot) -> int:
        teacher = Teacher(robot, args.parts, rate=args.rate, idle_stop=args.idle_stop,
                          max_duration=args.max_duration)
        hand = SimulatedHand(robot, guide).start() if guide is not None else None
        try:
            return recorded(teacher.start())
        finally:
            if hand is not None:
                hand.close()

    def recorded(teacher: Teacher) -> int:
        print(f"Move the robot's {', '.join(args.parts)} now; recording stops after "
              f"{args.idle_stop:g} s without motion" +
              (" or when you press Enter." if sys.stdin.isatty() else "."))
        enter = threading.Event()
        if sys.stdin.isatty():
            threading.Thread(target=lambda: (sys.stdin.readline(), enter.set()),
                             daemon=True).start()
        while not teacher.wait(0.1) and not enter.is_set():
            pass
        move = teacher.stop()
        path = save_move(move, args.name, args.motions_dir)
        print(f"saved {path}: {move.duration:.2f} s, {len(move.times)} samples")
        return 0

    return with_robot(args, record)


def _guide_file(guide: str, motions_dir: Path) -> Path:
    """A guide given as a file, or as the name of a move of motions_dir or of the shipped
    motions (the KERAAL robot's)."""
    from poppy_coach.paths import MOTIONS_DIR
    from poppy_coach.robot.moves import move_path
    if Path(guide).is_file():
        return Path(guide)
    mine = move_path(guide, motions_dir)
    return mine if mine.exists() else move_path(guide, MOTIONS_DIR)


def play(args: argparse.Namespace) -> int:
    from poppy_coach.errors import InputError
    from poppy_coach.phrases import PhraseBook
    from poppy_coach.robot import ExercisePlayer, MovePlayer, load_move
    from poppy_coach.robot.exercise import exercise_path, load_exercise
    is_exercise = exercise_path(args.name, args.motions_dir).exists()
    if is_exercise:
        if args.parts:
            raise InputError(None, "--parts applies to a move, not to an exercise")
        exercise = load_exercise(args.name, args.motions_dir)
        book = PhraseBook.load(args.language)
    else:
        move = load_move(args.name, args.motions_dir)

    def run(robot: Robot) -> int:
        if is_exercise:
            def say(phrase: str) -> None:
                print(f"  [{phrase}] {book.text(phrase) if phrase in book else ''}")
            player = ExercisePlayer(robot, args.motions_dir, after=args.after or "rest")
            handle = player.play(exercise, args.speed, on_cue=say, mirror=args.mirror,
                                 reverse=args.reverse)
        else:
            handle = MovePlayer(robot, after=args.after or "hold").play(
                move, args.speed, mirror=args.mirror, reverse=args.reverse, parts=args.parts)
        try:
            while not handle.wait(0.2):
                pass
        except KeyboardInterrupt:
            handle.stop()
            handle.wait(2.0)
            print("stopped")
            return 130
        if handle.error is not None:
            return _robot_failure(handle.error)
        print(f"played {args.name}")
        return 0

    return with_robot(args, run)


def import_keraal(args: argparse.Namespace) -> int:
    from poppy_coach.robot.keraal_import import import_keraal as run
    for path in run(args.dir, args.motions_dir):
        print(path)
    return 0


def motions(args: argparse.Namespace) -> int:
    from poppy_coach.robot.motions_list import list_motions
    rows = list_motions(args.motions_dir)
    if not rows:
        print(f"no moves or exercises in {args.motions_dir}")
    for kind, name, duration, detail in rows:
        print(f"{kind:<9} {name:<24} {duration:7.2f} s  {detail}")
    return 0
