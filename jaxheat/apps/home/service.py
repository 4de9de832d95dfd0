"""``jaxheat control``: the controller as a long-running MQTT service (NumPy and paho-mqtt only).

Every ``dt_s`` (:meth:`ControlService.step`) it takes the latest tank temperature from its
topic, decides with :class:`jaxheat.apps.home.control.Controller` (a controller behind the
safety guard), publishes the relay command, adds the step to today's totals, appends a
row to its trace (``trace.csv``, the ``jaxheat identify`` format) and saves its state
(``state.json``, written atomically, resumed on restart).

* **Availability.** It publishes ``online`` (retained) on ``<base>/availability`` when it
  connects, with a last will of ``offline``, so Home Assistant shows the entity as
  unavailable when the service or its connection dies.
* **When the broker is down** no command reaches the relay: the relay keeps its state and
  the heater's own thermostat bounds the tank. The service keeps deciding, marks each such
  step in the trace (``note`` "broker down", relay empty) and counts no energy for it; it
  reconnects by itself. Commands are published retained on the relay topic, and as JSON with
  ``expires_at`` on ``<base>/command``; a clean stop clears the retained relay command.
* **The network thread never dies on a payload**: every callback catches what it raises
  and logs it. Should paho's thread stop anyway, the next step finds it gone, marks the step
  "broker down", starts it again and reconnects.
* **Payloads** on the temperature topic are a number (``"55.25"``) or JSON (``55.25`` or
  ``{"temperature": 55.25}``); anything else (text, NaN, empty, bad JSON, over
  ``MAX_PAYLOAD_BYTES`` or nested deeper than ``MAX_JSON_DEPTH``) is ignored with a logged
  warning, so the reading goes stale and the fallback decides. A number outside what water
  can be reaches the guard as an invalid reading, so one at or above ``max_temp_c`` still
  turns the relay off. A reading the broker kept (retained) counts as stale.
* **A clock** (``now()``, ``sleep(s)``) is injected, so tests run a day in seconds.
"""

from __future__ import annotations

import csv
import json
import logging
import math
import threading
import time
from pathlib import Path

from jaxheat.apps.home import discovery
from jaxheat.apps.home.config import MODES, ServiceConfig
from jaxheat.apps.home.control import PLAUSIBLE_C, Controller, ControlState, Decision
from jaxheat.core.io import atomic_write_text

log = logging.getLogger("jaxheat.control")
MAX_PAYLOAD_BYTES = 256  # a reading, a price, litres or a command: anything longer is not one
MAX_JSON_DEPTH = 2  # {"temperature": 55.2} is 1 deep
MAX_LITRES = 1000.0  # litres drawn between two readings of a flow sensor: more is no home's draw
TRACE_FIELDS = ("time_s", "temp_c", "relay", "litres", "price", "reason", "note")
STATE_NAME, TRACE_NAME = "state.json", "trace.csv"


def _read_text(path: Path) -> str:
    try:
        return path.read_text()
    except UnicodeDecodeError:
        raise ValueError(f"{path} is not UTF-8 text: move it away to start afresh") from None


class SystemClock:
    def now(self) -> float:
        return time.time()

    def sleep(self, seconds: float) -> None:
        time.sleep(max(seconds, 0.0))


def _json_depth(value) -> int:
    if isinstance(value, dict):
        return 1 + max((_json_depth(v) for v in value.values()), default=0)
    if isinstance(value, list):
        return 1 + max((_json_depth(v) for v in value), default=0)
    return 0


def _text(payload: bytes) -> str | None:
    """The payload as text, or None (with a warning) when it is too long or not UTF-8."""
    if len(payload) > MAX_PAYLOAD_BYTES:
        return _ignored(payload, f"{len(payload)} bytes (more than {MAX_PAYLOAD_BYTES})")
    try:
        return payload.decode("utf-8").strip()
    except UnicodeDecodeError:
        return _ignored(payload, "not UTF-8")


def parse_reading(payload: bytes, keys=("temperature", "temp_c", "value")) -> float | None:
    """A temperature from a payload (see the module docstring), or None with a warning. A
    number that is no water temperature is returned (with a warning): the guard treats it as
    invalid, and as hot at or above ``max_temp_c``."""
    text = _text(payload)
    if text is None:
        return None
    if not text:
        return _ignored(payload, "empty")
    try:
        value = float(text)
    except ValueError:
        try:
            data = json.loads(text)
        except (ValueError, RecursionError):
            return _ignored(payload, "neither a number nor JSON")
        if _json_depth(data) > MAX_JSON_DEPTH:
            return _ignored(payload, f"JSON nested deeper than {MAX_JSON_DEPTH}")
        if isinstance(data, dict):
            data = next((data[k] for k in keys if k in data), None)
        if isinstance(data, bool) or not isinstance(data, (int, float)):
            return _ignored(payload, f"JSON without a number under {list(keys)}")
        value = float(data)
    if math.isnan(value):
        return _ignored(payload, "not a number (NaN)")
    if not PLAUSIBLE_C[0] < value < PLAUSIBLE_C[1]:
        log.warning("reading %r is no water temperature in %s C: an invalid reading for the guard", value, PLAUSIBLE_C)
    return value


def parse_number(payload: bytes) -> float | None:
    """A finite number from a payload (litres, price, power), or None with a warning."""
    text = _text(payload)
    if text is None:
        return None
    try:
        value = float(text)
    except ValueError:
        return _ignored(payload, "not a number")
    return value if math.isfinite(value) else _ignored(payload, "not finite")


def _ignored(payload: bytes, why: str) -> None:
    log.warning("ignored payload %r: %s", payload[:80], why)
    return None


class ControlService:
    """The service (see the module docstring). ``client`` is a paho-mqtt ``Client`` (made
    from the config when None); ``clock`` gives the time."""

    def __init__(self, config: ServiceConfig, controller: Controller, clock=None, client=None):
        self.config, self.controller = config, controller
        self.clock = clock or SystemClock()
        self.topics = discovery.topics(config)
        self.state_dir = Path(config.state_dir)
        self.state_dir.mkdir(parents=True, exist_ok=True)
        state_file = self.state_dir / STATE_NAME
        self.state = (
            ControlState.from_json(_read_text(state_file), source=str(state_file))
            if state_file.exists()
            else ControlState()
        )
        controller.check_state(self.state, str(state_file))
        self._lock = threading.RLock()  # the state, the latest readings and what is published from them
        self.latest: dict[str, tuple[float, float | None]] = {}  # kind -> (value, received at; None: retained)
        self.litres = 0.0
        self.connected = threading.Event()
        self._looping = False  # connect() started paho's network thread, close() has not stopped it
        self.client = client or self._make_client()
        self.client.on_connect = self._on_connect
        self.client.on_disconnect = self._on_disconnect
        self.client.on_message = self._on_message

    # -- MQTT --------------------------------------------------------------------------
    def _make_client(self):
        try:
            import paho.mqtt.client as mqtt
        except ImportError:
            raise ValueError("jaxheat control needs paho-mqtt: pip install 'jaxheat[home]'") from None
        m = self.config.mqtt
        client = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2, client_id=m.client_id, protocol=mqtt.MQTTv311)
        if m.username is not None:
            client.username_pw_set(m.username, m.password)
        if m.tls:
            client.tls_set(ca_certs=m.ca_file)
        client.will_set(self.topics["availability"], discovery.NOT_AVAILABLE, qos=1, retain=True)
        client.reconnect_delay_set(min_delay=1, max_delay=30)
        client.suppress_exceptions = True  # paho logs what a callback raises instead of ending its thread
        return client

    def connect(self) -> None:
        m = self.config.mqtt
        self.client.connect_async(m.host, m.port, keepalive=m.keepalive_s)
        self.client.loop_start()
        self._looping = True

    def close(self) -> None:
        """Say offline, clear the retained relay command, and disconnect."""
        self._looping = False
        if self.connected.is_set():
            self.client.publish(self.topics["availability"], discovery.NOT_AVAILABLE, qos=1, retain=True)
            self.client.publish(self.config.topics.relay, b"", qos=1, retain=True)
        self.client.disconnect()
        self.client.loop_stop()

    def _network_restarted(self) -> bool:
        """The watchdog: True when paho's network thread had stopped (it is started again and
        reconnects). ``loop_start`` starts a thread only where none runs (paho's API)."""
        import paho.mqtt.client as mqtt

        if not self._looping or self.client.loop_start() != mqtt.MQTT_ERR_SUCCESS:
            return False
        log.error("the MQTT network thread had stopped: it is started again, and reconnects")
        self.connected.clear()
        try:
            self.client.reconnect()
        except Exception as err:  # the broker may be away too: the loop goes on trying
            log.warning("reconnect failed (%s); the network loop keeps trying", err)
        return True

    def _on_connect(self, client, userdata, flags, reason_code, properties=None):
        try:
            self._connected(client, reason_code)
        except Exception:  # a callback never ends the network thread
            log.exception("on connect")

    def _connected(self, client, reason_code):
        if getattr(reason_code, "is_failure", False):
            log.error("MQTT connection refused: %s", reason_code)
            return
        subscriptions = [self.config.topics.temperature, self.topics["mode/set"], self.topics["target/set"]]
        subscriptions += [
            t for t in (self.config.topics.litres, self.config.topics.price, self.config.topics.power) if t
        ]
        for topic in subscriptions:
            client.subscribe(topic, qos=1)
        for topic, payload in discovery.discovery_messages(self.config).items():
            client.publish(topic, json.dumps(payload), qos=1, retain=True)
        client.publish(self.topics["availability"], discovery.AVAILABLE, qos=1, retain=True)
        self.connected.set()
        self._publish_state(None)
        log.info("connected to %s:%s", self.config.mqtt.host, self.config.mqtt.port)

    def _on_disconnect(self, client, userdata, flags, reason_code, properties=None):
        if self.connected.is_set():
            log.warning("MQTT connection lost (%s); no command reaches the relay until it is back", reason_code)
        self.connected.clear()

    def _on_message(self, client, userdata, message):
        try:
            self._message(message)
        except Exception:  # a payload never ends the network thread
            log.exception("ignored a message: handling it raised")

    def _message(self, message):
        topic, payload, now = message.topic, bytes(message.payload), self.clock.now()
        received = None if message.retain else now  # a retained reading may be old: stale (safe_relay rule 4)
        readings = {
            self.config.topics.temperature: ("temperature", parse_reading),
            self.config.topics.price: ("price", parse_number),
            self.config.topics.power: ("power", parse_number),
        }
        with self._lock:
            if topic in readings:  # the latest value of each, with when it came
                kind, parse = readings[topic]
                value = parse(payload)
                if value is not None:
                    self.latest[kind] = (value, received)
            elif topic == self.config.topics.litres:
                value = parse_number(payload)
                if value is not None and not 0.0 <= value <= MAX_LITRES:
                    _ignored(payload, f"litres must be in [0, {MAX_LITRES:g}] (drawn since the last reading)")
                elif value is not None:
                    self.litres += value
            elif topic == self.topics["mode/set"]:
                mode = (_text(payload) or "").strip()
                if message.retain:
                    _ignored(payload, "a retained command (it may be old)")
                elif mode in MODES:
                    self.state.mode = mode
                else:
                    _ignored(payload, f"not one of the modes {list(MODES)}")
            elif topic == self.topics["target/set"]:
                value = None if message.retain else parse_number(payload)
                if message.retain:
                    _ignored(payload, "a retained command (it may be old)")
                elif value is not None and self.config.min_temp_c <= value <= self.config.max_setpoint_c:
                    self.state.target_override_c = value
                elif value is not None:
                    _ignored(
                        payload, f"a target outside [{self.config.min_temp_c:g}, {self.config.max_setpoint_c:g}] C"
                    )

    # -- one step ----------------------------------------------------------------------
    def price_now(self, now_s: float) -> float | None:
        """The price now: the price topic's latest value, else the day-ahead file's."""
        if "price" in self.latest:
            return self.latest["price"][0]
        return self.controller.price_at(now_s)

    def step(self) -> Decision:
        """One control step at the clock's time now (see the module docstring)."""
        restarted = self._network_restarted()
        with self._lock:
            return self._step(restarted)

    def _step(self, restarted: bool) -> Decision:
        now = self.clock.now()
        temp, at = self.latest.get("temperature", (None, None))
        litres, self.litres = self.litres, 0.0
        decision = self.controller.step(self.state, now, temp, at, litres=litres)
        price = self.price_now(now)
        note = ""
        if self.connected.is_set() and not restarted:
            command = "ON" if decision.relay else "OFF"
            self.client.publish(self.config.topics.relay, command, qos=1, retain=True)
            self.client.publish(
                self.topics["command"],
                json.dumps(
                    {"relay": command, "at": now, "expires_at": now + self.config.expiry_s, "reason": decision.reason}
                ),
                qos=1,
                retain=True,
            )
            self.controller.account(self.state, now, decision.relay, price)
        else:
            note = "broker down"
        if decision.fallback:
            log.warning("fallback at %.0f: %s", now, decision.reason)
        self._append_trace(now, decision, litres, price, note)
        self._publish_state(decision)
        atomic_write_text(self.state_dir / STATE_NAME, self.state.to_json())
        return decision

    def _append_trace(self, now: float, decision: Decision, litres: float, price: float | None, note: str) -> None:
        path = self.state_dir / TRACE_NAME
        new = not path.exists()
        with path.open("a", newline="") as fh:
            writer = csv.writer(fh)
            if new:
                writer.writerow(TRACE_FIELDS)
            temp = "" if decision.temp_c is None else repr(decision.temp_c)
            relay = "" if note else str(decision.relay)  # a step whose command did not reach the relay: unknown
            writer.writerow(
                [
                    f"{now:.3f}",
                    temp,
                    relay,
                    f"{litres:g}" if self.config.topics.litres else "",
                    "" if price is None else f"{price:g}",
                    decision.reason,
                    note,
                ]
            )

    def _publish_state(self, decision: Decision | None) -> None:
        with self._lock:  # from the step and from a (re)connect: one at a time, so the newest wins
            self._publish_values(decision)

    def _publish_values(self, decision: Decision | None) -> None:
        if not self.connected.is_set():
            return
        t, s = self.topics, self.state
        target = decision.target_c if decision is not None else self.controller.deadline(self.clock.now(), s)[0]
        values = {
            "mode": s.mode,
            "target": f"{target:g}",
            "energy_today": f"{s.energy_today_wh / 1000.0:.4f}",
            "cost_today": f"{s.cost_today:.4f}",
            "controller": self.config.controller,
        }
        if s.last_temp_c is not None:
            values["temperature"] = repr(s.last_temp_c)
        if decision is not None:
            values["reason"] = decision.reason
            values["sensor_problem"] = "ON" if decision.temp_c is None and s.mode != "off" else "OFF"
            upcoming = self.controller.next_heating_s(s, self.clock.now())
            values["next_heating"] = (
                "" if upcoming is None else time.strftime("%Y-%m-%dT%H:%M:%S%z", time.localtime(upcoming))
            )
        for key, value in values.items():
            self.client.publish(t[key], value, qos=0, retain=True)

    def run(self, steps: int | None = None) -> None:
        """Step every ``dt_s`` of the clock, ``steps`` times (None: until interrupted)."""
        done = 0
        next_at = self.clock.now()
        while True:
            self.step()
            done += 1
            if steps is not None and done >= steps:
                return
            next_at += self.config.dt_s
            self.clock.sleep(next_at - self.clock.now())
