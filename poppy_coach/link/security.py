"""Zenoh's own security on the link: TLS, user/password authentication, the robot's ACL.

The robot listens on ``tls/`` endpoints only (plain ``tcp/`` is refused by zenoh's protocol
list), with its certificate signed by the clinic's CA; with ``tls_mutual`` every peer must
present a certificate of that CA too. Each peer then authenticates with a user name and
password (zenoh's ``usrpwd``, checked against ``credentials_file`` on the robot), and the
robot's access-control list, default deny, lets each role do one thing:

    host       publish skeleton frames and its liveliness token
    remote     publish start / stop / teach on the control key
    collector  subscribe to the results

A role is a user name, and with mutual TLS also a certificate common name: both must match.
This module builds zenoh's configuration; the ``[link]`` keys are checked by
``poppy_coach.link_checks``. It does not import zenoh.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

from poppy_coach.errors import ConfigError
from poppy_coach.link.keys import (PREFIX, control_key, health_key, host_token_pattern,
                                   results_prefix, skeleton_key)
from poppy_coach.link_checks import ROLES, SecureLink, security_problems

__all__ = ["access_control", "apply_security"]

log = logging.getLogger(__name__)


def access_control(site: str, robot: str, *, mutual: bool) -> dict[str, Any]:
    """The robot's zenoh ``access_control`` section: default deny; each role's messages.
    A role is its user name, and with ``mutual`` TLS also its certificate's common name.

    Declarations must flow both ways: a publisher's puts reach the robot only once the
    robot's subscriber has been declared to it (egress), and the robot's results reach a
    collector only once its subscriber has been declared to the robot (ingress).
    """
    skeleton, control = skeleton_key(site, robot), control_key(site, robot)
    tokens, results = host_token_pattern(site, robot), results_prefix(site, robot) + "/**"
    health = health_key(site, robot)
    rules = [
        _rule("host-publishes-frames", ["put"], "ingress", [skeleton]),
        _rule("host-sees-frame-subscriber", ["declare_subscriber"], "egress", [skeleton]),
        _rule("host-liveliness", ["liveliness_token", "reply"], "ingress", [tokens]),
        _rule("host-liveliness-interest", ["declare_liveliness_subscriber",
                                           "liveliness_query"], "egress", [tokens]),
        _rule("remote-publishes-control", ["put"], "ingress", [control]),
        _rule("remote-sees-control-subscriber", ["declare_subscriber"], "egress", [control]),
        # A clinic's storage subscribes to every robot's results (results_publisher.py).
        _rule("collector-subscribes-results", ["declare_subscriber"], "ingress",
              [results, "/".join((PREFIX, "*", "*", "results", "**"))]),
        _rule("collector-reads-results", ["put"], "egress", [results]),
        # The robot's health (session/health.py) is the clinic's to watch, as the results.
        _rule("collector-subscribes-health", ["declare_subscriber"], "ingress", [health]),
        _rule("collector-reads-health", ["put"], "egress", [health]),
    ]
    # Each rule's id starts with the role it is for: one policy per role gathers them.
    policies = [{"id": role, "subjects": [role],
                 "rules": [r["id"] for r in rules if r["id"].startswith(role + "-")]}
                for role in ROLES]
    subjects = [{"id": role, "usernames": [role]} | ({"cert_common_names": [role]} if mutual
                                                     else {}) for role in ROLES]
    return {"enabled": True, "default_permission": "deny", "rules": rules,
            "subjects": subjects, "policies": policies}


def _rule(rule_id: str, messages: list[str], flow: str, keys: list[str]) -> dict[str, Any]:
    return {"id": rule_id, "messages": messages, "flows": [flow], "permission": "allow",
            "key_exprs": keys}


def apply_security(config: Any, link: SecureLink) -> None:
    """Add the TLS, authentication and access-control settings of ``link`` to the
    ``zenoh.Config`` ``config``; a fault is a ConfigError naming its key."""
    problems = security_problems(link)
    if problems:
        key, message = problems[0]
        raise ConfigError(None, message, where=f"key link.{key}")
    if link.tls_ca:
        tls: dict[str, Any] = {"root_ca_certificate": link.tls_ca,
                               "enable_mtls": bool(link.tls_mutual)}
        if link.tls_certificate:
            tls.update(listen_certificate=link.tls_certificate, listen_private_key=link.tls_key)
            if link.tls_mutual:
                tls.update(connect_certificate=link.tls_certificate,
                           connect_private_key=link.tls_key)
        config.insert_json5("transport/link/tls", json.dumps(tls))
        config.insert_json5("transport/link/protocols", json.dumps(["tls"]))
    usrpwd: dict[str, str] = {}
    if link.user:
        usrpwd.update(user=link.user, password=_password(link.password_file))
    if link.credentials_file:
        usrpwd["dictionary_file"] = link.credentials_file
    if usrpwd:
        config.insert_json5("transport/auth/usrpwd", json.dumps(usrpwd))
    if link.access_control:
        acl = access_control(link.site, link.robot, mutual=bool(link.tls_ca and link.tls_mutual))
        config.insert_json5("access_control", json.dumps(acl))
    exposed = [e for e in link.listen if not _loopback(e)]
    if exposed and not (link.credentials_file and link.access_control):
        log.warning("link: listening on %s with no authentication or access control: any "
                    "peer on the network can publish and read (docs/link.md, Security)",
                    ", ".join(exposed))


def _loopback(endpoint: str) -> bool:
    """Whether ``endpoint`` (``proto/address:port``) listens on this machine only."""
    address = endpoint.split("/", 1)[-1].rsplit(":", 1)[0].strip("[]")
    return address in ("127.0.0.1", "::1", "localhost")


def _password(path: str | None) -> str:
    """The password in ``path`` (security_problems has checked the file)."""
    return Path(str(path)).read_text(encoding="utf-8").strip()
