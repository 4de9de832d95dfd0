"""Home Assistant MQTT discovery payloads for the service (NumPy-free, plain dicts).

Field names follow Home Assistant's MQTT ``water_heater`` and ``sensor`` platforms
(https://www.home-assistant.io/integrations/water_heater.mqtt/ and
https://www.home-assistant.io/integrations/sensor.mqtt/): the water heater shows the tank's
temperature, the target and the modes ``eco`` (jaxheat's control), ``performance`` (the
thermostat) and ``off``; the sensors show the energy and cost today, the next planned
heating, the controller's name and why it decided as it did (a fallback is announced there);
a ``problem`` binary sensor (https://www.home-assistant.io/integrations/binary_sensor.mqtt/)
is on while the service has no valid reading, so a dead sensor, which leaves the tank
unheated (:func:`jaxheat.apps.home.control.safe_relay`), shows as a problem.
"""

from __future__ import annotations

from jaxheat.apps.home.config import MODES, ServiceConfig
from jaxheat.core.version import __version__

AVAILABLE, NOT_AVAILABLE = "online", "offline"


def topics(config: ServiceConfig) -> dict[str, str]:
    """The service's own topics, under ``[mqtt] base_topic``."""
    base = config.mqtt.base_topic
    return {
        name: f"{base}/{name}"
        for name in (
            "availability",
            "temperature",
            "target",
            "target/set",
            "mode",
            "mode/set",
            "energy_today",
            "cost_today",
            "next_heating",
            "controller",
            "reason",
            "sensor_problem",
            "command",
        )
    }


def _object_id(config: ServiceConfig) -> str:
    return config.mqtt.client_id.replace("/", "_").replace(" ", "_")


def device(config: ServiceConfig) -> dict:
    return {
        "identifiers": [_object_id(config)],
        "name": config.name,
        "manufacturer": "jaxheat",
        "model": "jaxheat control",
        "sw_version": __version__,
    }


def discovery_messages(config: ServiceConfig) -> dict[str, dict]:
    """``{config topic: payload}`` for the water heater and each sensor (published retained)."""
    t, prefix, oid = topics(config), config.mqtt.discovery_prefix, _object_id(config)
    common = {
        "availability_topic": t["availability"],
        "payload_available": AVAILABLE,
        "payload_not_available": NOT_AVAILABLE,
        "device": device(config),
    }
    messages = {
        f"{prefix}/water_heater/{oid}/config": {
            **common,
            "name": None,
            "unique_id": f"{oid}_water_heater",
            "current_temperature_topic": t["temperature"],
            "temperature_state_topic": t["target"],
            "temperature_command_topic": t["target/set"],
            "mode_state_topic": t["mode"],
            "mode_command_topic": t["mode/set"],
            "modes": list(MODES),
            "temperature_unit": "C",
            "precision": 0.1,
            "min_temp": config.min_temp_c,
            "max_temp": config.max_setpoint_c,
            "optimistic": False,
        }
    }
    sensors = {
        "energy_today": {
            "name": "Energy today",
            "unit_of_measurement": "kWh",
            "device_class": "energy",
            "state_class": "total_increasing",
        },
        "cost_today": {"name": "Cost today", "state_class": "total"},
        "next_heating": {"name": "Next planned heating", "device_class": "timestamp"},
        "controller": {"name": "Controller"},
        "reason": {"name": "Decision"},
    }
    for key, fields in sensors.items():
        messages[f"{prefix}/sensor/{oid}_{key}/config"] = {
            **common,
            **fields,
            "unique_id": f"{oid}_{key}",
            "state_topic": t[key],
        }
    messages[f"{prefix}/binary_sensor/{oid}_sensor_problem/config"] = {
        **common,
        "name": "Sensor problem",
        "device_class": "problem",
        "payload_on": "ON",
        "payload_off": "OFF",
        "unique_id": f"{oid}_sensor_problem",
        "state_topic": t["sensor_problem"],
    }
    return messages
