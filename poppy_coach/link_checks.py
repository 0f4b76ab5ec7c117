"""Checks of the ``[link]`` configuration values, without zenoh and without the
configuration: site and robot names (each one chunk of every key expression), zenoh
endpoints, the security keys and files.

A leaf module (it imports nothing of the project): the configuration validates its
``[link]`` keys with it, and ``link/`` checks names and endpoints with it when it builds
keys and sessions, so neither imports the other to check a value.

An endpoint is ``<protocol>/<address>[?<metadata>][#<config>]`` (zenoh's form). What zenoh
would refuse when the session opens because of the text itself (an unknown protocol, a
missing or impossible port) is a configuration error, found by ``poppy-coach config`` as by
``serve``; what fails at run time (address in use, interface not up yet) is transient.
"""

from __future__ import annotations

import os
import re
import stat
from pathlib import Path
from typing import Protocol

# A site or robot name is one key chunk: no separator, no wildcard, no zenoh special
# character; no space, so that a key can be typed in a shell.
FORBIDDEN = frozenset("/*$?#@ ")


def name_problem(value: object) -> str | None:
    """Why ``value`` cannot be a site or robot name, or None when it can."""
    if not isinstance(value, str) or not value or FORBIDDEN & set(value):
        return f"must be non-empty, without any of {''.join(sorted(FORBIDDEN))!r}"
    return None


# Protocols whose address is host:port (IPv6 hosts in brackets), and those with a path.
_HOST_PORT = ("tcp", "udp", "tls", "quic", "ws")
_PATH = ("unixsock-stream", "unixpipe", "serial", "vsock")
_HOST = re.compile(r"^(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+)$")


def endpoint_problem(value: object) -> str | None:
    """Why ``value`` is no zenoh endpoint this program can use, or None when it is one."""
    if not isinstance(value, str):
        return "must be a string such as \"tcp/192.168.1.10:7447\""
    protocol, slash, rest = value.partition("/")
    address = re.split(r"[?#]", rest, maxsplit=1)[0]
    if not slash or not address:
        return "must be <protocol>/<address>, e.g. \"tcp/192.168.1.10:7447\""
    if protocol in _PATH:
        return None
    if protocol not in _HOST_PORT:
        return f"unknown protocol {protocol!r} (known: {', '.join(_HOST_PORT + _PATH)})"
    host, colon, port = address.rpartition(":")
    if not colon or not _HOST.match(host):
        return "needs <host>:<port>"
    if not port.isdigit() or not 0 < int(port) < 65536:
        return "port must be 1-65535"
    return None


ROLES = ("host", "remote", "collector")
# Files that hold a secret: readable by their owner and group (the service) only.
SECRET_KEYS = ("tls_key", "password_file", "credentials_file")
FILE_KEYS = ("tls_ca", "tls_certificate") + SECRET_KEYS
MAX_FILE_BYTES = 1 << 20  # a certificate, key or password file is a few kB


class SecureLink(Protocol):
    """The keys of ``LinkConfig`` this module reads."""
    connect: list[str]
    listen: list[str]
    site: str
    robot: str
    tls_ca: str | None
    tls_certificate: str | None
    tls_key: str | None
    tls_mutual: bool
    user: str | None
    password_file: str | None
    credentials_file: str | None
    access_control: bool


def security_problems(link: SecureLink) -> list[tuple[str, str]]:
    """What is wrong with the security keys of ``link``: (key, message) pairs, empty if
    nothing. The files named must exist, be readable, and hold no secret that every user of
    the machine can read."""
    problems: list[tuple[str, str]] = []
    endpoints = [("listen", e) for e in link.listen] + [("connect", e) for e in link.connect]
    if link.tls_ca:
        for key, endpoint in endpoints:
            if not endpoint.startswith("tls/"):
                problems.append((key, f"{endpoint!r} is not a tls/ endpoint, and link.tls_ca "
                                      "is set: every endpoint must be tls/"))
        if link.listen and not (link.tls_certificate and link.tls_key):
            problems.append(("tls_certificate", "a node that listens on tls/ needs "
                                                "link.tls_certificate and link.tls_key"))
        if link.tls_mutual and link.connect and not (link.tls_certificate and link.tls_key):
            problems.append(("tls_certificate", "link.tls_mutual: a node that connects "
                                                "presents its certificate; set "
                                                "link.tls_certificate and link.tls_key"))
    else:
        for key, endpoint in endpoints:
            if endpoint.startswith("tls/"):
                problems.append((key, f"{endpoint!r} needs link.tls_ca (the CA certificate)"))
        for key in ("tls_certificate", "tls_key"):
            if getattr(link, key):
                problems.append((key, "needs link.tls_ca"))
    if bool(link.tls_certificate) != bool(link.tls_key):
        missing = "tls_key" if link.tls_certificate else "tls_certificate"
        problems.append((missing, "link.tls_certificate and link.tls_key go together"))
    if bool(link.user) != bool(link.password_file):
        missing = "password_file" if link.user else "user"
        problems.append((missing, "link.user and link.password_file go together"))
    if link.access_control and not link.credentials_file:
        problems.append(("credentials_file", "link.access_control knows peers by their user "
                                             "name: set link.credentials_file"))
    for key in FILE_KEYS:
        problem = _file_problem(key, getattr(link, key))
        if problem:
            problems.append((key, problem))
    return problems


def _file_problem(key: str, path: str | None) -> str | None:
    """What keeps the file of ``key`` from serving: missing, unreadable, readable by every
    user though it holds a secret, or not what it should hold (what zenoh would only say
    when the session opens)."""
    if not path:
        return None
    try:
        info = os.stat(path)
    except OSError as e:
        return f"cannot read {path}: {e.strerror}"
    if not stat.S_ISREG(info.st_mode) or not os.access(path, os.R_OK):
        return f"cannot read {path}: not a readable file"
    # Windows (the Kinect v2 host) has ACLs, not these bits: its st_mode always says 0o666.
    if key in SECRET_KEYS and os.name == "posix" and info.st_mode & stat.S_IROTH:
        return f"{path} holds a secret and every user can read it (chmod o-r)"
    if info.st_size > MAX_FILE_BYTES:
        return f"{path}: {info.st_size} bytes, not a certificate, key or password file"
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        return f"cannot read {path}: {e}"
    expected = {"tls_ca": "-----BEGIN CERTIFICATE-----",
                "tls_certificate": "-----BEGIN CERTIFICATE-----",
                "tls_key": "PRIVATE KEY-----"}.get(key)
    if expected and expected not in text:
        return f"{path} holds no PEM {expected.strip('-').strip()}"
    lines = [line for line in text.splitlines() if line.strip()]
    if key == "password_file" and len(lines) != 1:
        return f"{path} must hold one line, the password"
    if key == "credentials_file":
        for n, line in enumerate(lines, 1):
            user, _, password = line.partition(":")
            if not user or not password:
                return f"{path}: line {n} is not user:password"
    return None
