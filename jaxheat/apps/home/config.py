"""The home service's configuration: one TOML file, read with the standard library's
``tomllib`` and validated so that every error names its key (``[safety] max_temp_c must be
in (40, 95) degC, got 120``). See the README's "Run it in your home" for a full example.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import tomllib
from pathlib import Path
from typing import Any

from jaxheat.apps.home.controllers import home_controller, home_controller_names, lacking

CONTROLLERS = home_controller_names()
MODES = ("eco", "performance", "off")  # Home Assistant's water_heater modes: jaxheat's control, the thermostat, off


log = logging.getLogger("jaxheat.control")


class ConfigError(ValueError):
    """A bad key of the service's TOML file (the message names it)."""


@dataclasses.dataclass(frozen=True)
class MqttConfig:
    host: str = "localhost"
    port: int = 1883
    username: str | None = None
    password: str | None = None
    tls: bool = False
    ca_file: str | None = None
    client_id: str = "jaxheat-control"
    base_topic: str = "jaxheat/tank"  # the service's own topics: availability, state, commands, sensors
    discovery_prefix: str = "homeassistant"
    keepalive_s: int = 30


@dataclasses.dataclass(frozen=True)
class Topics:
    temperature: str = "home/tank/temperature"  # in: the tank's temperature, degC (a number or {"temperature": x})
    relay: str = "home/tank/relay/set"  # out: "ON" / "OFF"
    litres: str | None = None  # in: litres drawn since the last reading (a flow sensor), optional
    power: str | None = None  # in: the heater's power, W, optional (logged)
    price: str | None = None  # in: the price now, currency per kWh, optional


@dataclasses.dataclass(frozen=True)
class ReadyBy:
    time: str  # "HH:MM", local time of day
    target_c: float

    @property
    def seconds(self) -> int:
        hours, minutes = self.time.split(":")
        return int(hours) * 3600 + int(minutes) * 60


@dataclasses.dataclass(frozen=True)
class Safety:
    max_temp_c: float = 75.0  # hard cut: off at or above it, whatever decides
    min_on_s: float = 240.0  # the relay stays on at least this long once switched on (but the hard cut)
    min_off_s: float = 240.0  # and off at least this long once switched off
    stale_steps: int = 3  # no valid reading for this many steps of dt: the thermostat fallback
    max_rise_c: float = (
        10.0  # a reading more than this above the last in a step: implausible (no element heats so fast)
    )
    max_fall_c: float = 40.0  # more than this below: implausible (a draw does cool a sensor fast, so this is wide)
    fallback_low_c: float = 50.0  # the fallback thermostat: on below this
    fallback_high_c: float = 60.0  # off above this
    fallback_max_age_s: float = 3600.0  # without a valid reading: on only if the last one is at most this old
    fallback_margin_c: float = 5.0  # ... and below max_temp_c less this


@dataclasses.dataclass(frozen=True)
class ServiceConfig:
    mqtt: MqttConfig
    topics: Topics
    controller: str  # one of CONTROLLERS
    policy: str | None  # policy.npz of `jaxheat export` (controller "policy")
    tank: str | None  # tank.json of `jaxheat identify`: the constants latest-start and "tank" policies use
    dt_s: float
    schedule: tuple[ReadyBy, ...]
    safety: Safety
    state_dir: str  # state.json (resumed on restart) and trace.csv (the identify format)
    name: str = "Hot water tank"
    min_temp_c: float = 40.0  # the entity's setpoint range in Home Assistant
    max_setpoint_c: float = 70.0
    command_expiry_s: float = 0.0  # 0: 3 steps of dt
    prices_file: str | None = None  # a CSV of day-ahead prices (time HH:MM, price), optional
    allow_outside_domain: bool = False  # run a policy on a tank outside what it was trained on (jaxheat.policy.domain)
    comfort_scale: float = 1.0  # causal-optimum: it plans with the tank's comfort weights times this

    @property
    def expiry_s(self) -> float:
        return self.command_expiry_s or 3 * self.dt_s


def _take(table: dict, section: str, name: str, kind, default=dataclasses.MISSING, lo=None, hi=None):
    key = f"[{section}] {name}" if section else name
    if name not in table:
        if default is dataclasses.MISSING:
            raise ConfigError(f"{key} is required")
        return default
    value = table.pop(name)
    if kind is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{key} must be true or false, got {value!r}")
        return value
    if kind is str:
        if not isinstance(value, str) or not value:
            raise ConfigError(f"{key} must be a non-empty string, got {value!r}")
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(f"{key} must be a number{_range(lo, hi)}, got {value!r}")
    if kind is int and value != int(value):
        raise ConfigError(f"{key} must be a whole number{_range(lo, hi)}, got {value!r}")
    if lo is not None and (value <= lo[0] if lo[1] else value < lo[0]):
        raise ConfigError(f"{key} must be{_range(lo, hi)}, got {value!r}")
    if hi is not None and value > hi:
        raise ConfigError(f"{key} must be{_range(lo, hi)}, got {value!r}")
    return kind(value)


def _range(lo, hi) -> str:
    if lo is None and hi is None:
        return ""
    if hi is None:
        return f" {'>' if lo[1] else '>='} {lo[0]:g}"
    return f" in {'(' if lo[1] else '['}{lo[0]:g}, {hi:g}]"


MAX_TOPIC_BYTES = 65535  # MQTT's limit on a topic name (UTF-8)


def check_topic(key: str, topic: str) -> str:
    """A topic the service publishes to or matches exactly: no wildcard (``+``, ``#``), no
    NUL, not reserved (``$``), at most 65535 bytes of UTF-8 (MQTT 3.1.1, section 4.7)."""
    if "+" in topic or "#" in topic:
        raise ConfigError(f"{key} must be a topic without the wildcards + and #, got {topic!r}")
    if "\x00" in topic:
        raise ConfigError(f"{key} must not hold a NUL character, got {topic!r}")
    if topic.startswith("$"):
        raise ConfigError(f"{key} must not start with $ (the broker's own topics), got {topic!r}")
    if len(topic.encode("utf-8")) > MAX_TOPIC_BYTES:
        raise ConfigError(f"{key} must be at most {MAX_TOPIC_BYTES} bytes of UTF-8 (MQTT's limit), got {len(topic)}")
    return topic


def _section(data: dict, name: str) -> dict:
    table = data.pop(name, {})
    if not isinstance(table, dict):
        raise ConfigError(f"[{name}] must be a table")
    return dict(table)


def _no_rest(table: dict, section: str) -> None:
    if table:
        raise ConfigError(
            f"unknown key(s) in [{section}]: {sorted(table)}"
            if section
            else f"unknown key(s) or table(s): {sorted(table)}"
        )


def parse_config(data: dict[str, Any], base_dir: Path = Path(".")) -> ServiceConfig:
    """A validated :class:`ServiceConfig` from a TOML document's tables; relative paths are
    read from ``base_dir`` (the config file's folder)."""
    data = dict(data)
    mqtt_table = _section(data, "mqtt")
    mqtt = MqttConfig(
        host=_take(mqtt_table, "mqtt", "host", str, "localhost"),
        port=_take(mqtt_table, "mqtt", "port", int, 1883, (1, False), 65535),
        username=_take(mqtt_table, "mqtt", "username", str, None),
        password=_take(mqtt_table, "mqtt", "password", str, None),
        tls=_take(mqtt_table, "mqtt", "tls", bool, False),
        ca_file=_take(mqtt_table, "mqtt", "ca_file", str, None),
        client_id=_take(mqtt_table, "mqtt", "client_id", str, "jaxheat-control"),
        base_topic=_take(mqtt_table, "mqtt", "base_topic", str, "jaxheat/tank").rstrip("/"),
        discovery_prefix=_take(mqtt_table, "mqtt", "discovery_prefix", str, "homeassistant").rstrip("/"),
        keepalive_s=_take(mqtt_table, "mqtt", "keepalive_s", int, 30, (5, False), 3600),
    )
    _no_rest(mqtt_table, "mqtt")
    if mqtt.password is not None and mqtt.username is None:
        raise ConfigError("[mqtt] password needs [mqtt] username")
    if mqtt.password is not None and not mqtt.tls:
        log.warning(
            "[mqtt] password without [mqtt] tls = true: the password and every command cross the network in "
            "plain text (set tls = true, or keep the broker on this machine's loopback)"
        )
    check_topic("[mqtt] base_topic", mqtt.base_topic)
    check_topic("[mqtt] discovery_prefix", mqtt.discovery_prefix)
    topics_table = _section(data, "topics")
    topics = Topics(
        **{
            name: _take(topics_table, "topics", name, str, getattr(Topics, name))
            for name in ("temperature", "relay", "litres", "power", "price")
        }
    )
    _no_rest(topics_table, "topics")
    named = {name: getattr(topics, name) for name in ("temperature", "relay", "litres", "power", "price")}
    for name, topic in named.items():
        if topic is not None:
            check_topic(f"[topics] {name}", topic)
            if topic.startswith(mqtt.base_topic + "/"):
                raise ConfigError(
                    f"[topics] {name} ({topic!r}) is under [mqtt] base_topic {mqtt.base_topic!r}, where the "
                    f"service publishes its own state: use a topic of the sensor or relay itself"
                )
    given = [(name, topic) for name, topic in named.items() if topic is not None]
    for i, (name, topic) in enumerate(given):
        for other, again in given[i + 1 :]:
            if topic == again:
                raise ConfigError(f"[topics] {name} and [topics] {other} are the same topic {topic!r}")
    control = _section(data, "controller")
    kind = _take(control, "controller", "kind", str, "thermostat")
    try:
        needs = home_controller(kind)
    except ValueError as err:
        raise ConfigError(str(err)) from None
    policy = _take(control, "controller", "policy", str, None)
    tank = _take(control, "controller", "tank", str, None)
    dt_s = _take(control, "controller", "dt_s", float, 120.0, (1.0, False), 3600.0)
    allow_outside = _take(control, "controller", "allow_outside_domain", bool, False)
    comfort_scale = _take(control, "controller", "comfort_scale", float, 1.0, (0.0, True), 1e4)
    _no_rest(control, "controller")
    schedule = []
    entries = data.pop("schedule", [])
    if not isinstance(entries, list):
        raise ConfigError('[[schedule]] must be an array of tables: ready_by = "HH:MM", target_c = 60')
    for i, entry in enumerate(entries):
        entry = dict(entry)
        where = f"schedule {i + 1}"
        time = _take(entry, where, "ready_by", str)
        hours, _, minutes = time.partition(":")
        if not (hours.isdigit() and minutes.isdigit() and int(hours) < 24 and int(minutes) < 60 and len(minutes) == 2):
            raise ConfigError(f'[{where}] ready_by must be a time of day "HH:MM", got {time!r}')
        schedule.append(ReadyBy(time, _take(entry, where, "target_c", float, lo=(30.0, False), hi=90.0)))
        _no_rest(entry, where)
    safety_table = _section(data, "safety")
    # max_jump_c (before max_rise_c and max_fall_c existed) sets both
    jump = _take(safety_table, "safety", "max_jump_c", float, None, (0.0, True), 100.0)
    safety = Safety(
        max_temp_c=_take(safety_table, "safety", "max_temp_c", float, Safety.max_temp_c, (40.0, True), 95.0),
        min_on_s=_take(safety_table, "safety", "min_on_s", float, Safety.min_on_s, (0.0, False), 3600.0),
        min_off_s=_take(safety_table, "safety", "min_off_s", float, Safety.min_off_s, (0.0, False), 3600.0),
        stale_steps=_take(safety_table, "safety", "stale_steps", int, Safety.stale_steps, (1, False), 1000),
        max_rise_c=_take(
            safety_table, "safety", "max_rise_c", float, Safety.max_rise_c if jump is None else jump, (0.0, True), 100.0
        ),
        max_fall_c=_take(
            safety_table, "safety", "max_fall_c", float, Safety.max_fall_c if jump is None else jump, (0.0, True), 100.0
        ),
        fallback_low_c=_take(
            safety_table, "safety", "fallback_low_c", float, Safety.fallback_low_c, (20.0, False), 90.0
        ),
        fallback_high_c=_take(
            safety_table, "safety", "fallback_high_c", float, Safety.fallback_high_c, (20.0, False), 90.0
        ),
        fallback_max_age_s=_take(
            safety_table, "safety", "fallback_max_age_s", float, Safety.fallback_max_age_s, (0.0, False), 86400.0
        ),
        fallback_margin_c=_take(
            safety_table, "safety", "fallback_margin_c", float, Safety.fallback_margin_c, (0.0, False), 50.0
        ),
    )
    _no_rest(safety_table, "safety")
    if not safety.fallback_low_c < safety.fallback_high_c < safety.max_temp_c:
        raise ConfigError(
            f"[safety] needs fallback_low_c < fallback_high_c < max_temp_c, got {safety.fallback_low_c:g}, "
            f"{safety.fallback_high_c:g}, {safety.max_temp_c:g}"
        )
    for entry in schedule:
        if entry.target_c >= safety.max_temp_c:
            raise ConfigError(
                f"[[schedule]] target_c {entry.target_c:g} at {entry.time} must be below [safety] "
                f"max_temp_c {safety.max_temp_c:g}"
            )
    state_dir = _take(data, "", "state_dir", str, "jaxheat-home")
    name = _take(data, "", "name", str, "Hot water tank")
    expiry = _take(data, "", "command_expiry_s", float, 0.0, (0.0, False), 86400.0)
    prices = _take(data, "", "prices_file", str, None)
    _no_rest(data, "")
    missing = lacking(
        needs,
        policy_file=policy is not None,
        tank_file=tank is not None,
        prices_file=prices is not None,
        schedule=bool(schedule),
    )
    if missing:  # the first, in the order of NEEDS: the policy, the tank, the prices, the schedule
        raise ConfigError(f"{missing[0]} is required with kind = {kind!r}")

    def resolve(path):
        return None if path is None else str(path if Path(path).is_absolute() else base_dir / path)

    return ServiceConfig(
        mqtt=dataclasses.replace(mqtt, ca_file=resolve(mqtt.ca_file)),
        topics=topics,
        controller=kind,
        policy=resolve(policy),
        tank=resolve(tank),
        dt_s=dt_s,
        schedule=tuple(schedule),
        safety=safety,
        state_dir=resolve(state_dir),
        name=name,
        command_expiry_s=expiry,
        prices_file=resolve(prices),
        allow_outside_domain=allow_outside,
        comfort_scale=comfort_scale,
    )


def load_config(path: str | Path) -> ServiceConfig:
    """Read and validate the service's TOML file; ``ConfigError`` names the file and the key."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except OSError as err:
        raise ConfigError(f"cannot read config {path}: {err.strerror or err}") from None
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"config {path} is not TOML: {err}") from None
    try:
        return parse_config(data, path.parent)
    except ConfigError as err:
        raise ConfigError(f"config {path}: {err}") from None
