"""Commands of the live assessor: kimore-study, live-agreement (live-benchmark:
cli/benchmark.py)."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from poppy_coach.cli.options import (add_index_option, add_models_dir_option, load_model,
                                     positive_int, read_csv)
from poppy_coach.errors import InputError
from poppy_coach.paths import SHARED_DATA_DIR

KIMORE = SHARED_DATA_DIR / "kimore"


def register(commands: argparse._SubParsersAction) -> None:
    """Add this area's commands to the parser."""
    p = commands.add_parser(
        "kimore-study", help="learn KIMORE exercises from the experts, correlate with TS",
        description="Learn each KIMORE exercise from the Expert subjects' recordings cut into "
                    "repetitions, score every other subject (offline and live), and print the "
                    "Spearman correlation of the scores with the clinical total score TS_EsN.")
    p.add_argument("--data", type=Path, default=KIMORE,
                   help="KIMORE folder with index.csv and scores.csv (default: %(default)s)")
    p.add_argument("--exercise", action="append", help="only these (Es1, Es2, Es3; repeatable)")
    p.add_argument("--per-expert", type=positive_int, default=3,
                   help="middle repetitions of each expert to learn from (default: %(default)s)")
    p.add_argument("--positions-only", action="store_true",
                   help="score the other subjects on their joint positions only (orientations "
                        "derived, as from a camera)")
    p.add_argument("--json", type=Path, help="also write every subject's scores here")
    p.set_defaults(run=_kimore_study)

    p = commands.add_parser(
        "live-agreement", help="live against offline assessment of every indexed recording",
        description="Stream every recording of the index through the live assessor and print "
                    "its global score and error beside the offline assessment's, same model "
                    "(models/<EXERCISE>.npz), with the largest and median differences.")
    add_index_option(p, "index CSV with file and exercise columns")
    add_models_dir_option(p, "folder of the exercise models")
    p.add_argument("--positions-only", action="store_true",
                   help="derive orientations from positions first, as for a webcam source")
    p.set_defaults(run=_live_agreement)


def kimore_exercise(data: Path, index: list[dict], scores: dict[str, dict], exercise: str
                    ) -> tuple[dict, dict[str, str], dict[str, float]]:
    """One KIMORE exercise's recordings, groups and clinical total scores (TS, NaN when
    missing), by subject; an unreadable recording is skipped, saying so."""
    from poppy_coach.recordings import read_recording

    recordings, groups, clinical = {}, {}, {}
    for row in (r for r in index if r["exercise"] == exercise):
        try:
            recordings[row["subject"]] = read_recording(data / row["position"])
        except InputError as e:
            print(f"  skipped {row['subject']} {exercise}: {e}")
            continue
        groups[row["subject"]] = row["group"]
        ts = scores.get(row["subject"], {}).get(f"TS_{exercise}")
        clinical[row["subject"]] = float(ts) if ts not in (None, "") else math.nan
    return recordings, groups, clinical


def kimore_tables(data: Path) -> tuple[list[dict], dict[str, dict]]:
    """KIMORE's index rows and its clinical scores by subject."""
    index = read_csv(data / "index.csv", ("subject", "group", "exercise", "position"))
    return index, {r["subject"]: r for r in read_csv(data / "scores.csv", ("subject",))}


def _kimore_study(args: argparse.Namespace) -> int:
    from poppy_coach.analysis.kimore_study import EXPERT, study_exercise

    index, scores = kimore_tables(args.data)
    exercises = args.exercise or sorted({r["exercise"] for r in index})
    unknown = sorted(set(exercises) - {r["exercise"] for r in index})
    if unknown:
        raise InputError(args.data / "index.csv", f"no recordings of {', '.join(unknown)}")
    out = {}
    print(f"{'exercise':8s} {'experts':>7s} {'subjects':>8s}  {'offline rho (p)':>16s}  "
          f"{'live rho (p)':>16s}")
    for exercise in exercises:
        recordings, groups, clinical = kimore_exercise(args.data, index, scores, exercise)
        n_experts = sum(g == EXPERT for g in groups.values())
        if n_experts < 2:
            raise InputError(args.data / "index.csv", f"exercise {exercise}: {n_experts} "
                                                      f"readable Expert recordings, 2 needed")
        result, _ = study_exercise(exercise, recordings, groups, clinical, args.per_expert,
                                   args.positions_only)
        off, live = result.spearman("offline"), result.spearman("live")
        print(f"{exercise:8s} {n_experts:7d} {len(result.subjects):8d}  "
              f"{off[0]:+.2f} (p={off[1]:.2f})   {live[0]:+.2f} (p={live[1]:.2f})")
        for s in result.subjects:
            print(f"    {s.subject:7s} {s.group:10s} TS {s.clinical:5.1f}  offline "
                  f"{s.offline:5.1f} ({s.offline_repetitions} reps)  live {s.live:5.1f} "
                  f"({s.live_repetitions} reps)")
        print("    " + _kimore_summary(result.subjects))
        out[exercise] = {"expert_repetitions": result.expert_repetitions,
                         "spearman_offline": off, "spearman_live": live,
                         "subjects": [vars(s) for s in result.subjects]}
    if args.json:
        from poppy_coach.fileio import atomic_write_text

        atomic_write_text(args.json, json.dumps(out, indent=1) + "\n")
    return 0


def _kimore_summary(subjects: list) -> str:
    """The figures of docs/live.md over one exercise's subjects."""
    import numpy as np

    offline = np.array([s.offline for s in subjects])
    gap = np.array([abs(s.live - s.offline) for s in subjects])
    reps = np.array([abs(s.live_repetitions - s.offline_repetitions) for s in subjects])
    return (f"offline scores median {np.nanmedian(offline):.1f}, max {np.nanmax(offline):.1f} %;"
            f" |live - offline| largest {np.nanmax(gap):.1f} points; repetitions live / offline "
            f"{sum(s.live_repetitions for s in subjects)} / "
            f"{sum(s.offline_repetitions for s in subjects)}, within one for "
            f"{int((reps <= 1).sum())} of {len(subjects)} subjects (at most {reps.max()} apart)")


def _live_agreement(args: argparse.Namespace) -> int:
    import numpy as np

    from poppy_coach.analysis.live_agreement import compare_with_offline
    from poppy_coach.recordings import read_recording
    from poppy_coach.session.models import model_path
    from poppy_coach.skeleton.orientation import with_derived_orientations

    rows = read_csv(args.index, ("file", "exercise"))
    models = {}  # exercise -> ExerciseModel, loaded when first needed
    differences, same_error = [], 0
    print(f"{'recording':28s} {'offline':>7s} {'live':>6s} {'diff':>6s}  "
          "offline error / live error")
    for row in rows:
        exercise = row["exercise"]
        if exercise not in models:
            models[exercise] = load_model(model_path(exercise, args.models_dir), exercise)
        recording = read_recording(args.index.parent / row["file"])
        if args.positions_only:
            recording = with_derived_orientations(recording)
        agreement = compare_with_offline(models[exercise], recording, args.positions_only)
        reps = agreement.repetitions
        live = reps[0].global_score if reps else float("nan")
        diff = live - agreement.offline.global_score
        differences.append(abs(diff))
        same_error += agreement.offline_error == agreement.live_error
        print(f"{Path(row['file']).name:28s} {agreement.offline.global_score:7.1f} {live:6.1f} "
              f"{diff:+6.1f}  {agreement.offline_error} / {agreement.live_error}"
              f"{'' if len(reps) == 1 else f'  ({len(reps)} repetitions found)'}")
    d = np.array(differences)
    print(f"{len(d)} recordings: |live - offline| largest {np.nanmax(d):.1f}, median "
          f"{np.nanmedian(d):.1f} points; same error {same_error}/{len(d)}")
    return 0
