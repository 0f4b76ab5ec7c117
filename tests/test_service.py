"""The systemd notify protocol, and the real service in a subprocess."""

from __future__ import annotations

import os
import socket

import pytest

from poppy_coach.session.notify import SystemdNotifier


@pytest.fixture
def notify_socket(tmp_path):
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    path = str(tmp_path / "notify.sock")
    sock.bind(path)
    sock.settimeout(2.0)
    yield path, sock
    sock.close()


def test_notifier_sends_datagrams_to_notify_socket(notify_socket):
    path, sock = notify_socket
    notifier = SystemdNotifier({"NOTIFY_SOCKET": path})
    notifier.ready("robot, link and models up")
    assert sock.recv(4096) == b"READY=1\nSTATUS=robot, link and models up"
    notifier.stopping()
    assert sock.recv(4096) == b"STOPPING=1"
    notifier.close()


def test_notifier_abstract_namespace():
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    name = f"poppy-coach-test-{os.getpid()}"
    sock.bind("\0" + name)
    sock.settimeout(2.0)
    try:
        notifier = SystemdNotifier({"NOTIFY_SOCKET": "@" + name})
        notifier.status("hello")
        assert sock.recv(4096) == b"STATUS=hello"
        notifier.close()
    finally:
        sock.close()


def test_watchdog_pings_at_half_the_interval(notify_socket):
    path, sock = notify_socket
    notifier = SystemdNotifier({"NOTIFY_SOCKET": path, "WATCHDOG_USEC": "4000000",
                                "WATCHDOG_PID": str(os.getpid())})
    assert notifier.watchdog_interval == 2.0
    notifier.watchdog(now=100.0)
    notifier.watchdog(now=101.0)  # too early: nothing sent
    notifier.watchdog(now=102.0)
    sock.settimeout(0.5)
    assert [sock.recv(4096), sock.recv(4096)] == [b"WATCHDOG=1", b"WATCHDOG=1"]
    with pytest.raises(socket.timeout):
        sock.recv(4096)
    notifier.close()


def test_watchdog_of_another_process_and_no_systemd():
    other = SystemdNotifier({"NOTIFY_SOCKET": "/nonexistent", "WATCHDOG_USEC": "1000000",
                             "WATCHDOG_PID": "1"})
    assert other.watchdog_interval is None
    quiet = SystemdNotifier({})
    assert not quiet.enabled and quiet.send("READY=1") is False
    quiet.watchdog()


def test_a_missing_socket_is_logged_not_raised(tmp_path, caplog):
    notifier = SystemdNotifier({"NOTIFY_SOCKET": str(tmp_path / "gone.sock")})
    assert notifier.send("READY=1") is False
    assert "could not notify systemd" in caplog.text
    notifier.close()
