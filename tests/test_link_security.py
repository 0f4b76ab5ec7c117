"""The link's security on loopback: TLS, passwords and the robot's access-control list.

The robot here is the service's own parts (the Receiver, the RemoteControl and the
ResultsPublisher on the receiver's session) with the credentials `poppy-coach credentials`
makes and the [link] that install.sh writes, listening on tls/127.0.0.1 only. Each peer
opens its session from its bundle's config.toml, as a Kinect host, a tablet or a clinic's
collector would. Every wait is bounded (WAIT); a refusal is shown by what did not arrive
after what was allowed did.
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time

import pytest

pytest.importorskip("zenoh")
pytest.importorskip("cryptography")

from poppy_coach.button import PressHandlers, RemoteControl  # noqa: E402
from poppy_coach.config import LinkConfig, load_config, parse_config  # noqa: E402
from poppy_coach.errors import ConfigError, InputError  # noqa: E402
from poppy_coach.link.credentials import (create_credentials, existing_credentials,  # noqa: E402
                                          robot_link_settings, write_robot_config)
from poppy_coach.link.host import Host  # noqa: E402
from poppy_coach.link.keys import control_key, results_prefix, skeleton_key  # noqa: E402
from poppy_coach.link.receiver import Receiver  # noqa: E402
from poppy_coach.link.security import access_control  # noqa: E402
from poppy_coach.link.sources import RecordingSource  # noqa: E402
from poppy_coach.link.zenoh_session import free_tcp_port, open_session, zenoh_config  # noqa: E402
from poppy_coach.link_checks import security_problems  # noqa: E402
from poppy_coach.paths import PROJECT_DIR  # noqa: E402
from poppy_coach.recordings import read_recording  # noqa: E402
from poppy_coach.results_publisher import ResultsPublisher  # noqa: E402

SITE, ROBOT = "sectest", "poppy"
RECORDING = PROJECT_DIR / "tests" / "data" / "keraal" / "G3-CTK-C-0.txt.gz"
WAIT = 10.0  # bound of what normally takes milliseconds
SETTLE = 1.0  # after an allowed message arrived, how long a refused one is waited for


class Robot:
    """The robot's side: frames, host liveliness, remote commands, results publisher."""

    def __init__(self, link: LinkConfig):
        self.frames: list = []
        self.commands: list[str] = []
        self.host_back = threading.Event()
        self.receiver = Receiver(link, lambda frame, _: self.frames.append(frame),
                                 on_host_back=self.host_back.set)
        self.receiver.start()
        self.remote = RemoteControl(self.receiver.session, control_key(SITE, ROBOT),
                                    PressHandlers(on_remote=self.commands.append))
        self.results = ResultsPublisher(self.receiver.session, SITE, ROBOT)
        self.results.begin_session("p1_2026-12-15_080000", patient="p1")

    def close(self) -> None:
        self.remote.close()
        self.receiver.close()


@pytest.fixture(scope="module")
def clinic(tmp_path_factory):
    port = free_tcp_port()
    directory = tmp_path_factory.mktemp("etc-poppy-coach")
    credentials = create_credentials(directory, names=["127.0.0.1", "localhost"], site=SITE,
                                     robot=ROBOT, port=port)
    settings = robot_link_settings(credentials, port=port)
    settings["listen"] = [f"tls/127.0.0.1:{port}"]  # loopback only in tests
    robot = Robot(LinkConfig(site=SITE, robot=ROBOT, **settings))
    yield credentials, port, robot
    robot.close()


def _peer_link(credentials, role: str, **changes) -> LinkConfig:
    """The link of a peer's bundle, as that peer loads it (relative paths resolved)."""
    link = load_config(credentials.clients[role] / "config.toml").link
    return dataclasses.replace(link, **changes)


def _wait(condition, timeout: float = WAIT) -> bool:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.01)
    return True


def _results_reader(session, key: str) -> list[dict]:
    received: list[dict] = []
    session.declare_subscriber(key, lambda s: received.append(json.loads(s.payload.to_string())))
    return received


def test_the_bundles_of_each_role_work(clinic):
    credentials, port, robot = clinic
    # The Kinect host: its frames and liveliness reach the robot (Host waits for the match).
    host_session = open_session(_peer_link(credentials, "host"))
    try:
        recording = read_recording(RECORDING)
        host = Host(host_session, RecordingSource([recording]), site=SITE, robot=ROBOT,
                    speed=None, wait_for_receiver=WAIT)
        host.run()
        assert robot.host_back.wait(WAIT), "the host's liveliness token did not arrive"
        assert _wait(lambda: robot.receiver.stats.received >= 1)
        assert host.stats.published == recording.n_frames
    finally:
        host_session.close()
    # The tablet: its commands reach the remote control.
    remote = open_session(_peer_link(credentials, "remote"))
    try:
        assert _wait(lambda: _put_until(remote, control_key(SITE, ROBOT), "start",
                                        lambda: "start" in robot.commands))
    finally:
        remote.close()
    # The clinic's collector: the results reach it, also on the storage's wildcard key.
    collector = open_session(_peer_link(credentials, "collector"))
    try:
        own = _results_reader(collector, results_prefix(SITE, ROBOT) + "/**")
        storage = _results_reader(collector, "poppy-coach/*/*/results/**")
        assert _wait(lambda: _publish_until(robot, lambda: own and storage))
        assert own[0]["session"] == "p1_2026-12-15_080000" and own[0]["patient"] == "p1"
    finally:
        collector.close()


def _put_until(session, key: str, payload: str, arrived, tries: int = 50) -> bool:
    """Put until ``arrived()``: the first put can precede the subscriber's declaration."""
    for _ in range(tries):
        session.put(key, payload)
        if _wait(arrived, 0.1):
            return True
    return False


def _publish_until(robot: Robot, arrived, tries: int = 50) -> bool:
    for _ in range(tries):
        robot.results.publish("repetition", {"exercise": "CTK", "global_score": 91.0})
        if _wait(arrived, 0.1):
            return True
    return False


def _refused(session) -> bool:
    """The robot closed the session's link: no peer is connected."""
    return not list(session.info.peers_zid())


def _intruders(credentials, port: int) -> dict[str, LinkConfig]:
    host = _peer_link(credentials, "host")
    bad_password = credentials.directory / "bad-password"
    if not bad_password.exists():
        bad_password.write_text("not-the-password\n")
        bad_password.chmod(0o600)
    return {
        # a fresh peer: no TLS, no credentials (the peer of issue 10)
        "plain tcp": LinkConfig(connect=[f"tcp/127.0.0.1:{port}"], site=SITE, robot=ROBOT),
        # TLS, trusting the CA, but no certificate of its own and no password
        "no credentials": dataclasses.replace(host, tls_certificate=None, tls_key=None,
                                              tls_mutual=False, user=None,
                                              password_file=None),
        # the host's certificate, a wrong password
        "wrong password": dataclasses.replace(host, password_file=str(bad_password)),
        # the host's password, no certificate (mutual TLS refuses it)
        "no certificate": dataclasses.replace(host, tls_certificate=None, tls_key=None,
                                              tls_mutual=False),
    }


@pytest.mark.parametrize("intruder", ["plain tcp", "no credentials", "wrong password",
                                      "no certificate"])
def test_an_unauthenticated_peer_is_refused(clinic, intruder):
    credentials, port, robot = clinic
    session = open_session(_intruders(credentials, port)[intruder])
    try:
        # Not connected for a while, not merely not yet (a peer's link can come up after open)
        assert not _wait(lambda: not _refused(session), SETTLE), "the robot let the peer in"
        before = (robot.receiver.stats.received, len(robot.commands))
        received = _results_reader(session, results_prefix(SITE, ROBOT) + "/**")
        publisher = session.declare_publisher(skeleton_key(SITE, ROBOT))
        assert not publisher.matching_status.matching
        publisher.put(b"PCSK not even a frame")
        session.put(control_key(SITE, ROBOT), "start")
        robot.results.publish("repetition", {"exercise": "CTK", "global_score": 50.0})
        time.sleep(SETTLE)
        assert (robot.receiver.stats.received, len(robot.commands)) == before
        assert received == []
    finally:
        session.close()


def test_each_role_may_only_do_its_part(clinic):
    """Authenticated, but outside its role: the ACL refuses (the robot stays connected)."""
    credentials, port, robot = clinic
    sessions = {role: open_session(_peer_link(credentials, role))
                for role in ("host", "remote", "collector")}
    try:
        assert all(_wait(lambda s=s: not _refused(s)) for s in sessions.values())
        wrong_readers = {role: _results_reader(sessions[role], results_prefix(SITE, ROBOT)
                                               + "/**") for role in ("host", "remote")}
        collector_got = _results_reader(sessions["collector"],
                                        results_prefix(SITE, ROBOT) + "/**")
        before = robot.receiver.stats.received
        commands_before = len(robot.commands)
        # The host and the collector try the control key; the remote and the collector
        # publish frames; then the remote's own command, which must arrive.
        for role in ("host", "collector"):
            sessions[role].put(control_key(SITE, ROBOT), "stop")
        for role in ("remote", "collector"):
            sessions[role].put(skeleton_key(SITE, ROBOT), b"PCSK forged")
        assert _put_until(sessions["remote"], control_key(SITE, ROBOT), "teach",
                          lambda: "teach" in robot.commands[commands_before:])
        # The results reach the collector only.
        assert _publish_until(robot, lambda: collector_got)
        time.sleep(SETTLE)
        assert "stop" not in robot.commands[commands_before:]
        assert robot.receiver.stats.received == before
        assert wrong_readers == {"host": [], "remote": []}
    finally:
        for s in sessions.values():
            s.close()


def test_credentials_files_and_modes(tmp_path):
    import grp

    group = grp.getgrgid(os.getgid()).gr_name  # one the test may chown to, root or not
    with pytest.raises(InputError, match="no group 'no-such-group'"):
        create_credentials(tmp_path / "x", names=["poppy.local"], group="no-such-group")
    assert not (tmp_path / "x").exists()  # nothing written
    credentials = create_credentials(tmp_path, names=["poppy.local", "192.168.1.20"],
                                     group=group)
    for shared in (credentials.robot_key, credentials.credentials_file, tmp_path / "tls"):
        assert shared.stat().st_gid == os.getgid()
    mode = {p.relative_to(tmp_path).as_posix(): p.stat().st_mode & 0o777
            for p in tmp_path.rglob("*")}
    assert mode["tls/ca.key"] == 0o600 and mode["tls/robot.key"] == 0o640
    assert mode["credentials"] == 0o640 and mode["clients"] == 0o700
    assert all(m & 0o007 == 0 for p, m in mode.items() if p not in ("tls/ca.pem",
                                                                     "tls/robot.pem")), mode
    assert all(m == 0o600 for p, m in mode.items() if p.startswith("clients/")
               and p.count("/") == 2)
    users = dict(line.split(":", 1) for line in
                 credentials.credentials_file.read_text().splitlines())
    assert set(users) == {"host", "remote", "collector"}
    for role, password in users.items():
        assert (credentials.clients[role] / "password").read_text().strip() == password
        assert len(password) >= 32
    from cryptography import x509

    cert = x509.load_pem_x509_certificate(credentials.robot_certificate.read_bytes())
    names = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert names.get_values_for_type(x509.DNSName) == ["poppy.local"]
    assert [str(a) for a in names.get_values_for_type(x509.IPAddress)] == ["192.168.1.20"]
    host = load_config(credentials.clients["host"] / "config.toml").link
    assert host.connect == ["tls/poppy.local:7447"] and host.user == "host"
    # Kept, never overwritten; an interrupted run is named.
    assert existing_credentials(tmp_path) == credentials
    with pytest.raises(InputError, match="exists already"):
        create_credentials(tmp_path, names=["poppy.local"])
    (credentials.clients["remote"] / "password").unlink()
    with pytest.raises(InputError, match="remote/password: missing"):
        existing_credentials(tmp_path)


def test_the_installed_robot_config_is_valid_and_secure(tmp_path):
    credentials = create_credentials(tmp_path, names=["poppy.local"])
    path = tmp_path / "config.toml"
    write_robot_config(path, credentials)
    assert path.stat().st_mode & 0o777 == 0o640
    link = load_config(path).link
    assert link.listen == ["tls/0.0.0.0:7447"] and link.access_control and link.tls_mutual
    assert link.credentials_file == str(credentials.credentials_file)
    config = json.loads(str(zenoh_config(link)))
    assert config["transport"]["link"]["protocols"] == ["tls"]
    assert config["transport"]["link"]["tls"]["enable_mtls"] is True
    assert config["access_control"]["default_permission"] == "deny"
    with pytest.raises(InputError, match="exists already"):
        write_robot_config(path, credentials)


def test_the_access_control_list_gives_each_role_its_keys():
    acl = access_control("lyon", "poppy2", mutual=True)
    rules = {r["id"]: r for r in acl["rules"]}
    by_role = {p["id"]: {k for r in p["rules"] for k in rules[r]["key_exprs"]}
               for p in acl["policies"]}
    assert by_role == {
        "host": {"poppy-coach/lyon/poppy2/skeleton", "poppy-coach/lyon/poppy2/host/*"},
        "remote": {"poppy-coach/lyon/poppy2/control"},
        "collector": {"poppy-coach/lyon/poppy2/results/**", "poppy-coach/*/*/results/**",
                      "poppy-coach/lyon/poppy2/health"}}
    assert all(r["permission"] == "allow" for r in acl["rules"])
    assert {s["id"]: (s["usernames"], s["cert_common_names"]) for s in acl["subjects"]} == {
        role: ([role], [role]) for role in ("host", "remote", "collector")}


@pytest.mark.parametrize("keys, fault", [
    ({"tls_ca": "ca.pem", "listen": ["tcp/0.0.0.0:7447"], "tls_certificate": "robot.pem",
      "tls_key": "robot.key"}, "link.listen: 'tcp/0.0.0.0:7447' is not a tls/ endpoint"),
    ({"listen": ["tls/0.0.0.0:7447"]}, "link.listen: 'tls/0.0.0.0:7447' needs link.tls_ca"),
    ({"tls_ca": "ca.pem", "listen": ["tls/0.0.0.0:7447"]},
     "link.tls_certificate: a node that listens on tls/ needs"),
    ({"tls_ca": "ca.pem", "connect": ["tls/poppy:7447"]},
     "link.tls_certificate: link.tls_mutual: a node that connects"),
    ({"user": "host"}, "link.password_file: link.user and link.password_file go together"),
    ({"user": "admin", "password_file": "password"}, "link.user: must be one of"),
    ({"access_control": True}, "link.credentials_file: link.access_control knows peers"),
    ({"credentials_file": "missing.txt"}, "link.credentials_file: cannot read"),
    ({"password_file": "world-readable", "user": "host"},
     "link.password_file: .*every user can read it"),
    ({"tls_ca": "robot.key"}, "link.tls_ca: .*robot.key holds no PEM BEGIN CERTIFICATE"),
    ({"tls_ca": "ca.pem", "tls_certificate": "robot.pem", "tls_key": "robot.pem"},
     "link.tls_key: .*robot.pem holds no PEM PRIVATE KEY"),
    ({"password_file": "two-lines", "user": "host"},
     "link.password_file: .*two-lines must hold one line"),
    ({"credentials_file": "two-lines"}, "link.credentials_file: .*line 1 is not user:password"),
])
def test_security_keys_are_checked(tmp_path, keys, fault):
    contents = {"ca.pem": "-----BEGIN CERTIFICATE-----\n", "robot.pem":
                "-----BEGIN CERTIFICATE-----\n", "robot.key": "-----BEGIN PRIVATE KEY-----\n",
                "password": "secret\n", "world-readable": "secret\n", "two-lines": "a\nb\n"}
    for name, text in contents.items():
        (tmp_path / name).write_text(text)
        (tmp_path / name).chmod(0o644 if name == "world-readable" else 0o600)
    _, errors = parse_config({"link": keys}, tmp_path / "config.toml")
    assert errors, keys
    assert any(re.search(fault, str(e)) for e in errors), errors
    if all(e.where != "key link.user" for e in errors):  # a bad choice never gets here
        link = dataclasses.replace(LinkConfig(), **{k: (str(tmp_path / v) if k.endswith(
            ("_file", "tls_ca", "_certificate", "_key")) else v) for k, v in keys.items()})
        with pytest.raises(ConfigError):
            zenoh_config(link)  # the session refuses what the configuration refuses


def test_no_security_keys_no_problem():
    assert security_problems(LinkConfig()) == []


def test_the_service_with_the_installed_link(tmp_path):
    """`poppy-coach serve` (dummy robot) with the robot's secure [link]: the tablet's
    bundle starts a session; a peer without credentials is not heard."""
    from poppy_coach.config import (Config, ExerciseEntry, RecordsConfig, RobotConfig,
                                    SessionConfig, VoiceConfig, dumps_config)
    from poppy_coach.session.models import model_path

    if not model_path("CTK").exists():
        pytest.skip(f"no exercise model {model_path('CTK')} (poppy-coach learn)")
    port = free_tcp_port()
    credentials = create_credentials(tmp_path / "etc", names=["127.0.0.1"], port=port)
    settings = robot_link_settings(credentials, port=port)
    settings["listen"] = [f"tls/127.0.0.1:{port}"]
    config = tmp_path / "config.toml"
    config.write_text(dumps_config(Config(
        robot=RobotConfig(simulator="dummy"), voice=VoiceConfig(engine="none"),
        session=SessionConfig(programme=[ExerciseEntry("CTK", 1)], language="en"),
        records=RecordsConfig(data_dir=str(tmp_path / "data")), link=LinkConfig(**settings))))
    log = (tmp_path / "serve.log").open("w")
    env = {**os.environ, "GPIOZERO_PIN_FACTORY": "mock"}
    serve = subprocess.Popen([sys.executable, "-m", "poppy_coach.cli", "serve", "--config",
                              str(config)], env=env, stdin=subprocess.DEVNULL,
                             stdout=subprocess.DEVNULL, stderr=log)
    text = (tmp_path / "serve.log").read_text
    try:
        assert _wait(lambda: "remote control listening" in text(), 60), text()
        intruder = open_session(LinkConfig(connect=[f"tcp/127.0.0.1:{port}"]))
        intruder.put("poppy-coach/clinic/poppy/control", "teach")
        intruder.close()
        tablet = open_session(_peer_link(credentials, "remote"))
        try:
            assert _put_until(tablet, control_key("clinic", "poppy"), "start",
                              lambda: "state=introducing" in text()), text()
        finally:
            tablet.close()
        serve.send_signal(signal.SIGTERM)
        assert serve.wait(WAIT) == 0
    finally:
        if serve.poll() is None:
            serve.kill()
            serve.wait(5)
        log.close()
    assert "remote command start" in text() and "remote command teach" not in text()
    assert "state=teaching" not in text()


def test_the_host_command_with_its_bundle():
    """`poppy-coach host --config <host bundle>` to a secure receiver (the link benchmark's
    --secure run, one second): every frame arrives."""
    from poppy_coach.benchmark.link import run_benchmark

    report = run_benchmark(RECORDING, rate=30.0, seconds=1.0, secure=True)
    assert report.stats.delivered >= 30 and report.stats.lost == 0


def test_an_open_link_beyond_loopback_is_logged(caplog):
    zenoh_config(LinkConfig(listen=["tcp/127.0.0.1:7447"]))
    assert "no authentication" not in caplog.text
    zenoh_config(LinkConfig(listen=["tcp/0.0.0.0:7447"]))
    assert "listening on tcp/0.0.0.0:7447 with no authentication or access control" \
        in caplog.text
