"""The service's configuration: one TOML file, one dataclass per section (docs/configuration.md).

The file is found at ``--config PATH``, else ``$POPPY_COACH_CONFIG``, else
``/etc/poppy-coach/config.toml``; a missing default file means every default applies. Every
key has a default and a one-line description (the field's ``doc`` metadata), so that
``poppy-coach config`` prints the whole effective configuration as commented TOML that can be
read back unchanged. Validation names the file and the key of every fault, unknown keys too.

TOML has no null: a key documented as "empty = ..." takes ``""`` in the file and ``None``
in the dataclass. Relative paths are relative to the configuration file's directory.
"""

from __future__ import annotations

import copy
import dataclasses
import logging
import math
import os
import tomllib
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import tomli_w

from poppy_coach.errors import ConfigError
from poppy_coach.link_checks import ROLES, endpoint_problem, name_problem, security_problems
from poppy_coach.paths import file_stem_problem
from poppy_coach.phrases import LANGUAGES
from poppy_coach.records import pseudonym_problem

DEFAULT_PATH = Path("/etc/poppy-coach/config.toml")
ENV_VAR = "POPPY_COACH_CONFIG"
# Keys no longer read, still accepted (with a warning) so that a kept file stays valid.
RETIRED = {"service.watchdog": "the unit's WatchdogSec= decides whether the service pings "
                               "systemd's watchdog"}
log = logging.getLogger(__name__)


def _key(default: Any, doc: str, *, choices: tuple | None = None, minimum: float | None = None,
         maximum: float | None = None, path: bool = False,
         check: Callable[[Any], str | None] | None = None) -> Any:
    """A documented key; mutable defaults are copied per instance. ``check(value)`` says
    what is wrong with a value (None when it is right)."""
    meta = {"doc": doc, "choices": choices, "minimum": minimum, "maximum": maximum, "path": path,
            "check": check}
    if isinstance(default, (list, dict)):
        return field(default_factory=lambda: copy.deepcopy(default), metadata=meta)
    return field(default=default, metadata=meta)


@dataclass(frozen=True)
class ExerciseEntry:
    """One item of the programme."""
    exercise: str = _key("CTK", "exercise name (a shipped exercise such as CTK, ELK, RTK, "
                                "or one taught on this robot)", check=file_stem_problem)
    repetitions: int = _key(3, "how many repetitions the patient does", minimum=1, maximum=50)


@dataclass(frozen=True)
class RobotConfig:
    simulator: str | None = _key(None, 'empty = the real robot on its serial bus; "dummy" = '
                                       "pypot's simulator (no hardware)", choices=("dummy",))
    port: str | None = _key(None, "serial port of the motor bus (empty = found automatically)")
    wrist_motors: bool = _key(False, "the robot has the four KERAAL wrist motors "
                                     "(ids 45, 46, 55, 56)")
    speed: float = _key(1.0, "speed factor of the demonstrations (1 = as taught)",
                        minimum=0.1, maximum=4.0)
    after_play: str = _key("rest", 'after a demonstration: "rest" = go to the rest posture, '
                                   '"hold" = keep the last posture', choices=("rest", "hold"))
    rest_posture: dict[str, float] = _key({}, "rest posture, motor name -> angle in degrees "
                                              "(empty = the robot module's default)")
    teach_idle_stop: float = _key(10.0, "teach mode: seconds without motion that end the "
                                        "recording (a second press ends it at once)",
                                  minimum=1.0, maximum=600.0)


@dataclass(frozen=True)
class LinkConfig:
    mode: str = _key("peer", "zenoh mode", choices=("peer", "client"))
    connect: list[str] = _key([], 'zenoh endpoints to connect to, e.g. "tcp/192.168.1.10:7447"',
                              check=endpoint_problem)
    listen: list[str] = _key([], 'zenoh endpoints to listen on, e.g. "tcp/0.0.0.0:7447"',
                             check=endpoint_problem)
    scouting: bool = _key(False, "zenoh multicast scouting (off: explicit endpoints work on "
                                 "every network)")
    site: str = _key("clinic", "site name, the first part of every zenoh key",
                     check=name_problem)
    robot: str = _key("poppy", "robot name, the second part of every zenoh key",
                      check=name_problem)
    host_lease: float = _key(2.5, "seconds without the Kinect host's liveliness before it "
                                  "counts as gone", minimum=0.5, maximum=60.0)
    max_pace: float = _key(1.5, "seconds of capture time per second of wall clock above "
                                "which frames are not assessed (a flood or a replay too "
                                "fast is no person moving)", minimum=1.0, maximum=100.0)
    # Security (poppy_coach.link.security, checked by poppy_coach.link_checks;
    # scripts/install.sh sets them on the robot).
    tls_ca: str | None = _key(None, "CA certificate of the clinic's link: TLS on every "
                                    "endpoint, all tls/ (empty = no TLS)", path=True)
    tls_certificate: str | None = _key(None, "this node's certificate, signed by the CA "
                                             "(empty = none)", path=True)
    tls_key: str | None = _key(None, "this node's private key (empty = none)", path=True)
    tls_mutual: bool = _key(True, "mutual TLS: every peer presents a certificate of the CA "
                                  "(when tls_ca is set)")
    user: str | None = _key(None, "user name this node presents: host, remote or collector "
                                  "(empty = none)", choices=ROLES)
    password_file: str | None = _key(None, "file holding this node's password (empty = "
                                           "none)", path=True)
    credentials_file: str | None = _key(None, "the robot: user:password lines of the peers "
                                              "allowed in (empty = no authentication)",
                                        path=True)
    access_control: bool = _key(False, "the robot: each peer may only do its role's part "
                                       "(host: frames, remote: control, collector: read "
                                       "results)")


@dataclass(frozen=True)
class SessionConfig:
    programme: list[ExerciseEntry] = _key(
        [ExerciseEntry("CTK", 3), ExerciseEntry("ELK", 3), ExerciseEntry("RTK", 3)],
        "the exercises of a session, in order ([[session.programme]] tables)")
    language: str = _key("fr", "language the robot speaks to the patient", choices=LANGUAGES)
    patient: str = _key("patient", "patient pseudonym written in the records (never a name)",
                        check=pseudonym_problem)
    praise_threshold: float = _key(80.0, "a repetition scoring at least this (percent) is "
                                         "praised", minimum=0.0, maximum=100.0)
    replay_threshold: float = _key(30.0, "a repetition scoring below this (percent) makes "
                                         "the robot demonstrate again", minimum=0.0,
                                   maximum=100.0)
    same_error_replays: int = _key(3, "the same error this many times in a row makes the "
                                      "robot demonstrate again", minimum=1, maximum=20)
    patient_absent_after: float = _key(3.0, "seconds without a tracked body before the "
                                            "patient counts as gone (the session pauses)",
                                       minimum=0.5, maximum=60.0)
    patient_absent_timeout: float = _key(60.0, "seconds without the patient (or the sensor) "
                                               "before the session ends", minimum=1.0,
                                         maximum=3600.0)
    no_repetition_timeout: float = _key(180.0, "seconds of watching without a repetition "
                                               "before the session ends", minimum=10.0,
                                        maximum=3600.0)
    expert_demos: int = _key(4, "teach mode: the therapist's demonstrations a new exercise "
                                "is learned from", minimum=3, maximum=5)


@dataclass(frozen=True)
class VoiceConfig:
    engine: str = _key("espeak-ng", 'speech engine: "espeak-ng", or "none" to log the '
                                    "sentences only", choices=("espeak-ng", "none"))
    language: str = _key("", "espeak-ng voice, e.g. fr-fr, en-gb, mb-fr4 (empty = the "
                             "default voice of session.language)")
    rate: int = _key(135, "words per minute (130-140 is clear for elderly listeners)",
                     minimum=80, maximum=450)
    volume: int = _key(100, "espeak-ng amplitude, 0-200", minimum=0, maximum=200)
    wav_dir: str | None = _key(None, "write each sentence to a WAV file in this directory "
                                     "instead of the audio device (empty = speak aloud)",
                               path=True)


@dataclass(frozen=True)
class ButtonConfig:
    pin: int = _key(17, "GPIO pin (BCM number) of the push button, wired to ground",
                    minimum=0, maximum=53)
    pull_up: bool = _key(True, "use the internal pull-up (button between pin and ground)")
    long_press: float = _key(2.0, "seconds held for a long press (teach mode)",
                             minimum=0.2, maximum=30.0)
    very_long_press: float = _key(5.0, "seconds held for a very long press (stop "
                                       "everything)", minimum=0.5, maximum=60.0)
    remote: bool = _key(True, "accept start/stop/teach on the zenoh key "
                              "poppy-coach/<site>/<robot>/control")


@dataclass(frozen=True)
class RecordsConfig:
    data_dir: str = _key("/var/lib/poppy-coach", "directory of the session records and "
                                                 "reports", path=True)
    publish: bool = _key(True, "also publish each repetition's result on zenoh")


@dataclass(frozen=True)
class ServiceConfig:
    log_level: str = _key("INFO", "logging level", choices=("DEBUG", "INFO", "WARNING", "ERROR"))


@dataclass(frozen=True)
class Config:
    robot: RobotConfig = field(default_factory=RobotConfig)
    link: LinkConfig = field(default_factory=LinkConfig)
    session: SessionConfig = field(default_factory=SessionConfig)
    voice: VoiceConfig = field(default_factory=VoiceConfig)
    button: ButtonConfig = field(default_factory=ButtonConfig)
    records: RecordsConfig = field(default_factory=RecordsConfig)
    service: ServiceConfig = field(default_factory=ServiceConfig)
    source: str | None = field(default=None, compare=False)  # the file read, if any


_HINTS = {cls: typing.get_type_hints(cls) for cls in
          (ExerciseEntry, RobotConfig, LinkConfig, SessionConfig, VoiceConfig, ButtonConfig,
           RecordsConfig, ServiceConfig, Config)}
# Section name -> its dataclass, in file order.
SECTIONS: dict[str, type] = {f.name: _HINTS[Config][f.name] for f in dataclasses.fields(Config)
                             if f.name != "source"}


def config_path(cli_path: str | os.PathLike | None = None) -> tuple[Path, bool]:
    """The file to read and whether it was asked for explicitly (then it must exist)."""
    if cli_path:
        return Path(cli_path), True
    if os.environ.get(ENV_VAR):
        return Path(os.environ[ENV_VAR]), True
    return DEFAULT_PATH, False


def load_config(cli_path: str | os.PathLike | None = None) -> Config:
    """The effective configuration; raises the ConfigError of the first bad key."""
    config, errors = read_config(cli_path)
    if errors:
        raise errors[0]
    return config


def config_errors(cli_path: str | os.PathLike | None = None) -> list[ConfigError]:
    """Every fault of the configuration file, one per bad key (empty when it is valid)."""
    return read_config(cli_path)[1]


def read_config(cli_path: str | os.PathLike | None = None
                ) -> tuple[Config, list[ConfigError]]:
    """The configuration (faulty keys at their defaults) and every fault, read once."""
    path, explicit = config_path(cli_path)
    if not path.exists():
        if explicit:
            return Config(), [ConfigError(path, "configuration file not found")]
        return Config(), []
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as e:
        return Config(), [ConfigError(path, f"cannot read: {e}")]
    except tomllib.TOMLDecodeError as e:
        return Config(), [ConfigError(path, f"invalid TOML: {e}")]
    return parse_config(data, path)


def parse_config(data: dict, path: str | os.PathLike | None = None
                 ) -> tuple[Config, list[ConfigError]]:
    """A Config from parsed TOML; faulty keys keep their defaults and are reported."""
    errors: list[ConfigError] = []
    base = Path(path).resolve().parent if path else Path.cwd()
    sections = {}
    for name, value in data.items():
        if name not in SECTIONS:
            errors.append(ConfigError(path, f"unknown section (known: {', '.join(SECTIONS)})",
                                      where=f"[{name}]"))
        elif not isinstance(value, dict):
            errors.append(ConfigError(path, "must be a table", where=f"[{name}]"))
        else:
            sections[name] = _build(SECTIONS[name], value, name, path, base, errors)
    config = Config(**sections, source=None if path is None else str(path))
    if not config.session.programme:
        errors.append(ConfigError(path, "needs at least one exercise",
                                  where="key session.programme"))
    errors.extend(ConfigError(path, message, where=f"key link.{key}")
                  for key, message in security_problems(config.link))
    button = config.button
    if button.very_long_press <= button.long_press:
        errors.append(ConfigError(path, f"must be longer than button.long_press "
                                        f"({button.long_press} s)",
                                  where="key button.very_long_press"))
    return config, errors


def _build(cls: type, table: dict, prefix: str, path: Any, base: Path,
           errors: list[ConfigError]) -> Any:
    fields = {f.name: f for f in dataclasses.fields(cls)}
    values = {}
    for key, raw in table.items():
        if f"{prefix}.{key}" in RETIRED:
            log.warning("%s: key %s.%s is no longer read (%s): delete it", path, prefix, key,
                        RETIRED[f"{prefix}.{key}"])
            continue
        if key not in fields:
            errors.append(ConfigError(path, f"unknown key (known: {', '.join(fields)})",
                                      where=f"key {prefix}.{key}"))
            continue
        try:
            values[key] = _convert(_HINTS[cls][key], fields[key].metadata, raw,
                                   f"{prefix}.{key}", path, base, errors)
        except ConfigError as e:
            errors.append(e)
    return cls(**values)


def _convert(hint: Any, meta: Any, raw: Any, name: str, path: Any, base: Path,
             errors: list[ConfigError]) -> Any:
    """Check the value of key ``name`` against its type hint and metadata; return it."""
    def fail(message: str) -> ConfigError:
        return ConfigError(path, message, where=f"key {name}")

    optional = isinstance(hint, types.UnionType) and type(None) in typing.get_args(hint)
    if optional:
        if raw == "":
            return None
        hint = next(a for a in typing.get_args(hint) if a is not type(None))
    origin = typing.get_origin(hint)
    if origin is list:
        (item,) = typing.get_args(hint)
        if not isinstance(raw, list):
            raise fail("must be a list")
        if dataclasses.is_dataclass(item):
            out = []
            for i, entry in enumerate(raw):
                if not isinstance(entry, dict):
                    raise fail(f"item {i + 1} must be a table")
                out.append(_build(item, entry, f"{name}[{i + 1}]", path, base, errors))
            return out
        # a list's check applies to each item
        return [_convert(item, {"check": meta.get("check")}, v, f"{name}[{i + 1}]", path, base,
                         errors) for i, v in enumerate(raw)]
    if origin is dict:
        _, value_type = typing.get_args(hint)
        if not isinstance(raw, dict):
            raise fail("must be a table")
        return {k: _convert(value_type, {}, v, f"{name}.{k}", path, base, errors)
                for k, v in raw.items()}
    if hint is bool:
        if not isinstance(raw, bool):
            raise fail(f"must be true or false, not {raw!r}")
        value = raw
    elif hint in (int, float):
        # bool is an int in Python but never a number in a configuration file.
        ok = isinstance(raw, int) if hint is int else isinstance(raw, (int, float))
        if isinstance(raw, bool) or not ok:
            raise fail(f"must be {'an integer' if hint is int else 'a number'}, not {raw!r}")
        value = hint(raw)
        if not math.isfinite(value):  # nan and inf are TOML floats; no key can take them
            raise fail(f"must be a finite number, not {raw!r}")
        if meta.get("minimum") is not None and value < meta["minimum"]:
            raise fail(f"must be at least {meta['minimum']}, not {raw!r}")
        if meta.get("maximum") is not None and value > meta["maximum"]:
            raise fail(f"must be at most {meta['maximum']}, not {raw!r}")
    elif hint is str:
        if not isinstance(raw, str):
            raise fail(f"must be a string, not {raw!r}")
        value = raw
        if meta.get("path"):
            value = str(base / Path(raw).expanduser())
    else:  # pragma: no cover - a type added to a section without support here
        raise TypeError(f"unsupported configuration type {hint!r}")
    choices = meta.get("choices")
    if choices and value not in choices:
        allowed = ", ".join(repr(c) for c in choices)
        if optional:
            allowed = '"" or ' + allowed
        raise fail(f"must be one of {allowed}, not {raw!r}")
    problem = meta.get("check") and meta["check"](value)
    if problem:
        raise fail(f"{problem}, not {raw!r}")
    return value


def dumps_config(config: Config) -> str:
    """The configuration as commented TOML (every key with its description and default)."""
    lines = [f"# poppy-coach configuration (read from {config.source or 'defaults only'})", ""]
    for name in SECTIONS:
        section = getattr(config, name)
        tables = {}
        lines.append(f"[{name}]")
        for f in dataclasses.fields(section):
            value = getattr(section, f.name)
            if isinstance(value, list) and value and dataclasses.is_dataclass(value[0]):
                tables[f.name] = (f, value)
                continue
            lines.append(f"# {f.metadata['doc']} (default: {_toml_value(_default(f))})")
            lines.append(f"{f.name} = {_toml_value(value)}")
        for key, (f, entries) in tables.items():
            lines.append(f"# {f.metadata['doc']}; default: "
                         + ", ".join(f"{e.exercise} x{e.repetitions}" for e in _default(f)))
            for entry in entries:
                lines.append(f"[[{name}.{key}]]")
                for sub in dataclasses.fields(entry):
                    lines.append(f"{sub.name} = {_toml_value(getattr(entry, sub.name))}")
        lines.append("")
    return "\n".join(lines)


def _default(f: dataclasses.Field) -> Any:
    return f.default_factory() if f.default is dataclasses.MISSING else f.default


def _toml_value(value: Any) -> str:
    """One value in TOML syntax (None is written as the empty string, its TOML spelling)."""
    if value is None:
        return '""'
    if isinstance(value, dict):  # tomli-w would write a sub-table; an inline one reads better
        return "{" + ", ".join(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in value.items()) + "}"
    # tomli-w formats a value exactly as TOML wants it (strings escaped, floats kept).
    return tomli_w.dumps({"v": value}).split("=", 1)[1].strip()


def _toml_key(key: str) -> str:
    return tomli_w.dumps({key: 0}).rsplit("=", 1)[0].strip()
