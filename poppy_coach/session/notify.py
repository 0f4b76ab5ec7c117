"""The systemd notify protocol (sd_notify), written by hand.

The protocol is a few lines: send "READY=1", "WATCHDOG=1", "STOPPING=1" or "STATUS=..." as
one datagram to the AF_UNIX socket named by $NOTIFY_SOCKET (a leading "@" means Linux's
abstract namespace). A maintained Python package for it (sdnotify, systemd-python) would add
a dependency, and systemd-python needs libsystemd headers to build on the board; the whole
client is the ``send`` method below. Without $NOTIFY_SOCKET (not under systemd) every call
does nothing.

The watchdog interval comes from $WATCHDOG_USEC (systemd sets it from WatchdogSec=); we ping
at half of it, as sd_watchdog_enabled(3) recommends. $WATCHDOG_PID, when set, must be ours.
"""

from __future__ import annotations

import logging
import os
import socket
import time

log = logging.getLogger(__name__)


class SystemdNotifier:
    def __init__(self, environ: dict[str, str] | None = None):
        env = os.environ if environ is None else environ
        address = env.get("NOTIFY_SOCKET", "")
        self.address: str | None = None
        if address:
            self.address = "\0" + address[1:] if address.startswith("@") else address
        self.watchdog_interval: float | None = None
        usec = env.get("WATCHDOG_USEC", "")
        pid = env.get("WATCHDOG_PID", "")
        if usec.isdigit() and int(usec) > 0 and (not pid or pid == str(os.getpid())):
            self.watchdog_interval = int(usec) / 1e6 / 2
        self._socket: socket.socket | None = None
        self._last_ping = float("-inf")

    @property
    def enabled(self) -> bool:
        return self.address is not None

    def send(self, message: str) -> bool:
        """Send one state change; False (and a log line) if systemd could not be told."""
        if self.address is None:
            return False
        try:
            if self._socket is None:
                self._socket = socket.socket(socket.AF_UNIX,
                                             socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)
            # Never blocks: a full socket buffer must not stall the main loop (the watchdog
            # then fires, which is what it is for).
            self._socket.sendto(message.encode("utf-8"), socket.MSG_DONTWAIT, self.address)
            return True
        except OSError as e:
            log.warning("could not notify systemd (%s): %s", message.split("\n")[0], e)
            return False

    def ready(self, status: str = "") -> None:
        self.send("READY=1" + (f"\nSTATUS={status}" if status else ""))

    def status(self, status: str) -> None:
        self.send(f"STATUS={status}")

    def stopping(self) -> None:
        self.send("STOPPING=1")

    def watchdog(self, now: float | None = None) -> None:
        """Ping the watchdog if half its interval has passed (call it from the main loop)."""
        if self.watchdog_interval is None:
            return
        now = time.monotonic() if now is None else now
        if now - self._last_ping >= self.watchdog_interval:
            self._last_ping = now
            self.send("WATCHDOG=1")

    def close(self) -> None:
        if self._socket is not None:
            self._socket.close()
            self._socket = None
