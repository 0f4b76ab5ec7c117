"""Commands of the benchmarks (package ``poppy_coach.benchmark``): benchmark (learn, assess,
learn scaling; ``--all`` every figure), live-benchmark, link-benchmark, parts-benchmark,
robot-benchmark. They print figures; nothing here asserts a time."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from poppy_coach.cli.options import (add_index_option, add_robot_options, index_rows, load_model,
                                     positive_float, positive_int, read_csv, read_rows)
from poppy_coach.errors import InputError
from poppy_coach.paths import MODELS_DIR


def _counts(text: str) -> tuple[int, ...]:
    """--demos: comma-separated positive counts ("" for none)."""
    return tuple(positive_int(t) for t in text.split(",") if t.strip())


def register(commands: argparse._SubParsersAction) -> None:
    """Add this area's commands to the parser."""
    p = commands.add_parser(
        "benchmark", help="time learn and assess; --all: every figure of the speed table",
        description="Learn one exercise (first and second fit in this process), assess its "
                    "recordings (read + assess, median/p99), and time learning on 5-50 "
                    "UI-PRMD demonstrations. With --all, also the assess and serve processes, "
                    "the live assessor, zenoh, the voice, the records and the dummy robot.")
    add_index_option(p)
    p.add_argument("--exercise", default="CTK", help="exercise to learn (default: %(default)s)")
    p.add_argument("--repeat", type=positive_int, default=5,
                   help="assess passes over the recordings")
    p.add_argument("--demos", type=_counts, default=(5, 10, 20, 50), metavar="N,N,...",
                   help='learn scaling: numbers of UI-PRMD m07 demos ("" for none; default '
                        '5,10,20,50)')
    p.add_argument("--all", action="store_true", help="every figure (a few minutes)")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object (with --all: every section's figures)")
    p.add_argument("--zenoh-seconds", type=positive_float, default=10.0,
                   help="with --all: length of each zenoh run (default %(default)s s)")
    p.set_defaults(run=_benchmark)

    p = commands.add_parser(
        "live-benchmark", help="per-frame cost of the live assessor; latency over zenoh",
        description="Stream recordings of the model's exercise through the live assessor and "
                    "print the per-frame cost (median, p99, max), frames per second on one core "
                    "and memory; with --zenoh, also the latency from a host process's publish "
                    "to the assessor's events over zenoh on loopback.")
    p.add_argument("--model", type=Path, default=MODELS_DIR / "CTK.npz",
                   help="exercise model (default: %(default)s)")
    add_index_option(p, "index CSV whose recordings of the model's exercise are streamed")
    p.add_argument("--passes", type=positive_int, default=3, help="passes over the recordings")
    p.add_argument("--pin", action="store_true", help="pin the process to one CPU")
    p.add_argument("--zenoh", action="store_true", help="also measure end to end over zenoh")
    p.add_argument("--rate", type=positive_float, default=30.0, help="zenoh replay rate, frames/s")
    p.add_argument("--seconds", type=positive_float, default=20.0, help="zenoh run length")
    p.set_defaults(run=_live_benchmark)

    p = commands.add_parser(
        "link-benchmark", help="measure publish -> receive latency over zenoh on loopback",
        description="Run a host process replaying a recording and a receiver in this "
                    "process over tcp/127.0.0.1; print latency from the host's publish to "
                    "the receiver's on_frame (median, p99), drops, codec cost and the "
                    "receiver's memory.")
    p.add_argument("--recording", metavar="FILE",
                   help="recording to replay (default: a KERAAL recording of the shared data)")
    p.add_argument("--rate", type=positive_float, default=30.0, help="frames per second (30)")
    p.add_argument("--seconds", type=positive_float, default=20.0, help="how long (20 s)")
    p.add_argument("--secure", action="store_true",
                   help="over the installed link: tls/, mutual TLS, passwords and the "
                        "robot's access control (fresh credentials in a temporary directory)")
    p.set_defaults(run=_link_benchmark)

    p = commands.add_parser(
        "parts-benchmark", help="measure the voice queue, espeak-ng and durable record appends",
        description="Print median and p99 of say() (queueing), espeak-ng synthesis into WAV "
                    "and fsynced record appends in DIR's file system.")
    p.add_argument("--dir", default=".", help="where to write the scratch records "
                                              "(default: here)")
    p.add_argument("--sentences", type=positive_int, default=100)
    p.add_argument("--appends", type=positive_int, default=300)
    p.set_defaults(run=_parts_benchmark)

    p = commands.add_parser("robot-benchmark",
                            help="replay fidelity: present positions against a played move")
    p.add_argument("name", nargs="?", default="etirementLatGT", help="a move (default %(default)s)")
    p.add_argument("--speed", type=positive_float, default=1.0, help="speed factor (default 1)")
    p.add_argument("--rate", type=positive_float, default=50.0,
                   help="goal updates per second (default 50)")
    add_robot_options(p)
    p.set_defaults(run=_robot_benchmark)


def _print(lines: list[str], indent: str = "") -> None:
    for line in lines:
        print(indent + line)
    sys.stdout.flush()


def _benchmark(args: argparse.Namespace) -> int:
    if args.all:
        from poppy_coach.benchmark.suite import Options, run_all

        def progress(name: str, report, seconds: float) -> None:
            if not args.json:
                print(f"{name} ({seconds:.0f} s):")
                _print(report.lines(), "  ")

        options = Options(args.index, args.exercise, args.repeat, args.demos,
                          zenoh_seconds=args.zenoh_seconds)
        figures = run_all(options, progress)
        if args.json:
            print(json.dumps(figures, indent=1))
        return 0 if not any("error" in v for v in figures.values()) else 1

    from poppy_coach.benchmark.analysis import learn_and_assess, learn_scaling

    items = read_rows(index_rows(args.index, [args.exercise]))[args.exercise]
    learn = learn_and_assess(items, args.exercise, args.repeat)
    reports = {"learn_assess": learn}
    if not args.json:
        _print(learn.lines())
    if args.demos:
        scaling = learn_scaling(args.demos)
        reports["learn_scaling"] = scaling
        if not args.json:
            _print(scaling.lines())
    if args.json:
        print(json.dumps({k: v.to_json() for k, v in reports.items()}, indent=1))
    return 0


def _live_benchmark(args: argparse.Namespace) -> int:
    from poppy_coach.benchmark.live import end_to_end, frame_cost
    from poppy_coach.recordings import read_recording

    model = load_model(args.model)
    rows = [r for r in read_csv(args.index, ("file", "exercise"))
            if r["exercise"] == model.exercise]
    if not rows:
        raise InputError(args.index, f"no recording of exercise {model.exercise!r}")
    paths = [args.index.parent / r["file"] for r in rows]
    recordings = [read_recording(p) for p in paths]
    print(f"live assessor, model {args.model} ({model.exercise}), {len(recordings)} recordings "
          f"x {args.passes} passes, 2 s of rest between")
    _print(frame_cost(model, recordings, args.passes, pin=args.pin).lines(), "  ")
    if args.zenoh:
        _print(end_to_end(model, paths[0], args.rate, args.seconds).lines(), "  ")
    return 0


def _link_benchmark(args: argparse.Namespace) -> int:
    from poppy_coach.benchmark.link import run_benchmark

    _print(run_benchmark(args.recording, rate=args.rate, seconds=args.seconds,
                         secure=args.secure).lines())
    return 0


def _parts_benchmark(args: argparse.Namespace) -> int:
    from poppy_coach.benchmark.parts import PartsReport, benchmark_records, benchmark_voice

    report = PartsReport(benchmark_voice(args.sentences),
                         benchmark_records(args.dir, args.appends))
    _print(report.lines())
    return 0


def _robot_benchmark(args: argparse.Namespace) -> int:
    from poppy_coach.benchmark.robot import FidelityReport, replay_fidelity
    from poppy_coach.cli.robot import with_robot
    from poppy_coach.robot import load_move

    move = load_move(args.name, args.motions_dir)

    def measure(robot) -> int:
        figures = replay_fidelity(robot, move, args.speed)
        _print(FidelityReport(args.name, args.speed, args.rate,
                              args.simulator or "real robot", figures).lines())
        return 0

    return with_robot(args, measure, rate=args.rate)
