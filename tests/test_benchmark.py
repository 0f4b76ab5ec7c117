"""The benchmark package: its one statistics helper, the learn-scaling demos, and the
commands' output (figures are printed, never asserted: only their presence and form)."""

import json
import re

import numpy as np
import pytest

from conftest import KERAAL_COPIES, UIPRMD
from poppy_coach.benchmark.analysis import learn_scaling, scaling_demos
from poppy_coach.benchmark.stats import Spread, rss_mb
from poppy_coach.cli import main


def test_spread_is_median_p99_max_by_linear_interpolation():
    s = Spread.of(np.arange(1, 101), scale=1e3)  # 1..100 s -> ms
    # p99 of 100 sorted values: at rank 0.99 * 99 = 98.01, between 99 and 100.
    assert (s.n, s.median, s.p99, s.max) == (100, 50500.0, pytest.approx(99010.0), 100000.0)
    assert s.text("ms", 0) == "median 50500 ms, p99 99010 ms, max 100000 ms"
    assert s.to_json() == {"n": 100, "median": 50500.0, "p99": s.p99, "max": 100000.0}
    with pytest.raises(ValueError, match="no values"):
        Spread.of([])


def test_rss_of_this_process_and_of_a_missing_one():
    assert rss_mb() > 10
    with pytest.raises(OSError):
        rss_mb(2**22 + 7)  # above Linux's largest pid


@pytest.mark.needs_data
def test_scaling_demos_take_each_subject_in_turn():
    demos = scaling_demos(UIPRMD, "m07")
    assert len(demos) == 50 and all(p.name.endswith("_correct.txt.gz") for p, _ in demos)
    subjects = [s for _, s in demos]
    assert all(p.name.startswith(s + "_") for p, s in demos)  # s01_e01_correct.txt.gz
    assert len(set(subjects[:5])) == 5  # the first five are five people
    assert sorted(subjects) == sorted(subjects[:5] * 10)


def test_learn_scaling_without_the_data_says_so(tmp_path):
    report = learn_scaling((5,), data=tmp_path)
    assert report.skipped and str(tmp_path) in report.skipped
    assert report.lines() == [f"learn scaling: skipped ({report.skipped})"]
    assert report.to_json() == {"skipped": report.skipped}


@pytest.mark.slow
def test_benchmark_command_prints_learn_and_assess_figures_as_json(tmp_path, capsys):
    index = tmp_path / "index.csv"
    rows = ["file,exercise,label,error,body_part"]  # the least a model learns from
    rows += [f"{KERAAL_COPIES}/G3-CTK-C-{i}.txt.gz,CTK,correct,," for i in range(2)]
    index.write_text("\n".join(rows) + "\n")
    assert main(["benchmark", "--index", str(index), "--repeat", "1", "--demos", "",
                 "--json"]) == 0
    figures = json.loads(capsys.readouterr().out)
    learn = figures["learn_assess"]
    assert (learn["correct"], learn["errors"]) == (2, 0)
    assert learn["first_fit_s"] > 0 and learn["second_fit_s"] > 0
    assert 0 < learn["first_fit_cpu_s"] and 0 < learn["second_fit_cpu_s"]
    assert learn["read_assess_ms"]["n"] == 2  # one pass over the 2 recordings
    assert learn["read_assess_ms"]["median"] >= learn["assess_ms"]["median"]
    assert "learn_scaling" not in figures


@pytest.mark.slow
def test_link_benchmark_runs_the_loopback_harness(capsys):
    assert main(["link-benchmark", "--recording", str(KERAAL_COPIES / "G3-CTK-C-0.txt.gz"),
                 "--seconds", "1"]) == 0
    out = capsys.readouterr().out
    received = int(re.search(r"frames: (\d+) received at 30 fps", out).group(1))
    assert received >= 30  # one second at 30 fps, then the host is stopped
    assert re.search(r"latency publish -> on_frame: median [\d.]+ ms, p99 [\d.]+ ms", out)


def test_end_to_end_report_parts_the_frames_with_events_from_the_others():
    from poppy_coach.benchmark.live import EndToEndReport
    from poppy_coach.benchmark.loopback import LoopbackRun
    from poppy_coach.link.receiver import ReceiverStats

    latencies = np.array([0.001] * 98 + [0.010, 0.020])
    run = LoopbackRun(30.0, latencies, latencies > 0.005, ReceiverStats(received=100),
                      100.0, 120.0)
    report = EndToEndReport(run, repetitions=2, rss_before_mb=100.0)
    figures = report.to_json()
    assert figures["event_latency_ms"]["n"] == 2 and figures["event_latency_ms"]["max"] == 20.0
    assert figures["no_event_latency_ms"] == {"n": 98, "median": 1.0, "p99": 1.0, "max": 1.0}
    assert "2 frames with events: median 15.00 ms" in "\n".join(report.lines())
