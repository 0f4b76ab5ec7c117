"""The systemd notify protocol, and the real service in a subprocess."""

from __future__ import annotations

import json
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

zenoh = pytest.importorskip("zenoh")

from poppy_coach.link.host import Host  # noqa: E402
from poppy_coach.link.keys import control_key, health_key, results_prefix  # noqa: E402
from poppy_coach.link.zenoh_session import free_tcp_port, loopback_link, open_session  # noqa: E402
from poppy_coach.records import SessionRecords, read_session  # noqa: E402
from poppy_coach.session.demo import demo_recordings  # noqa: E402
from poppy_coach.session.models import model_path  # noqa: E402
from poppy_coach.session.notify import SystemdNotifier  # noqa: E402
from poppy_coach.session.patient import SimulatedPatient  # noqa: E402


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


# -- the real service in a subprocess -------------------------------------------------------

SITE, ROBOT = "test", "poppy"
SPEED = 6.0
needs_model = pytest.mark.skipif(not model_path("CTK").exists(),
                                 reason=f"no exercise model {model_path('CTK')} "
                                        "(poppy-coach learn)")


class ServiceProcess:
    """``poppy-coach serve`` in a subprocess with a notify socket of the test's own; its log
    lines are read as they come (the coach logs one line per state change)."""

    def __init__(self, tmp_path: Path, repetitions: int = 2, max_pace: float | None = 1.5 * SPEED):
        self.port = free_tcp_port()
        self.data_dir = tmp_path / "data"
        config = tmp_path / "config.toml"
        config.write_text(f"""
[robot]
simulator = "dummy"
speed = {min(SPEED, 4.0)}
[link]
listen = ["tcp/127.0.0.1:{self.port}"]
site = "{SITE}"
robot = "{ROBOT}"
host_lease = 1.0
{"" if max_pace is None else f"max_pace = {max_pace}"}
[session]
language = "en"
patient = "T-1"
patient_absent_timeout = 30.0
[[session.programme]]
exercise = "CTK"
repetitions = {repetitions}
[voice]
engine = "none"
[records]
data_dir = "{self.data_dir}"
""")
        self.notify = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.notify.bind(str(tmp_path / "notify.sock"))
        self.notify.settimeout(0.2)
        self.messages: list[str] = []
        env = {**os.environ, "NOTIFY_SOCKET": str(tmp_path / "notify.sock"),
               "WATCHDOG_USEC": "1000000", "GPIOZERO_PIN_FACTORY": "mock"}
        env.pop("WATCHDOG_PID", None)
        self.process = subprocess.Popen(
            [sys.executable, "-m", "poppy_coach.cli", "serve", "--config", str(config)],
            env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE, text=True)
        self.lines: list[str] = []
        self._new_line = threading.Condition()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        self._closed = threading.Event()
        self._listener = threading.Thread(target=self._listen, daemon=True)
        self._listener.start()

    def _read(self) -> None:
        for line in self.process.stderr:
            with self._new_line:
                self.lines.append(line.rstrip("\n"))
                self._new_line.notify_all()

    def wait_log(self, pattern: str, timeout: float, start: int = 0) -> int:
        """Index of the first log line from ``start`` on matching ``pattern``."""
        regex = re.compile(pattern)
        deadline = time.monotonic() + timeout
        with self._new_line:
            while True:
                for i in range(start, len(self.lines)):
                    if regex.search(self.lines[i]):
                        return i
                left = deadline - time.monotonic()
                if left <= 0 or self.process.poll() is not None and not self._reader.is_alive():
                    raise AssertionError(f"no log line {pattern!r} within {timeout} s "
                                         f"(exit code {self.process.poll()}):\n"
                                         + "\n".join(self.lines[-40:]))
                self._new_line.wait(min(left, 0.2))

    def _listen(self) -> None:
        while not self._closed.is_set():
            try:
                self.messages.append(self.notify.recv(4096).decode())
            except socket.timeout:
                pass
            except OSError:
                return

    def receive(self, until: str, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while not self.got(until):
            if time.monotonic() > deadline or self.process.poll() is not None:
                raise AssertionError(f"no {until} from the service; got {self.messages}; "
                                     + "\n".join(self.lines[-30:]))
            time.sleep(0.05)

    def got(self, line: str) -> bool:
        """A notification holding ``line`` (READY=1 comes with a STATUS=... line)."""
        return any(line in m.split("\n") for m in list(self.messages))

    def terminate(self) -> tuple[int, float]:
        """SIGTERM; the exit code and how long the process took to exit."""
        t0 = time.monotonic()
        self.process.send_signal(signal.SIGTERM)
        code = self.process.wait(10)
        elapsed = time.monotonic() - t0
        self._reader.join(5)
        time.sleep(0.3)  # the last notifications reach the listener
        return code, elapsed

    def close(self) -> None:
        if self.process.poll() is None:
            self.process.kill()
            self.process.wait(5)
        self._closed.set()
        self._listener.join(2)
        self.notify.close()

    def records(self):
        (path,) = SessionRecords(self.data_dir).paths("T-1")
        return read_session(path)


class KinectHost:
    """A Kinect host on the service's loopback port whose patient performs on cue."""

    def __init__(self, port: int, watching: threading.Event):
        self.session = open_session(loopback_link(port, listen=False, site=SITE, robot=ROBOT),
                                    lease=1.0)
        self.patient = SimulatedPatient(demo_recordings("CTK")[:2], turn=watching.is_set,
                                        speed=SPEED)
        self.host = Host(self.session, self.patient, site=SITE, robot=ROBOT, speed=None)
        self.thread = threading.Thread(target=self.host.run, daemon=True)
        self.thread.start()

    def leave(self) -> None:
        if self.thread.is_alive():
            self.host.stop()
            self.thread.join(5)
            self.session.close()


def follow_watching(service: ServiceProcess, watching: threading.Event) -> threading.Thread:
    """Set ``watching`` while the service's coach watches the patient (from its log)."""
    def run():
        i = 0
        while service.process.poll() is None:
            try:
                i = service.wait_log(r"coach: state=", 1.0, i) + 1
            except AssertionError:
                continue
            if "state=watching" in service.lines[i - 1]:
                watching.set()
            else:
                watching.clear()
    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return thread


@pytest.fixture
def service(tmp_path):
    process = ServiceProcess(tmp_path)
    yield process
    process.close()


class Tablet:
    """A remote control: a zenoh session that sends commands and collects the results."""

    def __init__(self, port: int):
        self.session = open_session(loopback_link(port, listen=False, site=SITE, robot=ROBOT))
        self.results: list[dict] = []
        self.health: list[dict] = []
        self.subscriber = self.session.declare_subscriber(
            f"{results_prefix(SITE, ROBOT)}/**",
            lambda sample: self.results.append(json.loads(sample.payload.to_bytes())))
        self.health_subscriber = self.session.declare_subscriber(
            health_key(SITE, ROBOT),
            lambda sample: self.health.append(json.loads(sample.payload.to_bytes())))

    def command(self, command: str) -> None:
        self.session.put(control_key(SITE, ROBOT), command)

    def close(self) -> None:
        self.subscriber.undeclare()
        self.health_subscriber.undeclare()
        self.session.close()


@pytest.fixture
def controller(service):
    """The tablet, once the service is ready (it listens on the port from then on)."""
    service.receive("READY=1", timeout=90)
    tablet = Tablet(service.port)
    yield tablet
    tablet.close()


@needs_model
@pytest.mark.slow
def test_whole_session_started_remotely(service, controller):
    watching = threading.Event()
    follow_watching(service, watching)
    host = KinectHost(service.port, watching)
    try:
        time.sleep(1.0)  # the tablet's and the host's sessions reach the service
        controller.command("start")
        service.wait_log(r"state=introducing", 10)
        service.wait_log(r"state=demonstrating", 30)
        service.wait_log(r"state=watching", 60)
        service.wait_log(r"state=idle reason=completed", 120)
    finally:
        host.leave()
    code, elapsed = service.terminate()
    assert code == 0 and elapsed < 5.0
    assert service.got("STOPPING=1")
    assert service.messages.count("WATCHDOG=1") >= 3
    assert service.got("STATUS=watching: CTK, 0 of 2 repetitions done")
    session = service.records()
    assert session.complete and not session.torn
    reps = session.repetitions
    assert [r["repetition"] for r in reps] == [1, 2]
    assert all(0 <= r["global_score"] <= 100 for r in reps)
    assert all(set(r["body_parts"]) == {"left_arm", "right_arm", "spine"} for r in reps)
    # the second recording has the left arm too low: the coach advises or replays
    assert reps[0]["feedback"] in ("praise", "encourage") and reps[1]["feedback"] != "praise"
    assert session.of_type("session_end")[0]["reason"] == "completed"
    kinds = [m["kind"] for m in controller.results]
    assert kinds == ["repetition", "repetition", "session"]
    assert [m["result"]["global_score"] for m in controller.results[:2]] == \
        [r["global_score"] for r in reps]
    # the link's counts of the session are in its record, the health key was put meanwhile
    link = session.of_type("session_end")[0]["link"]
    assert link["delivered"] > 100 and link["received"] >= link["delivered"]
    states = {h["state"] for h in controller.health}
    assert {"demonstrating", "watching"} <= states, states
    watching = [h for h in controller.health if h["state"] == "watching"]
    assert all(h["host_alive"] and h["format"] == "poppy-coach-health" for h in watching)
    assert max(h["frame_rate"] or 0 for h in watching) > 20  # 20 Hz sped up 6 times
    assert set(watching[0]["temperatures"]) >= {"head_z", "l_shoulder_y"}


@needs_model
def test_frames_faster_than_the_wall_clock_are_not_assessed(tmp_path):
    """The same patient stream as above, 6 times faster than real time, to a service that
    allows the default pace (1.5): no person moves that fast, so no repetition is scored;
    the refused frames are counted in the session record and logged."""
    service = ServiceProcess(tmp_path, max_pace=None)
    tablet = host = None
    try:
        service.receive("READY=1", timeout=90)
        tablet = Tablet(service.port)
        watching = threading.Event()
        follow_watching(service, watching)
        host = KinectHost(service.port, watching)
        time.sleep(1.0)
        tablet.command("start")
        first = service.wait_log(r"state=watching", 60)
        time.sleep(4.0)  # with the pace allowed, both repetitions are scored in this time
        tablet.command("stop")
        service.wait_log(r"state=idle reason=stopped", 10, first)
    finally:
        if host is not None:
            host.leave()
        if tablet is not None:
            tablet.close()
    code, _ = service.terminate()
    service.close()
    assert code == 0
    session = service.records()
    assert session.repetitions == []
    link = session.of_type("session_end")[0]["link"]
    assert link["dropped"]["too_fast"] > 100, link
    assert any("frame dropped (too_fast)" in line for line in service.lines)


@needs_model
@pytest.mark.slow
def test_host_lost_mid_session_then_sigterm_mid_repetition(service, controller):
    watching = threading.Event()
    follow_watching(service, watching)
    host = KinectHost(service.port, watching)
    try:
        time.sleep(1.0)
        controller.command("start")
        first = service.wait_log(r"state=watching", 60)
        host.leave()  # the Kinect PC goes away while the patient's turn has begun
        service.wait_log(r"state=paused reason=host_lost", 10, first)
        time.sleep(1.0)
        host = KinectHost(service.port, watching)  # it comes back
        back = service.wait_log(r"state=watching", 20, first + 1)
        # the first repetition is recorded, then SIGTERM while the second one is performed
        deadline = time.monotonic() + 60
        while len(SessionRecords(service.data_dir).paths("T-1")) == 0 or \
                not service.records().repetitions:
            assert time.monotonic() < deadline, "\n".join(service.lines[-30:])
            time.sleep(0.2)
        time.sleep(2.0 / SPEED * 2)  # into the next repetition
        code, elapsed = service.terminate()
    finally:
        host.leave()
    assert code == 0 and elapsed < 5.0, "\n".join(service.lines[-30:])
    assert back > first
    session = service.records()
    assert not session.torn and session.complete
    assert len(session.repetitions) == 1
    assert session.of_type("session_end")[0]["reason"] == "shutdown"
    assert service.got("STOPPING=1")


@needs_model
def test_in_process_mock_button_and_overheating_motor(tmp_path):
    """The service in this process: the mock button starts a session; a warm motor is
    announced; an overheating one makes the safety monitor stop the robot and the session."""
    from gpiozero.pins.mock import MockFactory

    from poppy_coach.config import (Config, ExerciseEntry, RecordsConfig, RobotConfig,
                                    SessionConfig, VoiceConfig)
    from poppy_coach.session.coach import State
    from poppy_coach.session.service import CoachService

    port = free_tcp_port()
    config = Config(robot=RobotConfig(simulator="dummy", speed=4.0),
                    link=loopback_link(port, listen=True, site=SITE, robot=ROBOT),
                    session=SessionConfig(programme=[ExerciseEntry("CTK", 2)], language="en",
                                          patient="T-2"),
                    voice=VoiceConfig(engine="none"), records=RecordsConfig(data_dir=str(tmp_path)))
    notify_path = tmp_path / "notify.sock"
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(str(notify_path))
    service = CoachService(config, pin_factory=MockFactory(), keyboard=False,
                           notifier=SystemdNotifier({"NOTIFY_SOCKET": str(notify_path)}))
    stop = threading.Event()
    loop = threading.Thread(target=service.run, args=(stop,), daemon=True)
    try:
        service.start()
        assert sock.recv(4096).startswith(b"READY=1")
        loop.start()
        service.button.pin.drive_low()
        time.sleep(0.1)
        service.button.pin.drive_high()
        deadline = time.monotonic() + 20
        while service.coach.state is not State.DEMONSTRATING:
            assert time.monotonic() < deadline
            time.sleep(0.05)
        robot = service.robot
        robot.temperatures = lambda: {m: 53.0 for m in robot.motors}
        robot.safety.check()
        robot.temperatures = lambda: {m: 56.0 for m in robot.motors}
        robot.safety.check()
        while service.coach.state is not State.IDLE:
            assert time.monotonic() < deadline
            time.sleep(0.05)
        assert robot.safety_stopped and all(robot.compliant().values())
        said = [u.text for u in service.voice.history] if service.voice.wait_idle(5) else []
        assert service.voice.phrases.text("motor_warm") in said
    finally:
        stop.set()
        if loop.is_alive():
            loop.join(5)
        service.close()
        sock.close()
    (path,) = SessionRecords(tmp_path).paths("T-2")
    end = read_session(path).of_type("session_end")[0]
    assert end["reason"] == "safety" and "overheating" in end["detail"]


@needs_model
@pytest.mark.slow
def test_the_loop_puts_health_at_each_change_and_a_heartbeat_between(tmp_path):
    """The service's own loop, idle then starting a session: the health key is put at
    once when the state changes, otherwise once a period, and the coach's status line is
    asked for a put, not at every turn of the loop."""
    from gpiozero.pins.mock import MockFactory

    from poppy_coach.config import (Config, ExerciseEntry, RecordsConfig, RobotConfig,
                                    SessionConfig, VoiceConfig)
    from poppy_coach.session.service import LOOP_PERIOD, CoachService

    config = Config(robot=RobotConfig(simulator="dummy", speed=4.0),
                    link=loopback_link(free_tcp_port(), listen=True, site=SITE, robot=ROBOT),
                    session=SessionConfig(programme=[ExerciseEntry("CTK", 2)], language="en",
                                          patient="T-3"),
                    voice=VoiceConfig(engine="none"), records=RecordsConfig(data_dir=str(tmp_path)))
    notifier = SystemdNotifier({})
    changes: list[tuple[float, str]] = []  # the coach tells its notifier of each change
    notifier.status = lambda text: changes.append((time.monotonic(), text))
    service = CoachService(config, pin_factory=MockFactory(), keyboard=False, notifier=notifier)
    stop = threading.Event()
    loop = threading.Thread(target=service.run, args=(stop,), daemon=True)
    puts: list[tuple[float, dict]] = []
    asked = []
    try:
        service.start()
        period = service.health.period = 1.0
        put = service.health.put
        service.health.put = lambda data: (puts.append((time.monotonic(), json.loads(data))),
                                           put(data))
        status = service.coach.status
        service.coach.status = lambda: asked.append(1) or status()
        loop.start()
        time.sleep(2.6)  # idle: the first put, then two heartbeats
        idle = len(puts)
        time.sleep(0.3)  # mid-period
        service.button.pin.drive_low()
        time.sleep(0.1)
        service.button.pin.drive_high()
        time.sleep(1.5)
        seen, calls = list(changes), len(asked)  # not the session's end at the close
    finally:
        stop.set()
        loop.join(5)
        service.close()
    beats = [t for t, doc in puts[:idle]]
    assert [doc["state"] for _, doc in puts[:idle]] == ["idle"] * 3
    assert all(period <= b - a < period + 0.3 for a, b in zip(beats, beats[1:]))
    assert seen, "the press started no session"
    for t, text in seen:  # each change is put within a few turns of the loop
        assert any(0 <= when - t < 5 * LOOP_PERIOD + 0.2 for when, _ in puts), (text, puts)
    assert puts[idle][0] - beats[-1] < period  # not the heartbeat: the change itself
    assert puts[-1][1]["status"] == seen[-1][1]
    turns = 4.5 / LOOP_PERIOD
    assert calls <= len(puts) + len(seen) < turns / 5


def test_start_up_failures_exit_with_one_line(tmp_path):
    """A bad key: exit 2 (the unit does not restart); no robot on the bus: exit 1 (it does)."""
    bad = tmp_path / "bad.toml"
    bad.write_text("[robot]\nsimulatr = \"dummy\"\n")
    run = subprocess.run([sys.executable, "-m", "poppy_coach.cli", "serve", "--config", str(bad)],
                         capture_output=True, text=True, timeout=60)
    assert run.returncode == 2
    assert run.stderr.strip().splitlines()[-1].startswith(
        f"poppy-coach: error: {bad}: key robot.simulatr: unknown key")
    no_robot = tmp_path / "real.toml"
    no_robot.write_text(f'[robot]\nport = "{tmp_path}/ttyNONE"\n'
                        f'[records]\ndata_dir = "{tmp_path}"\n')
    run = subprocess.run([sys.executable, "-m", "poppy_coach.cli", "serve", "--config",
                          str(no_robot)], capture_output=True, text=True, timeout=60)
    assert run.returncode == 1
    assert "start-up failed: could not open the robot" in run.stderr
    assert "Traceback" not in run.stderr


def test_zenoh_failing_to_open_is_transient_and_a_bad_endpoint_is_not(tmp_path):
    """The listening port held by another process (or an interface not up yet at boot):
    exit 1, so that systemd retries; an endpoint that can never work: exit 2."""
    held = socket.socket()
    held.bind(("127.0.0.1", 0))
    held.listen()
    try:
        config = tmp_path / "busy.toml"
        config.write_text(f'[robot]\nsimulator = "dummy"\n[voice]\nengine = "none"\n'
                          f'[link]\nlisten = ["tcp/127.0.0.1:{held.getsockname()[1]}"]\n'
                          f'[records]\ndata_dir = "{tmp_path}"\n')
        run = subprocess.run([sys.executable, "-m", "poppy_coach.cli", "serve", "--config",
                              str(config)], capture_output=True, text=True, timeout=60)
    finally:
        held.close()
    assert run.returncode == 1, run.stderr
    assert "start-up failed: cannot open the zenoh session" in run.stderr
    assert "Traceback" not in run.stderr
    config.write_text(config.read_text().replace("tcp/127.0.0.1:", "tcp/127.0.0.1:99"))
    run = subprocess.run([sys.executable, "-m", "poppy_coach.cli", "serve", "--config",
                          str(config)], capture_output=True, text=True, timeout=60)
    assert run.returncode == 2 and "key link.listen[1]" in run.stderr


def test_unit_file_and_install_script():
    from poppy_coach.paths import PROJECT_DIR

    unit = (PROJECT_DIR / "systemd" / "poppy-coach.service").read_text()
    keys = dict(line.split("=", 1) for line in unit.splitlines()
                if "=" in line and not line.startswith("#"))
    assert keys["Type"] == "notify" and keys["Restart"] == "on-failure"
    assert int(keys["WatchdogSec"]) > 0 and keys["User"] == "poppy-coach"
    assert set(keys["SupplementaryGroups"].split()) == {"dialout", "gpio", "audio"}
    assert keys["StandardError"] == "journal" and keys["RestartPreventExitStatus"] == "2"
    assert keys["ExecStart"].startswith("/opt/poppy-coach/venv/bin/poppy-coach serve")
    dry = subprocess.run(["bash", str(PROJECT_DIR / "scripts" / "install.sh"), "--dry-run"],
                         capture_output=True, text=True, timeout=60)
    assert dry.returncode == 0, dry.stderr
    steps = dry.stdout
    for group in ("dialout", "gpio", "audio"):
        assert f"usermod -a -G {group} poppy-coach" in steps
    assert "/opt/poppy-coach/venv/bin/pip install --quiet -e /opt/poppy-coach/src[" in steps
    assert "/etc/systemd/system/poppy-coach.service" in steps
