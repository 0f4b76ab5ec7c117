"""Commands of the robot-kinematics model: robot-model-study."""

from __future__ import annotations

import argparse
from pathlib import Path

from poppy_coach.cli.options import (add_index_option, add_motions_dir_option, index_rows,
                                     positive_int, read_rows)
from poppy_coach.errors import InputError


def register(commands: argparse._SubParsersAction) -> None:
    """Add this area's commands to the parser."""
    p = commands.add_parser(
        "robot-model-study",
        help="the model learned from the robot's own motion vs the human-expert model",
        description="For each exercise, learn a model from the skeletons a person doing the "
                    "robot's exercise would show (forward kinematics of the Poppy Torso), "
                    "and score the indexed human recordings with it, next to the model "
                    "learned from the human experts (as `poppy-coach evaluate`).")
    add_index_option(p, "index CSV of recordings")
    p.add_argument("--exercise", action="append",
                   help="only these exercises (repeatable; default: every indexed one)")
    p.add_argument("--demos", type=positive_int, default=5,
                   help="synthetic robot demonstrations per exercise (default %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="their random seed (default 0)")
    p.add_argument("--unmirrored", action="store_true",
                   help="also the robot model without the mirror (robot's left = person's left)")
    add_motions_dir_option(p, "where the exercises (NAME.exercise.json) and moves are")
    p.add_argument("--out", type=Path, help="also write the table (Markdown) here")
    p.set_defaults(run=_study)


def _study(args: argparse.Namespace) -> int:
    from poppy_coach.fileio import atomic_write_text
    from poppy_coach.robot.model_study import study, to_markdown

    read = read_rows(index_rows(args.index, args.exercise))  # {exercise: [(row, recording)]}
    recordings = {exercise: [(Path(row["file"]).name, recording, row["label"], row["error"],
                              row["body_part"]) for row, recording in items]
                  for exercise, items in read.items()}
    for exercise, items in recordings.items():
        if sum(label == "correct" for _, _, label, _, _ in items) < 3:
            raise InputError(args.index, f"{exercise}: the human-expert model's leave-one-out "
                                         f"evaluation needs at least three correct recordings")
    table = to_markdown(study(recordings, args.motions_dir, args.demos, args.seed,
                              args.unmirrored))
    print(table)
    if args.out:
        atomic_write_text(args.out, table + "\n")
        print(f"written: {args.out}")
    return 0
