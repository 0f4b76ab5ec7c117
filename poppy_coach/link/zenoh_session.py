"""Zenoh sessions from the link configuration.

Peer mode with explicit endpoints and multicast scouting off by default: it works on any
network (clinic Wi-Fi often blocks multicast) and nothing answers that was not asked for.
"""

from __future__ import annotations

import json
import socket

import zenoh

from poppy_coach.config import LinkConfig
from poppy_coach.errors import ConfigError, TransientError
from poppy_coach.link.security import apply_security
from poppy_coach.link_checks import endpoint_problem

__all__ = ["LinkUnavailable", "free_tcp_port", "loopback_link", "open_session", "zenoh_config"]


def zenoh_config(link: LinkConfig, *, lease: float | None = None) -> zenoh.Config:
    """The zenoh configuration of ``link``, its TLS, authentication and access control
    included (``poppy_coach.link.security``); ``lease`` (s) is how soon peers notice this
    session frozen (zenoh's default is 10 s; the Kinect host uses link.host_lease)."""
    config = zenoh.Config()
    config.insert_json5("mode", json.dumps(link.mode))
    config.insert_json5("connect/endpoints", json.dumps(list(link.connect)))
    config.insert_json5("listen/endpoints", json.dumps(list(link.listen)))
    config.insert_json5("scouting/multicast/enabled", json.dumps(bool(link.scouting)))
    if lease is not None:
        config.insert_json5("transport/link/tx/lease", str(int(lease * 1000)))
    apply_security(config, link)
    return config


class LinkUnavailable(TransientError):
    """The zenoh session could not open (address in use, interface not up yet): worth a
    retry, unlike a bad endpoint (a ConfigError)."""


def open_session(link: LinkConfig, *, lease: float | None = None) -> zenoh.Session:
    """Open a zenoh session; the caller closes it (``session.close()``).

    :raises ConfigError: an endpoint that cannot be one (named; the command exits 2).
    :raises LinkUnavailable: zenoh failed to open it all the same (the command exits 1).
    """
    for kind, endpoints in (("link.listen", link.listen), ("link.connect", link.connect)):
        for endpoint in endpoints:
            problem = endpoint_problem(endpoint)
            if problem:
                raise ConfigError(None, f"endpoint {endpoint!r}: {problem}", where=kind)
    try:
        return zenoh.open(zenoh_config(link, lease=lease))
    except zenoh.ZError as e:
        where = ", ".join(list(link.listen) + list(link.connect)) or "no endpoint"
        raise LinkUnavailable(f"cannot open the zenoh session ({where}): {e}") from None


def free_tcp_port() -> int:
    """A TCP port on 127.0.0.1 free at the time of the call (for tests and benchmarks)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def loopback_link(port: int, *, listen: bool, site: str = "test", robot: str = "poppy"
                  ) -> LinkConfig:
    """A peer on tcp/127.0.0.1:port that listens there (``listen``) or connects to it."""
    endpoint = [f"tcp/127.0.0.1:{port}"]
    return LinkConfig(mode="peer", connect=[] if listen else endpoint,
                      listen=endpoint if listen else [], scouting=False, site=site, robot=robot)
