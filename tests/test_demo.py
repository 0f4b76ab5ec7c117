"""``poppy-coach demo`` runs a whole session fast and writes its report."""

from __future__ import annotations

import subprocess
import sys

import pytest

from poppy_coach.records import read_session
from poppy_coach.session.demo import DEMO_REPETITIONS, demo_recordings
from poppy_coach.session.models import model_path

pytest.importorskip("zenoh")
pytest.importorskip("gpiozero")
needs_model = pytest.mark.skipif(not model_path("CTK").exists(),
                                 reason=f"no exercise model {model_path('CTK')} "
                                        "(poppy-coach learn)")


def test_demo_recordings_are_real_keraal_repetitions():
    recordings = demo_recordings("CTK")
    assert len(recordings) == len(DEMO_REPETITIONS["CTK"])
    assert all(150 <= len(r.timestamps) <= 220 for r in recordings)  # one repetition each


@needs_model
def test_demo_runs_a_whole_session_and_writes_the_report(tmp_path):
    out = tmp_path / "demo"
    result = subprocess.run(
        [sys.executable, "-m", "poppy_coach.cli", "demo", "--out", str(out), "--speed", "8",
         "--mute"], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr[-3000:]
    report = out / "report" / "report.html"
    assert f"report: {report}" in result.stdout
    assert report.stat().st_size > 1000
    (records,) = (out / "sessions").glob("*.jsonl")
    session = read_session(records)
    assert session.complete and session.of_type("session_end")[0]["reason"] == "completed"
    reps = session.repetitions
    assert len(reps) == len(DEMO_REPETITIONS["CTK"])
    # the patient's recordings: correct first, then left arm and right arm too low
    assert reps[0]["global_score"] > max(reps[1]["global_score"], reps[2]["global_score"])
    assert any(r["feedback"] in ("advice", "replay") for r in reps[1:3])
    assert "Now it is your turn" in result.stdout  # the sentences are printed when mute


@needs_model
def test_demo_speaks_to_wav_files(tmp_path):
    if subprocess.run(["which", "espeak-ng"], capture_output=True).returncode != 0:
        pytest.skip("espeak-ng is not installed")
    from poppy_coach.session.demo import run_demo
    from poppy_coach.voice import wav_duration

    result = run_demo(tmp_path, speed=8.0)
    assert result.end_reason == "completed"
    wavs = sorted(result.speech_dir.glob("*.wav"))
    assert len(wavs) == len(result.said) and all(wav_duration(w) > 0.3 for w in wavs)
    assert result.report.exists()
