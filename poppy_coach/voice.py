"""The robot's voice: offline speech with espeak-ng, one sentence at a time (docs/voice-button.md).

``say`` only queues the sentence and returns at once: one worker thread runs espeak-ng for
each sentence in turn, so speech never overlaps and never blocks motion or assessment. With
``wav_dir`` every sentence is written to a numbered WAV file instead of the audio device (tests,
the demo). When espeak-ng is missing, or the engine is "none", the voice is mute: sentences are
logged, and ``mute`` / ``mute_reason`` let the service say so at start-up.
"""

from __future__ import annotations

import collections
import itertools
import logging
import queue
import re
import shutil
import subprocess
import threading
import time
import unicodedata
import wave
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from poppy_coach.phrases import PhraseBook

if TYPE_CHECKING:
    from poppy_coach.config import Config

log = logging.getLogger(__name__)

DEFAULT_VOICES = {"en": "en-gb", "fr": "fr-fr"}
DEFAULT_RATE = 135  # words per minute: slow and clear for elderly listeners
HISTORY = 500
_STOP = object()


@dataclass
class Utterance:
    """A sentence the voice has finished with: spoken, written to ``wav``, or only logged."""
    text: str
    started: float  # time.monotonic()
    ended: float
    wav: Path | None = None
    spoken: bool = False  # espeak-ng ran and succeeded


class Voice:
    """Queued, non-overlapping speech in one language.

    ``language`` chooses the phrase book and the default espeak-ng voice; ``voice`` overrides
    the latter (any name of ``espeak-ng --voices``).
    """

    def __init__(self, language: str = "en", *, voice: str | None = None,
                 rate: int = DEFAULT_RATE, volume: int = 100, wav_dir: str | Path | None = None,
                 engine: str = "espeak-ng", phrases: PhraseBook | None = None,
                 executable: str = "espeak-ng"):
        self.phrases = phrases if phrases is not None else PhraseBook.load(language)
        self.language = self.phrases.language
        self.voice = voice or DEFAULT_VOICES[self.language]
        self.rate = int(rate)
        self.volume = int(volume)
        self.wav_dir = Path(wav_dir) if wav_dir else None
        self._executable = shutil.which(executable) if engine != "none" else None
        if engine == "none":
            self.mute_reason: str | None = "the voice engine is configured as none"
        elif self._executable is None:
            self.mute_reason = f"{executable} was not found on PATH"
        else:
            self.mute_reason = self._check_voice()
        if self.mute_reason:  # a warning unless mute was asked for
            log.log(logging.INFO if engine == "none" else logging.WARNING,
                    "voice is mute (%s): sentences are only logged", self.mute_reason)
        if self.wav_dir:
            self.wav_dir.mkdir(parents=True, exist_ok=True)
        # The last sentences (tests, the demo's transcript); bounded for a service that runs
        # for months.
        self.history: collections.deque[Utterance] = collections.deque(maxlen=HISTORY)
        self._variants: dict[str, itertools.cycle] = {}
        self._queue: queue.Queue = queue.Queue()
        self._idle = threading.Condition()
        self._pending = 0
        self._counter = itertools.count(1)
        self._process: subprocess.Popen | None = None
        self._closed = False
        self._worker = threading.Thread(target=self._run, name="voice", daemon=True)
        self._worker.start()

    def _check_voice(self) -> str | None:
        """Try the voice once (espeak-ng -q: no sound); fall back to the language's default.

        Returns why the voice is mute, or None when a voice works.
        """
        for voice in dict.fromkeys((self.voice, DEFAULT_VOICES[self.language])):
            try:
                done = subprocess.run([self._executable, "-q", "-v", voice, "."],
                                      capture_output=True, timeout=10)
            except (OSError, subprocess.TimeoutExpired) as e:
                return f"espeak-ng does not run: {e}"
            if done.returncode == 0:
                if voice != self.voice:
                    log.warning("espeak-ng voice %r does not work, using %r", self.voice, voice)
                    self.voice = voice
                return None
        return f"espeak-ng has no working voice for {self.language!r}"

    @classmethod
    def from_config(cls, config: Config) -> "Voice":
        v = config.voice
        return cls(config.session.language, voice=v.language or None, rate=v.rate,
                   volume=v.volume, wav_dir=v.wav_dir, engine=v.engine)

    @property
    def mute(self) -> bool:
        return self.mute_reason is not None

    def say(self, text: str) -> None:
        """Queue ``text``; it is spoken after every sentence queued before it."""
        if self._closed:
            raise RuntimeError("the voice is closed")
        text = " ".join(text.split())
        if not text:
            return
        with self._idle:
            self._pending += 1
        self._queue.put(text)

    def say_phrase(self, name: str, /, **fields: object) -> str:
        """Queue the phrase ``name`` (or the next of its variants ``name_1``, ``name_2``...)."""
        text = self.phrases.text(self._variant(name), **fields)
        self.say(text)
        return text

    def busy(self) -> bool:
        """True while a sentence is being spoken or waits in the queue."""
        with self._idle:
            return self._pending > 0

    def wait_idle(self, timeout: float | None = None) -> bool:
        """Wait until every queued sentence is finished; False if ``timeout`` ran out first."""
        with self._idle:
            return self._idle.wait_for(lambda: self._pending == 0, timeout)

    def cancel(self) -> None:
        """Drop the queued sentences and cut the one being spoken (the session stops)."""
        while True:
            try:
                item = self._queue.get_nowait()
            except queue.Empty:
                break
            if item is not _STOP:
                self._done()
        process = self._process
        if process is not None and process.poll() is None:
            process.terminate()

    def close(self, timeout: float = 5.0) -> None:
        """Stop the worker; sentences still queued are dropped. Safe to call twice."""
        if self._closed:
            return
        self._closed = True
        self.cancel()
        self._queue.put(_STOP)
        self._worker.join(timeout)

    def __enter__(self) -> "Voice":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _variant(self, name: str) -> str:
        if name in self.phrases:
            return name
        if name not in self._variants:
            variants = sorted((n for n in self.phrases.names()
                               if re.fullmatch(re.escape(name) + r"_\d+", n)),
                              key=lambda n: int(n.rsplit("_", 1)[1]))
            if not variants:
                return name  # PhraseBook.text names the missing phrase
            self._variants[name] = itertools.cycle(variants)
        return next(self._variants[name])

    def _done(self) -> None:
        with self._idle:
            self._pending -= 1
            self._idle.notify_all()

    def _run(self) -> None:
        while True:
            text = self._queue.get()
            if text is _STOP:
                return
            try:
                self.history.append(self._speak(text))
            except Exception:  # the voice must never take the service down
                log.exception("speech failed: %s", text)
            finally:
                self._done()

    def _speak(self, text: str) -> Utterance:
        started = time.monotonic()
        if self.mute:
            log.info("say (mute): %s", text)
            return Utterance(text, started, time.monotonic())
        log.info("say: %s", text)
        wav = None
        command = [self._executable, "-v", self.voice, "-s", str(self.rate),
                   "-a", str(self.volume)]
        if self.wav_dir:
            wav = self.wav_dir / f"{next(self._counter):04d}-{_slug(text)}.wav"
            command += ["-w", str(wav)]
        # The text goes through stdin: no quoting issue, no text mistaken for an option.
        self._process = subprocess.Popen(command, stdin=subprocess.PIPE,
                                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        _, err = self._process.communicate(text.encode("utf-8"))
        code, self._process = self._process.returncode, None
        # espeak-ng exits 0 even when the audio device is missing; its stderr tells.
        problem = err.decode("utf-8", "replace").strip().splitlines()
        if code != 0 or (problem and problem[-1].startswith("error")):
            log.warning("espeak-ng failed (exit %s): %s", code, problem[-1] if problem else "")
            return Utterance(text, started, time.monotonic(), wav)
        return Utterance(text, started, time.monotonic(), wav, spoken=True)


def wav_duration(path: str | Path) -> float:
    """Length of a WAV file in seconds."""
    with wave.open(str(path), "rb") as w:
        return w.getnframes() / w.getframerate()


def _slug(text: str) -> str:
    ascii_text = unicodedata.normalize("NFKD", text).encode("ascii", "ignore").decode()
    return re.sub(r"[^a-z0-9]+", "-", ascii_text.lower()[:32]).strip("-") or "sentence"
