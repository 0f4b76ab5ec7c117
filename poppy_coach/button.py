"""The session button, and the two other ways to press it: a zenoh key and the keyboard.

One physical push button (gpiozero) drives the service; presses are told apart by how long
they are held (docs/voice-button.md):

- short (released before ``long_press`` s): start a session, or stop the running one;
- long (released between ``long_press`` and ``very_long_press`` s): teach mode;
- very long (held ``very_long_press`` s): stop everything. It fires while the button is still
  held, so that stopping never waits for the release; the release that follows is ignored.

``RemoteControl`` (a zenoh key, e.g. a tablet) and ``KeyboardControl`` (a terminal) feed the
same ``PressHandlers``, so the session sees one kind of event whatever its origin.
"""

from __future__ import annotations

import enum
import logging
import os
import select
import sys
import threading
import time
import warnings
from typing import IO, TYPE_CHECKING, Any, Callable

from poppy_coach.link.keys import control_key

__all__ = ["KeyboardControl", "PressHandlers", "PressKind", "RemoteControl", "SessionButton",
           "classify_press", "control_key"]

if TYPE_CHECKING:
    from poppy_coach.config import ButtonConfig

log = logging.getLogger(__name__)


class PressKind(str, enum.Enum):
    SHORT = "short"
    LONG = "long"
    VERY_LONG = "very_long"


# What a remote or a keyboard sends, as the press it stands for.
# "discard": the short press that discards the last expert demonstration (teach mode).
NAMED_REMOTE_COMMANDS = {"start": PressKind.SHORT, "teach": PressKind.LONG,
                         "stop": PressKind.VERY_LONG, "discard": PressKind.SHORT}
REMOTE_COMMANDS = {**NAMED_REMOTE_COMMANDS, **{kind.value: kind for kind in PressKind}}
KEYBOARD_COMMANDS = {"": PressKind.SHORT, "t": PressKind.LONG, "l": PressKind.LONG,
                     "s": PressKind.VERY_LONG, "q": PressKind.VERY_LONG}


class PressHandlers:
    """Calls ``on_press(kind)`` and the callback of that kind; a failing callback is logged."""

    def __init__(self, on_press: Callable[[PressKind], Any] | None = None, *,
                 on_short: Callable[[], Any] | None = None,
                 on_long: Callable[[], Any] | None = None,
                 on_very_long: Callable[[], Any] | None = None,
                 on_remote: Callable[[str], Any] | None = None):
        self.on_press = on_press
        self.on_short = on_short
        self.on_long = on_long
        self.on_very_long = on_very_long
        # A remote "start" must not stop a running session as a short press would: with
        # ``on_remote`` the NAMED_REMOTE_COMMANDS reach it as sent.
        self.on_remote = on_remote

    def remote(self, command: str) -> None:
        """A command from a remote control: "start", "teach", "stop", or a press kind."""
        if self.on_remote is not None and command in NAMED_REMOTE_COMMANDS:
            log.info("remote command %s", command)
            try:
                self.on_remote(command)
            except Exception:
                log.exception("remote command callback failed")
        else:
            self(REMOTE_COMMANDS[command], source="remote")

    def __call__(self, kind: PressKind, source: str = "button") -> None:
        log.info("%s press (%s)", kind.value, source)
        specific = {PressKind.SHORT: self.on_short, PressKind.LONG: self.on_long,
                    PressKind.VERY_LONG: self.on_very_long}[kind]
        calls = [lambda: self.on_press(kind)] if self.on_press else []
        calls += [specific] if specific else []
        for call in calls:
            try:
                call()
            except Exception:  # a press must never kill the button's or zenoh's thread
                log.exception("%s press callback failed", kind.value)


def classify_press(held: float, long_press: float, very_long_press: float) -> PressKind:
    """The kind of a press held ``held`` seconds."""
    if held >= very_long_press:
        return PressKind.VERY_LONG
    if held >= long_press:
        return PressKind.LONG
    return PressKind.SHORT


class SessionButton:
    """A push button on GPIO ``pin`` reporting short, long and very long presses.

    ``pin_factory`` is a gpiozero pin factory (``MockFactory()`` in tests); None takes
    gpiozero's default, which ``GPIOZERO_PIN_FACTORY`` selects (lgpio, rpigpio, mock...).
    """

    def __init__(self, pin: int = 17, *, long_press: float = 2.0, very_long_press: float = 5.0,
                 pull_up: bool = True, bounce_time: float | None = 0.05,
                 pin_factory: Any = None, handlers: PressHandlers | None = None,
                 **callbacks: Callable):
        if not 0 < long_press < very_long_press:
            raise ValueError("need 0 < long_press < very_long_press")
        from gpiozero import Button  # imported here: the core installs without gpiozero
        from gpiozero.exc import PinFactoryFallback

        self.long_press = long_press
        self.very_long_press = very_long_press
        self.handlers = handlers if handlers is not None else PressHandlers(**callbacks)
        self._pressed_at: float | None = None
        self._consumed = False  # the very long press already fired for this hold
        self._lock = threading.Lock()
        with warnings.catch_warnings(record=True) as fallbacks:
            # gpiozero warns for each default pin factory it cannot load (four off a Pi)
            # before it finds one or fails: the outcome is what matters (the service logs
            # a missing button), the attempts are for debugging.
            warnings.simplefilter("always", PinFactoryFallback)
            try:
                self._button = Button(pin, pull_up=pull_up, bounce_time=bounce_time,
                                      hold_time=very_long_press, hold_repeat=False,
                                      pin_factory=pin_factory)
            finally:
                for w in fallbacks:
                    if issubclass(w.category, PinFactoryFallback):
                        log.debug("gpiozero: %s", w.message)
                    else:
                        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
        self._button.when_pressed = self._pressed
        self._button.when_held = self._held
        # gpiozero calls when_released after a hold too: _released checks _consumed.
        self._button.when_released = self._released

    @classmethod
    def from_config(cls, button: ButtonConfig, handlers: PressHandlers,
                    pin_factory: Any = None) -> "SessionButton":
        return cls(button.pin, long_press=button.long_press,
                   very_long_press=button.very_long_press, pull_up=button.pull_up,
                   pin_factory=pin_factory, handlers=handlers)

    @property
    def pin(self) -> Any:
        """The gpiozero pin (a MockPin in tests: ``drive_low()`` presses a pull-up button)."""
        return self._button.pin

    @property
    def is_pressed(self) -> bool:
        return self._button.is_pressed

    def _pressed(self) -> None:
        with self._lock:
            self._pressed_at = time.monotonic()
            self._consumed = False

    def _held(self) -> None:
        with self._lock:
            if self._consumed or self._pressed_at is None:
                return
            self._consumed = True
        self.handlers(PressKind.VERY_LONG)

    def _released(self) -> None:
        # when_held and when_released run in different gpiozero threads: whichever takes the
        # press first (under the lock) reports it, the other sees it consumed.
        with self._lock:
            pressed_at, consumed = self._pressed_at, self._consumed
            self._pressed_at, self._consumed = None, True
        if consumed or pressed_at is None:
            return
        self.handlers(classify_press(time.monotonic() - pressed_at, self.long_press,
                                     self.very_long_press))

    def close(self) -> None:
        self._button.close()

    def __enter__(self) -> "SessionButton":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class RemoteControl:
    """Commands sent on a zenoh key: payload "start", "teach" or "stop" (or a press kind).

    They reach ``handlers.on_remote`` when it is set, else the press they stand for.

    ``session`` is an open zenoh session owned by the caller; close() only undeclares the
    subscriber. Unknown payloads are logged and ignored.
    """

    def __init__(self, session: Any, key: str, handlers: PressHandlers):
        self.key = key
        self.handlers = handlers
        self._subscriber = session.declare_subscriber(key, self._on_sample)
        log.info("remote control listening on %s", key)

    def _on_sample(self, sample: Any) -> None:
        try:
            command = sample.payload.to_string().strip().lower()
        except Exception:
            command = None
        if command not in REMOTE_COMMANDS:
            log.warning("%s: ignored remote command %r (expected %s)", sample.key_expr,
                        command, ", ".join(NAMED_REMOTE_COMMANDS))
            return
        self.handlers.remote(command)

    def close(self) -> None:
        if self._subscriber is not None:
            self._subscriber.undeclare()
            self._subscriber = None


class KeyboardControl:
    """Presses typed in a terminal: Enter = short, t Enter = long (teach), s Enter = stop.

    Does nothing unless ``stream`` is a terminal (or ``force``), so a service under systemd
    never reads its stdin. One daemon thread polls the stream, so close() returns promptly.
    """

    def __init__(self, handlers: PressHandlers, stream: IO[str] | None = None, *,
                 force: bool = False, poll: float = 0.2):
        self.handlers = handlers
        self._stream = stream if stream is not None else sys.stdin
        self._poll = poll
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        if force or (self._stream is not None and self._stream.isatty()):
            self._thread = threading.Thread(target=self._run, name="keyboard", daemon=True)
            self._thread.start()
            log.info("keyboard control: Enter = short press, t = teach, s = stop")

    @property
    def active(self) -> bool:
        return self._thread is not None

    def _run(self) -> None:
        try:
            self._read_lines()
        except (OSError, ValueError) as e:  # the terminal went away: no keyboard, no crash
            log.warning("keyboard control stopped: %s", e)

    def _read_lines(self) -> None:
        fd = self._stream.fileno()
        buffer = b""
        while not self._stop.is_set():
            ready, _, _ = select.select([fd], [], [], self._poll)
            if not ready:
                continue
            chunk = os.read(fd, 1024)
            if not chunk:
                return  # end of input
            buffer += chunk
            while b"\n" in buffer:
                line, buffer = buffer.split(b"\n", 1)
                command = line.decode("utf-8", "replace").strip().lower()
                kind = KEYBOARD_COMMANDS.get(command)
                if kind is None:
                    log.warning("keyboard: %r not understood (Enter, t or s)", command)
                else:
                    self.handlers(kind, source="keyboard")

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2 * self._poll + 1)
