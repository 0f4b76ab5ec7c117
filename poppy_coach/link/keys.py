"""The project's zenoh key expressions: every key is ``poppy-coach/<site>/<robot>/...``.

Namespacing by site and robot lets several robots share a network (or a clinic's router)
without hearing each other. This module does not import zenoh: the button, the results
publisher and the remote control use it too.
"""

from __future__ import annotations

from poppy_coach.errors import ConfigError
from poppy_coach.link_checks import name_problem

PREFIX = "poppy-coach"


def robot_key(site: str, robot: str, *parts: str) -> str:
    """``poppy-coach/<site>/<robot>/<parts...>``; a bad name is a ConfigError on its key."""
    for what, value in (("site", site), ("robot", robot)):
        problem = name_problem(value)
        if problem:
            raise ConfigError(None, f"{what} {value!r} {problem}", where=f"link.{what}")
    return "/".join((PREFIX, site, robot) + parts)


def skeleton_key(site: str, robot: str) -> str:
    """Where the host publishes skeleton frames."""
    return robot_key(site, robot, "skeleton")


def host_token_key(site: str, robot: str, host_id: str) -> str:
    """The liveliness token of one host process (``host_id``: its zenoh session id)."""
    return robot_key(site, robot, "host", host_id)


def host_token_pattern(site: str, robot: str) -> str:
    """Matches the liveliness tokens of every host of this robot."""
    return robot_key(site, robot, "host", "*")


def control_key(site: str, robot: str) -> str:
    """Where a remote control publishes "start", "stop" or "teach"."""
    return robot_key(site, robot, "control")


def results_prefix(site: str, robot: str) -> str:
    """Under which the robot publishes its results (``<prefix>/<session>/<n>``)."""
    return robot_key(site, robot, "results")


def health_key(site: str, robot: str) -> str:
    """Where the robot publishes its health (state, link, temperatures) every few seconds."""
    return robot_key(site, robot, "health")
