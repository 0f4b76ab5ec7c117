"""The voice: espeak-ng into WAV files, one sentence at a time, and the mute fallback."""

import array
import shutil
import time
import wave

import pytest

from poppy_coach.errors import InputError
from poppy_coach.phrases import PhraseBook
from poppy_coach.voice import Voice, wav_duration

needs_espeak = pytest.mark.skipif(shutil.which("espeak-ng") is None,
                                  reason="espeak-ng is not installed (apt install espeak-ng)")


def rms(path):
    with wave.open(str(path), "rb") as w:
        assert w.getsampwidth() == 2
        samples = array.array("h", w.readframes(w.getnframes()))
    return (sum(s * s for s in samples) / len(samples)) ** 0.5


@needs_espeak
@pytest.mark.parametrize("language", ["en", "fr"])
def test_speech_into_wav_has_the_length_of_speech(tmp_path, language):
    with Voice(language, wav_dir=tmp_path) as voice:
        text = voice.say_phrase("session_summary", count=9, score=74, minutes=12)
        assert voice.wait_idle(30)
        (utterance,) = voice.history
    assert utterance.spoken and utterance.text == text
    assert utterance.wav.exists() and utterance.wav.parent == tmp_path
    words = len(text.split())
    # At the configured rate the sentence lasts about words / rate minutes; pauses and
    # numbers read out in full make it longer, so only the order of magnitude is checked.
    expected = words / voice.rate * 60
    assert 0.5 * expected < wav_duration(utterance.wav) < 2.5 * expected
    assert rms(utterance.wav) > 200  # not silence


@needs_espeak
def test_slower_rate_speaks_longer(tmp_path):
    durations = []
    for rate in (130, 260):
        with Voice("en", wav_dir=tmp_path / str(rate), rate=rate) as voice:
            voice.say_phrase("session_start", count=3)
            assert voice.wait_idle(30)
            durations.append(wav_duration(voice.history[0].wav))
    assert durations[0] > 1.5 * durations[1]


@needs_espeak
def test_say_returns_at_once_and_sentences_never_overlap(tmp_path):
    with Voice("fr", wav_dir=tmp_path) as voice:
        start = time.monotonic()
        for n in range(4):
            voice.say_phrase("praise")
        queued_in = time.monotonic() - start
        assert voice.busy()
        assert voice.wait_idle(30)
        assert not voice.busy()
        history = list(voice.history)
    assert queued_in < min(u.ended - u.started for u in history) * 4  # say() did not speak
    assert [u.wav.name[:4] for u in history] == ["0001", "0002", "0003", "0004"]
    for before, after in zip(history, history[1:]):
        assert before.ended <= after.started
    # variants are taken in turn, then start again
    book = PhraseBook.load("fr")
    assert [u.text for u in history] == [book.text(f"praise_{i}") for i in (1, 2, 3, 4)]


def test_mute_when_espeak_missing(tmp_path, monkeypatch, caplog):
    monkeypatch.setenv("PATH", str(tmp_path))  # no espeak-ng here
    caplog.set_level("INFO", logger="poppy_coach.voice")
    with Voice("en", wav_dir=tmp_path / "wav") as voice:
        assert voice.mute and "espeak-ng" in voice.mute_reason
        text = voice.say_phrase("your_turn")
        assert voice.wait_idle(5)
        assert not voice.history[0].spoken and voice.history[0].wav is None
    assert any(text in r.getMessage() for r in caplog.records)
    assert not list((tmp_path / "wav").glob("*.wav"))


def test_engine_none_is_mute_and_close_drops_the_queue():
    voice = Voice("fr", engine="none")
    assert voice.mute
    voice.close()
    with pytest.raises(RuntimeError):
        voice.say("plus rien")
    voice.close()  # twice is fine


def test_unknown_phrase_is_a_clear_error():
    with Voice("en", engine="none") as voice:
        with pytest.raises(InputError, match="no_such_phrase"):
            voice.say_phrase("no_such_phrase")


@needs_espeak
def test_cancel_cuts_the_queue(tmp_path):
    with Voice("en", wav_dir=tmp_path) as voice:
        for _ in range(20):
            voice.say_phrase("session_start", count=3)
        voice.cancel()
        assert voice.wait_idle(10)
        assert len(voice.history) < 20


@needs_espeak
def test_unknown_voice_falls_back_to_the_language_default(tmp_path, caplog):
    with Voice("fr", voice="zzz", wav_dir=tmp_path) as voice:
        assert not voice.mute and voice.voice == "fr-fr"
        voice.say("Bonjour.")
        assert voice.wait_idle(30) and voice.history[0].spoken
    assert "zzz" in caplog.text
