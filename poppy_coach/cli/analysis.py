"""Commands of the analysis area: learn, assess, evaluate, cross-subject (benchmark:
cli/benchmark.py)."""

from __future__ import annotations

import argparse
import json
import time
from collections import defaultdict
from pathlib import Path

from poppy_coach.cli.options import (add_index_option, add_language_option,
                                     add_models_dir_option, index_rows, load_model,
                                     positive_int, read_index, read_rows)
from poppy_coach.cli.progress import Progress
from poppy_coach.errors import InputError


def _components(text: str) -> int | str:
    """--components: a positive count, or "bic"."""
    return "bic" if text.lower() == "bic" else positive_int(text)


def register(commands: argparse._SubParsersAction) -> None:
    """Add this area's commands to the parser."""
    p = commands.add_parser("learn", help="learn exercise models from expert recordings",
                            description="Learn one model per exercise, from an index CSV "
                                        "(file, exercise, label, error, body_part) or from "
                                        "lists of files.")
    add_index_option(p, default=None)
    p.add_argument("--exercise", action="append",
                   help="exercise code; with --index, only these (repeatable)")
    p.add_argument("--correct", nargs="+", type=Path, default=[], metavar="FILE",
                   help="correct (expert) recordings of --exercise")
    p.add_argument("--error", nargs=3, action="append", default=[],
                   metavar=("FILE", "ERROR", "BODY_PART"),
                   help="an erroneous recording, e.g. --error f.txt E1 left_arm (repeatable)")
    p.add_argument("--components", type=_components, default=None,
                   help='GMM components, or "bic" to let the data choose them by BIC '
                        "(default: the model's default)")
    add_models_dir_option(p, "where <EXERCISE>.npz is written")
    p.add_argument("--out", type=Path, help="output file (one exercise only)")
    p.set_defaults(run=_learn)

    p = commands.add_parser("assess", help="assess recordings against an exercise model",
                            description="Score each recording globally, per body part and "
                                        "per temporal segment, and name its error with the "
                                        "advice, in the chosen language.")
    p.add_argument("model", type=Path, help="model file (models/<EXERCISE>.npz)")
    p.add_argument("files", nargs="+", type=Path, metavar="FILE", help="recordings")
    p.add_argument("--json", action="store_true", help="one JSON object per line")
    add_language_option(p, what="language of the report and the advice")
    p.set_defaults(run=_assess)

    p = commands.add_parser("evaluate", help="Table I of the paper on an indexed data set",
                            description="For each exercise of the index: leave-one-out "
                                        "scores of the correct recordings against the scores "
                                        "of the erroneous ones (detection AUC), and whether "
                                        "the faulty body part scores lowest (the paper's "
                                        "Table I, docs/table1.md).")
    add_index_option(p)
    p.add_argument("--exercise", action="append", help="only these exercises (repeatable)")
    p.add_argument("--out", type=Path, default=Path("table1.md"),
                   help="Markdown table; a .csv is written beside it (default: %(default)s)")
    p.add_argument("--positions-only", action="store_true",
                   help="score on the joint positions only (orientations derived, as from a "
                        "camera)")
    p.set_defaults(run=_evaluate)

    p = commands.add_parser(
        "cross-subject", help="leave-one-subject-out: how a model judges people it never saw",
        description="For each person of an index with a subject column, learn from the "
                    "others' correct executions and score that person's correct and erroneous "
                    "ones; print per movement the detection AUC and the median scores.")
    p.add_argument("--index", type=Path, required=True,
                   help="index CSV with file, exercise, subject, label columns "
                        "(e.g. ../shared/data/uiprmd/index.csv)")
    p.add_argument("--exercise", action="append", help="only these movements (repeatable)")
    p.add_argument("--json", action="store_true", help="one JSON object per movement")
    p.add_argument("--one-person", action="store_true",
                   help="instead: learn from each person alone and print how much lower "
                        "the others' correct executions score (the one-person allowance), "
                        "and how such models, with the allowance, judge the others")
    p.add_argument("--allowance", type=float, metavar="SPREADS",
                   help="with --one-person: judge the others with this allowance instead of "
                        "the model's (ONE_PERSON_ALLOWANCE)")
    p.set_defaults(run=_cross_subject)


# -- inputs -------------------------------------------------------------------------------


def _training_sets(args: argparse.Namespace) -> dict[str, dict]:
    """{exercise: {"correct": [paths], "errors": [(path, error, part)]}} from the arguments."""
    sets: dict[str, dict] = defaultdict(lambda: {"correct": [], "errors": [], "subjects": []})
    if args.index:
        for row in read_index(args.index):
            if args.exercise and row["exercise"] not in args.exercise:
                continue
            if row["label"] == "correct":
                sets[row["exercise"]]["correct"].append(row["file"])
                sets[row["exercise"]]["subjects"].append(row.get("subject") or "")
            elif row.get("error"):  # an error without its class cannot train the classifier
                sets[row["exercise"]]["errors"].append((row["file"], row["error"],
                                                        row["body_part"]))
    if args.correct or args.error:
        if not args.exercise or len(args.exercise) != 1:
            raise InputError(None, "--correct/--error need exactly one --exercise")
        sets[args.exercise[0]]["correct"] += args.correct
        sets[args.exercise[0]]["subjects"] += [""] * len(args.correct)
        sets[args.exercise[0]]["errors"] += [(Path(f), e, p) for f, e, p in args.error]
    if not sets:
        raise InputError(None, "nothing to learn: give --index or --exercise with --correct")
    return dict(sets)


# -- commands ------------------------------------------------------------------------------


def _learn(args: argparse.Namespace) -> int:
    with Progress("learn") as progress:
        return _learn_with(args, progress)


def _learn_with(args: argparse.Namespace, progress: Progress) -> int:
    from poppy_coach.analysis.model import DEFAULT_COMPONENTS, ExerciseModel
    from poppy_coach.analysis.rest_posture import ARM_JOINTS, ARM_PARTS
    from poppy_coach.analysis.scoring import LEVELS
    from poppy_coach.recordings import read_recording

    def read(path: Path):
        progress.step(f"reading {Path(path).name}")
        return read_recording(path)

    sets = _training_sets(args)
    if args.out and len(sets) > 1:
        raise InputError(None, "--out needs a single exercise (use --models-dir)")
    progress.total = sum(len(f["correct"]) + len(f["errors"]) + 1 for f in sets.values())
    for exercise, files in sorted(sets.items()):
        correct = [read(p) for p in files["correct"]]
        errors = [(read(p), e, part) for p, e, part in files["errors"]]
        if len(correct) < 2:
            raise InputError(None, f"{exercise}: at least two correct recordings are needed "
                                   f"(got {len(correct)})")
        progress.step(f"learning {exercise}")
        started = time.perf_counter()
        components = {None: DEFAULT_COMPONENTS, "bic": None}.get(args.components,
                                                                 args.components)
        subjects = files["subjects"] if all(files["subjects"]) else None
        model = ExerciseModel.fit(exercise, correct, errors, n_components=components,
                                  subjects=subjects)
        seconds = time.perf_counter() - started
        out = args.out or args.models_dir / f"{exercise}.npz"
        model.save(out)
        cal = model.calibration
        progress.clear()
        print(f"{exercise}: {len(correct)} correct, {len(errors)} erroneous recordings, "
              f"learned in {seconds:.1f} s -> {out}")
        print(f"  GMM: {model.gmm.n_components_} components over (t, pose), "
              f"ideal movement of {len(model.ideal_times)} steps; segments: "
              + ", ".join(f"{s} {len(v)}" for s, v in model.segments.items()))
        still = [part.replace("_", " ") for part, joints in zip(ARM_PARTS, ARM_JOINTS)
                 if set(joints) <= set(model.rest_joints)]
        if still:
            one = len(still) == 1
            print(f"  {' and '.join(still)} still in this exercise: taken from "
                  f"{'its' if one else 'their'} rest posture, so how "
                  f"{'it hangs' if one else 'they hang'} is not scored, "
                  f"{'its' if one else 'their'} moving is")
        if model.meta["calibration"] != "leave one subject out":
            print(f"  warning: all {len(correct)} demonstrations are of one person (give the "
                  f"index a subject column if they are not): the calibration says how that "
                  f"person scores; another person is granted "
                  f"{model.meta['allowance_spreads']:g} spreads (docs/analysis.md)")
        print(f"  calibration: {model.meta['calibration']}; mean log-likelihood per "
              f"alignment pair, in-sample -> held out, per demo:")
        for path, train, loo in zip(files["correct"], cal.train_scores, cal.loo_scores):
            print(f"    {Path(path).name}: " + "; ".join(
                f"{lv} {t:.1f} -> {h:.1f}" for lv, t, h in zip(LEVELS, train, loo)))
        print(f"  calibration pairs: {len(cal.loo_pairs)} held-out expert (frame, step) pairs; "
              f"100 % from their median, 10 % at their 5th percentile; no error advice "
              f"from {cal.pass_score:.0f} % (the worst held-out demo)")
        if model.classifier is not None:
            clf = model.classifier
            print(f"  classifier: {', '.join(clf.classes_)}; leave-one-out accuracy "
                  f"{clf.loo_accuracy_:.0%}; confidence temperature {clf.temperature_:.2f}")
        else:
            print("  classifier: none (no erroneous recordings given)")
    return 0


def _assess(args: argparse.Namespace) -> int:
    from poppy_coach.analysis.advice import default_advice
    from poppy_coach.analysis.assessment import assess
    from poppy_coach.phrases import PhraseBook
    from poppy_coach.recordings import read_recording

    model = load_model(args.model)
    advice = default_advice()
    book = PhraseBook.load(args.language)
    for path in args.files:
        result = assess(model, read_recording(path), args.language, advice).to_json()
        result["file"] = str(path)
        if args.json:
            print(json.dumps(result, ensure_ascii=False), flush=True)
        else:
            print(_report(result, book), flush=True)
    return 0


def _report(r: dict, book) -> str:
    """The text of one assessment (``Assessment.to_json``), in the phrase book's language."""
    parts = ", ".join(book.text("assess_part_score", part=book.text(f"part_{p}"), score=v)
                      for p, v in r["body_parts"].items())
    lines = [book.text("assess_result", file=r["file"], exercise=r["exercise"],
                       score=r["global"], parts=parts),
             "  " + book.text("assess_start", start=r["start"], frames=r["frames"])]
    for strategy in ("transitions", "transitions_and_holds"):
        segments = []
        for s in (s for s in r["segments"] if s["strategy"] == strategy):
            kind = book.text(f"segment_{s['kind']}")
            segments.append(book.text("assess_segment", start=s["start"], end=s["end"],
                                      kind=kind, score=s["score"]) if s["end"] > s["start"]
                            else book.text("assess_segment_not_reached", kind=kind,
                                           score=s["score"]))
        lines.append("  " + book.text("assess_strategy", strategy=book.text(
            f"strategy_{strategy}"), segments="  ".join(segments)))
    e = r["error"]
    if not r["recognised"]:
        lines.append("  " + book.text("assess_not_this_exercise", exercise=r["exercise"],
                                      agreement=r["motion_agreement"]))
    elif e is None:
        lines.append("  " + book.text("assess_no_error"))
    elif e["body_part"] is None:
        lines.append("  " + book.text("assess_error_unsure", confidence=e["confidence"]))
    else:
        lines.append("  " + book.text("assess_error", label=e["label"],
                                      part=book.text(f"on_part_{e['body_part']}"),
                                      confidence=e["confidence"],
                                      advice=e["advice"] or book.text("assess_no_advice")))
    return "\n".join(lines)


def _evaluate(args: argparse.Namespace) -> int:
    with Progress("evaluate") as progress:
        return _evaluate_with(args, progress)


def _evaluate_with(args: argparse.Namespace, progress: Progress) -> int:
    from poppy_coach.analysis.evaluation import evaluate_exercise, labelled, to_csv, to_markdown
    from poppy_coach.fileio import atomic_write_text

    rows = index_rows(args.index, args.exercise)
    progress.total = len(rows) + len({r["exercise"] for r in rows})
    results = []
    for exercise, items in sorted(read_rows(rows, progress).items()):
        correct, errors = labelled(items)
        if len(correct) < 3:
            raise InputError(args.index, f"{exercise}: leave-one-out evaluation needs at "
                                         f"least three correct recordings")
        progress.step(f"evaluating {exercise} (leave-one-out)")
        results.append(evaluate_exercise(exercise, correct, errors, args.positions_only))
    progress.clear()
    table = to_markdown(results)
    atomic_write_text(args.out, table + "\n")
    atomic_write_text(args.out.with_suffix(".csv"), to_csv(results))
    print(table)
    print(f"written: {args.out}, {args.out.with_suffix('.csv')}")
    return 0


def _cross_subject(args: argparse.Namespace) -> int:
    import numpy as np

    from poppy_coach.analysis.cross_subject import (executions_of, leave_one_subject_out,
                                                    one_person_study)
    from poppy_coach.analysis.features import BODY_PART_NAMES

    if args.allowance is not None and not args.one_person:
        raise InputError(None, "--allowance applies to --one-person models")
    rows = index_rows(args.index, args.exercise)
    if "subject" not in rows[0]:
        raise InputError(args.index, "no subject column: cross-subject needs to know who "
                                     "performed each recording", where="row 1")
    summary, shifts, judgements = [], [], []
    for exercise, items in sorted(read_rows(rows).items()):
        executions = executions_of(items)
        if args.one_person:
            study = one_person_study(exercise, executions, args.allowance)
            found, judged = study.shifts, study.judged
            shifts += found
            print(f"{exercise}: learned from one person, the others' correct executions score "
                  + ", ".join(f"{s.spreads:.1f} ({s.subject})" for s in found)
                  + " spreads lower than the person's own held-out repetitions; their median "
                  "global score is the person's own with an allowance of "
                  + ", ".join(f"{s.matching_spreads:.1f}" for s in found) + " spreads",
                  flush=True)
            judgements.append(judged)
            print(f"{exercise}: one-person models (with the allowance, as learn) judging the "
                  f"others: detection AUC {judged.auc:.2f}; median score of their correct "
                  f"executions {judged.median_correct:.1f} %, erroneous "
                  f"{judged.median_error:.1f} %", flush=True)
            continue
        started = time.perf_counter()
        try:
            result = leave_one_subject_out(exercise, executions)
        except ValueError as e:
            raise InputError(args.index, str(e)) from None
        seconds = time.perf_counter() - started
        summary.append(result)
        if args.json:
            print(json.dumps({
                "exercise": exercise, "subjects": result.subjects, "auc": round(result.auc, 4),
                "median_correct": round(result.median_correct, 2),
                "median_error": round(result.median_error, 2),
                "per_subject_auc": {s: round(result.subject_auc(s), 4)
                                    for s in result.subjects},
                "part_auc": {p: round(result.part_auc(p), 4) for p in BODY_PART_NAMES},
                "scores": [{"file": s.name, "subject": s.subject, "correct": s.correct,
                            "global": round(s.global_score, 2),
                            "body_parts": {p: round(v, 2) for p, v in s.body_parts.items()},
                            "coverage": round(s.coverage, 3)} for s in result.scores]}),
                flush=True)
            continue
        per_subject = ", ".join(f"{s} {result.subject_auc(s):.2f}" for s in result.subjects)
        per_part = ", ".join(f"{p} {result.part_auc(p):.2f}" for p in BODY_PART_NAMES)
        print(f"{exercise}: {len(result.subjects)} subjects, {len(result.scores)} executions "
              f"({seconds:.0f} s): detection AUC {result.auc:.2f}; median score of unseen "
              f"people's correct executions {result.median_correct:.1f} %, erroneous "
              f"{result.median_error:.1f} %; AUC within each held-out person: {per_subject}; "
              f"each body part's score alone: {per_part}", flush=True)
    if shifts:
        print(f"median over {len(shifts)} one-person models: "
              f"{np.median([s.spreads for s in shifts]):.2f} spreads (matching the median "
              f"scores: {np.median([s.matching_spreads for s in shifts]):.2f}); judging the "
              f"others: mean detection AUC {np.mean([r.auc for r in judgements]):.2f}, "
              f"median correct score {np.mean([r.median_correct for r in judgements]):.1f} %")
        print("median shift of each body part: " + ", ".join(
            f"{p} {np.median([s.part_spreads[p] for s in shifts]):.2f}"
            for p in shifts[0].part_spreads) + " spreads")
    if not args.json and len(summary) > 1:
        print(f"mean over {len(summary)} movements: detection AUC "
              f"{np.mean([r.auc for r in summary]):.2f}; median correct score "
              f"{np.mean([r.median_correct for r in summary]):.1f} %")
    return 0
