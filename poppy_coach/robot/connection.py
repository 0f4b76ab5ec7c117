"""Open the robot: the real Poppy Torso on its serial bus, or pypot's dummy simulator.

Both are built from poppy-torso's own pypot configuration (optionally with the four wrist
motors of the KERAAL robot) by ``pypot.robot.config.from_config``. We do not go through
``PoppyTorso(...)``: its setup builds ikpy chains (broken under numpy 2) and primitives we
do not use, and retries the bus ten times with no say on the delay or the message.
"""

from __future__ import annotations

import copy
import importlib.util
import json
import logging
import os
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from poppy_coach.robot.parts import WRIST_IDS
from poppy_coach.robot.robot import Robot, RobotError
from poppy_coach.robot.safety import (GLITCH_AT, STOP_AT, WARN_AT, SafetyMonitor,
                                      install_error_handler)

log = logging.getLogger(__name__)

SIMULATORS = ("dummy",)

# The KERAAL robot's wrists (not in any public configuration): assumed AX-12 motors, direct,
# without offset, free over +-95 degrees (the demonstrations use 0..90). Check on the robot.
_WRIST_MOTOR = {"type": "AX-12", "orientation": "direct", "offset": 0.0,
                "angle_limit": [-95.0, 95.0]}


def poppy_torso_dir() -> Path | None:
    """poppy-torso's package directory, None if it is not installed. Found, not imported:
    importing poppy_torso builds its creature (ikpy, sympy, the pypot servers), 1 s and 40 MB
    of the service's start-up for one JSON file."""
    spec = importlib.util.find_spec("poppy_torso")
    if spec is None or not spec.submodule_search_locations:
        return None
    return Path(list(spec.submodule_search_locations)[0])


def torso_config(wrists: bool = False, port: str = "auto",
                 config_path: str | os.PathLike | None = None) -> dict[str, Any]:
    """The pypot configuration: poppy-torso's (or ``config_path``), plus the wrists."""
    if config_path is None:
        directory = poppy_torso_dir()
        if directory is None:
            raise RobotError("poppy-torso is not installed (pip install poppy-torso)")
        config_path = directory / "configuration" / "poppy_torso.json"
    config = json.loads(Path(config_path).read_text(encoding="utf-8"))
    if wrists:
        config["motorgroups"]["l_wrist"] = ["l_wrist_y", "l_wrist_x"]
        config["motorgroups"]["r_wrist"] = ["r_wrist_y", "r_wrist_x"]
        for name, motor_id in WRIST_IDS.items():
            config["motors"][name] = {**_WRIST_MOTOR, "id": motor_id}
        controller = next(iter(config["controllers"].values()))
        controller["attached_motors"] += ["l_wrist", "r_wrist"]
    for controller in config["controllers"].values():
        controller["port"] = port
    return config


def motor_limits(config: Mapping[str, Any]) -> dict[str, tuple[float, float]]:
    """{motor: (lo, hi)} of a pypot configuration, in degrees as moves store them (pypot's
    present_position): a configuration's ``angle_limit`` is in the motor's raw degrees, which
    pypot reads as (raw if direct else -raw) - offset; so poppy-torso's left elbow, raw
    [-140, 0] with offset -90, is [-50, 90]. Without opening a robot (the KERAAL import)."""
    limits = {}
    for name, motor in config["motors"].items():
        sign = 1.0 if motor["orientation"] == "direct" else -1.0
        ends = [sign * float(raw) - float(motor["offset"]) for raw in motor["angle_limit"]]
        limits[name] = (min(ends), max(ends))
    return limits


def open_robot(simulator: str | None = None, *,
               port: str = "auto", wrists: bool = False,
               config_path: str | os.PathLike | None = None,
               retries: int = 3, retry_delay: float = 2.0,
               rest_posture: Mapping[str, float] | None = None,
               approach_speed: float = 30.0, rate: float = 50.0,
               monitor: bool = True, monitor_period: float = 1.0,
               on_warning: Callable[[str, float], None] | None = None,
               on_stop: Callable[[str], None] | None = None,
               warn_at: float = WARN_AT, stop_at: float = STOP_AT,
               glitch_at: float = GLITCH_AT) -> Robot:
    """Open the robot and start its safety monitor.

    :param simulator: None for the real robot, ``"dummy"`` for pypot's dummy simulator.
    :param port: serial port of the motor bus (``"auto"``: pypot finds it from the ids).
    :param wrists: add the KERAAL robot's wrist motors (ids 45, 46, 55, 56).
    :param config_path: a pypot JSON configuration to use instead of poppy-torso's.
    :param retries: attempts to open the bus (start-up fails intermittently) ...
    :param retry_delay: ... with this many seconds between them.
    :param rest_posture, approach_speed, rate: see :class:`Robot`.
    :param monitor: start a :class:`SafetyMonitor` (``robot.safety``) with ``monitor_period``,
        ``on_warning``, ``on_stop`` and the thresholds ``warn_at``, ``stop_at``, ``glitch_at``.
    :raises RobotError: the bus cannot be opened (names the port and the missing motor ids)
        or another process holds the serial port.
    """
    if simulator is not None and simulator not in SIMULATORS:
        raise ValueError(f"unknown simulator {simulator!r} (choose from {', '.join(SIMULATORS)})")
    config = torso_config(wrists, port, config_path)
    if simulator == "dummy":
        pypot_robot = _open_dummy(config)
    else:
        pypot_robot = _open_bus(config, port, retries, retry_delay)
    try:
        robot = Robot(pypot_robot, simulated=simulator is not None, rest_posture=rest_posture,
                      approach_speed=approach_speed, rate=rate, port=None if simulator else port)
    except BaseException:  # a bad rest posture: release the bus (and pypot's threads)
        pypot_robot.close()
        raise
    install_error_handler(robot)
    if monitor:
        SafetyMonitor(robot, on_warning, on_stop, warn_at=warn_at, stop_at=stop_at,
                      glitch_at=glitch_at, period=monitor_period).start()
    log.info("robot open (%s): %d motors", simulator or "real", len(robot.motors))
    return robot


def _open_dummy(config: dict[str, Any]) -> Any:
    from pypot.robot.config import from_config
    robot = from_config(config, use_dummy_io=True)
    # pypot's dummy starts with raw positions at 0, i.e. at minus each motor's offset (the
    # arms half raised); start it still at Poppy's zero posture instead, stiff.
    for m in robot.motors:
        m.goal_position = 0.0
        m.__dict__["present_position"] = m.__dict__["goal_position"]
        m.compliant = False
    return robot


def _open_bus(config: dict[str, Any], port: str, retries: int, retry_delay: float) -> Any:
    from pypot.robot.config import from_config
    ports = [port] if port != "auto" else _serial_ports()
    for p in ports:
        holder = port_holder(p)
        if holder:
            raise RobotError(f"serial port {p} is held by {holder}: stop it first (e.g. "
                             f"'sudo systemctl stop puppet-master' for poppy-services)")
    last: Exception | None = None
    for attempt in range(1, max(1, retries) + 1):
        try:
            return from_config(copy.deepcopy(config), strict=True)
        except Exception as e:  # pypot raises DxlError, IndexError, ValueError, OSError...
            last = e
            log.warning("opening the robot, attempt %d/%d: %s", attempt, retries, e)
            if attempt < retries:
                time.sleep(retry_delay)
    ids = sorted(m["id"] for m in config["motors"].values())
    raise RobotError(f"could not open the robot on port {port} (motor ids {ids}) after "
                     f"{retries} attempts: {last}")


def _serial_ports() -> list[str]:
    try:
        from pypot.dynamixel import get_available_ports
        return list(get_available_ports())
    except Exception as e:
        log.warning("cannot list serial ports: %s", e)
        return []


def port_holder(port: str, proc: str | os.PathLike = "/proc") -> str | None:
    """'name (pid N)' of another process that has ``port`` open, or None (Linux /proc)."""
    try:
        target = os.path.realpath(port)
    except OSError:
        return None
    me = os.getpid()
    for entry in Path(proc).iterdir():
        if not entry.name.isdigit() or int(entry.name) == me:
            continue
        try:
            fds = list((entry / "fd").iterdir())
        except OSError:  # not ours to look at, or gone
            continue
        for fd in fds:
            try:
                if os.path.realpath(fd) == target:
                    cmd = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(
                        errors="replace").strip()
                    return f"{cmd or entry.name} (pid {entry.name})"
            except OSError:
                continue
    return None
