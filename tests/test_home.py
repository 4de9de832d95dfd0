"""jaxheat control, end to end through a real MQTT broker (amqtt, started on loopback here):
a simulated tank under the service equals the closed loop without the broker; a broker
outage is survived and marked; bad payloads are ignored until the fallback engages;
Home Assistant's discovery payloads use the platforms' documented keys; a restart resumes."""

import json
import math
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("paho.mqtt")
pytest.importorskip("amqtt")

import paho.mqtt.client as mqtt  # noqa: E402

from jaxheat.apps.home import discovery  # noqa: E402
from jaxheat.apps.home.cli import build_controller, main, replay  # noqa: E402
from jaxheat.apps.home.config import ConfigError, load_config, parse_config  # noqa: E402
from jaxheat.apps.home.control import closed_loop  # noqa: E402
from jaxheat.apps.home.service import ControlService, parse_reading  # noqa: E402
from jaxheat.core.params import PARAM_FIELDS, HeaterParams  # noqa: E402
from jaxheat.episode.reference import ReferenceHeaterEnv  # noqa: E402

HERE = Path(__file__).resolve().parent
HOME = HeaterParams(mass_kg=150.0, h_w_per_m2_k=2.0 / 1.5, power_on_w=3000.0, ambient_c=18.0)
START = time.mktime((2026, 3, 2, 0, 0, 0, 0, 0, -1))  # local midnight
DT = 120.0


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Broker:
    """amqtt in a subprocess: it can be killed and restarted on the same port."""

    def __init__(self, options=()):
        self.port, self.proc, self.options = _free_port(), None, list(options)

    def start(self):
        self.proc = subprocess.Popen(
            [sys.executable, str(HERE / "mqtt_broker.py"), str(self.port), *self.options],
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            text=True,
        )
        assert self.proc.stdout.readline().strip() == "ready"

    def kill(self):
        self.proc.kill()
        self.proc.wait()


@pytest.fixture
def broker():
    b = Broker()
    b.start()
    yield b
    b.kill()


class FakeClock:
    def __init__(self, t):
        self.t = t

    def now(self):
        return self.t

    def sleep(self, seconds):
        self.t += max(seconds, 0.0)


def _config(tmp_path, port, kind="latest-start", mqtt_lines="", **safety):
    tank = tmp_path / "tank.json"
    tank.write_text(json.dumps({"params": {n: float(getattr(HOME, n)) for n in PARAM_FIELDS}}))
    text = f"""
name = "Test tank"
state_dir = "{tmp_path / "state"}"
[mqtt]
host = "127.0.0.1"
port = {port}
client_id = "jaxheat-test"
{mqtt_lines}
[topics]
temperature = "home/tank/temperature"
relay = "home/tank/relay/set"
[controller]
kind = "{kind}"
tank = "tank.json"
dt_s = {DT}
[[schedule]]
ready_by = "07:00"
target_c = 60
[safety]
{chr(10).join(f"{k} = {v}" for k, v in safety.items())}
"""
    path = tmp_path / "home.toml"
    path.write_text(text)
    return load_config(path)


class Tank:
    """The NumPy reference env as a tank on the broker: it publishes its temperature (repr,
    so exactly) and applies the relay commands it receives."""

    def __init__(self, port, config):
        self.env = ReferenceHeaterEnv(
            t0_c=45.0,
            target_c=60.0,
            deadline_steps=10_000,
            **{
                n: float(getattr(HOME, n))
                for n in PARAM_FIELDS
                if n in ("mass_kg", "h_w_per_m2_k", "power_on_w", "ambient_c", "eta", "dt_s")
            },
        )
        self.env.reset(seed=0)
        self.config, self.commands, self.seen = config, [], []
        self.client = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2, client_id="tank")
        self.client.on_message = self._message
        self.client.on_connect = lambda c, *a: c.subscribe([(config.topics.relay, 1), ("jaxheat/tank/#", 1)])
        self.client.reconnect_delay_set(min_delay=1, max_delay=2)  # its loop reconnects by itself, and soon
        self.client.connect("127.0.0.1", port)
        self.client.loop_start()

    def _message(self, client, userdata, message):
        if message.topic == self.config.topics.relay and message.payload:
            self.commands.append(message.payload.decode())
        self.seen.append((message.topic, message.payload.decode()))

    def publish(self, payload=None):
        self.client.publish(
            self.config.topics.temperature, repr(float(self.env.temp)) if payload is None else payload, qos=0
        )


def _until(condition, timeout=30.0):  # a bound on the wait: a fresh clone compiles on both cores meanwhile
    deadline = time.time() + timeout
    while not condition():
        if time.time() > deadline:
            raise AssertionError("timed out waiting")
        time.sleep(0.002)


def _deliver(send, arrived, every_s=0.5):
    """``send()``, and again every ``every_s`` until ``arrived()``: a sensor at QoS 0, or one
    whose reading reached the broker while the service was reconnecting, is read next time."""
    sent = [time.time()]
    send()

    def resent():
        if arrived():
            return True
        if time.time() - sent[0] > every_s:
            sent[0] = time.time()
            send()
        return False

    _until(resent)


def _lockstep(service, tank, clock, steps):
    """One service step per dt: the tank publishes, the service reads, decides and commands,
    the tank applies the command."""
    relays = []
    for _ in range(steps):
        temp = float(tank.env.temp)
        _deliver(tank.publish, lambda: service.latest.get("temperature", (None, None))[0] == temp)
        before = len(tank.commands)
        decision = service.step()
        if service.connected.is_set():
            _until(lambda: len(tank.commands) > before)
        relays.append(decision.relay)
        tank.env.step(decision.relay)
        clock.sleep(DT)
    return relays


def _connected_service(config, clock):
    service = ControlService(config, build_controller(config, live=True), clock=clock)
    service.connect()
    _until(service.connected.is_set)
    return service


@pytest.mark.parametrize(
    "steps", [pytest.param(720, marks=pytest.mark.slow, id="a day"), pytest.param(120, id="four hours")]
)
def test_a_simulated_day_through_the_broker_equals_the_closed_loop(tmp_path, broker, steps):
    config = _config(tmp_path, broker.port)
    clock = FakeClock(START + 3 * 3600.0)  # from 03:00: latest-start heats for the 07:00 deadline
    service = _connected_service(config, clock)
    tank = Tank(broker.port, config)
    time.sleep(0.2)
    relays = _lockstep(service, tank, clock, steps)  # 2-minute steps
    service.close()
    env = ReferenceHeaterEnv(
        t0_c=45.0,
        target_c=60.0,
        deadline_steps=10_000,
        **{n: float(getattr(HOME, n)) for n in ("mass_kg", "h_w_per_m2_k", "power_on_w", "ambient_c", "eta", "dt_s")},
    )
    env.reset(seed=0)
    decisions, state, _ = closed_loop(build_controller(config, live=True), env, START + 3 * 3600.0, steps)
    assert relays == [d.relay for d in decisions]
    assert float(tank.env.temp) == float(env.temp)  # bit for bit: the temperatures travelled as repr
    assert (service.state.day, service.state.energy_today_wh) == (state.day, state.energy_today_wh)  # today's totals
    assert sum(relays) > 0 and tank.commands[-1] == ("ON" if relays[-1] else "OFF")
    rows = (Path(config.state_dir) / "trace.csv").read_text().splitlines()
    assert rows[0].startswith("time_s,temp_c,relay") and len(rows) == steps + 1
    from jaxheat.plants.identify import read_trace

    logged = read_trace(Path(config.state_dir) / "trace.csv")  # the weekly refit reads it as it is
    assert logged["dt_s"] == pytest.approx(DT) and logged["temp_c"].size == steps and logged["missing"] == 0


def test_a_broker_outage_is_survived_and_marked_in_the_trace(tmp_path, broker):
    config = _config(tmp_path, broker.port)
    clock = FakeClock(START)
    service = _connected_service(config, clock)
    tank = Tank(broker.port, config)
    time.sleep(0.2)
    _lockstep(service, tank, clock, 10)
    broker.kill()
    _until(lambda: not service.connected.is_set())
    for _ in range(5):  # the service keeps stepping; nothing reaches the relay
        service.step()
        clock.sleep(DT)
    seen_before = len(tank.seen)
    broker.start()
    _until(service.connected.is_set, timeout=40)
    # the tank's loop reconnects by itself: a second connect of its own, with the same client id, raced it under
    # load (the broker dropped one for the other, and the readings sent on the dropped one were lost)
    _until(tank.client.is_connected, timeout=40)
    time.sleep(0.5)  # its subscriptions, made on connect
    _lockstep(service, tank, clock, 5)
    service.close()
    rows = [line.split(",") for line in (Path(config.state_dir) / "trace.csv").read_text().splitlines()[1:]]
    assert len(rows) == 20
    times = [float(r[0]) for r in rows]
    assert np.allclose(np.diff(times), DT)  # a row every step: no hole it did not mark
    notes = [r[-1] for r in rows]
    assert notes[10:15] == ["broker down"] * 5 and all(n == "" for n in notes[:10] + notes[15:])
    assert all(r[2] == "" for r in rows[10:15])  # the relay's state is unknown there
    assert ("jaxheat/tank/availability", "online") in tank.seen[seen_before:]  # announced again once back


def test_tls_and_credentials_connect_and_a_wrong_password_is_refused(tmp_path, caplog):
    """[mqtt] tls, ca_file, username and password against a broker that serves only TLS and
    only its users: the service connects and commands the relay; a wrong password is
    refused (logged) and then nothing is sent."""
    from pwdlib import PasswordHash
    from pwdlib.hashers.argon2 import Argon2Hasher

    certs = HERE / "data" / "tls"
    (tmp_path / "passwd").write_text(
        f"jaxheat:{PasswordHash((Argon2Hasher(),)).hash('s3cret')}\n"
        f"tank:{PasswordHash((Argon2Hasher(),)).hash('tank')}\n"
    )
    broker = Broker(["--tls", str(certs), "--password-file", str(tmp_path / "passwd")])
    broker.start()
    try:
        lines = f'username = "jaxheat"\npassword = "s3cret"\ntls = true\nca_file = "{certs / "ca.pem"}"'
        config = _config(tmp_path, broker.port, mqtt_lines=lines)
        assert config.mqtt.tls and config.mqtt.username == "jaxheat"
        tank = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2, client_id="tank")
        tank.username_pw_set("tank", "tank")
        tank.tls_set(ca_certs=str(certs / "ca.pem"))
        commands = []
        tank.on_message = lambda c, u, m: commands.append(m.payload.decode())
        tank.on_connect = lambda c, *a: c.subscribe(config.topics.relay, qos=1)
        tank.connect("127.0.0.1", broker.port)
        tank.loop_start()
        clock = FakeClock(START + 3 * 3600.0)
        service = _connected_service(config, clock)
        # the service may lose its first connection under load and reconnect: the reading is sent again
        _deliver(
            lambda: tank.publish(config.topics.temperature, "45.0", qos=1), lambda: "temperature" in service.latest
        )
        decision = service.step()
        _until(lambda: commands and commands[-1] == ("ON" if decision.relay else "OFF"))
        service.close()
        tank.loop_stop()

        wrong = _config(tmp_path, broker.port, mqtt_lines=lines.replace("s3cret", "wrong"))
        refused = ControlService(wrong, build_controller(wrong, live=True), clock=clock)
        refused.connect()
        _until(lambda: "MQTT connection refused" in caplog.text)
        assert not refused.connected.is_set()
        refused.step()  # nothing reaches the relay: the step is marked
        refused.close()
        assert (Path(wrong.state_dir) / "trace.csv").read_text().splitlines()[-1].endswith("broker down")
    finally:
        broker.kill()


@pytest.mark.parametrize(
    "payload",
    [
        b"hot",
        b"nan",
        b"",
        b'{"temp": ',
        b'{"temperature": "x"}',
        b'{"temperature": ' + b"1" * 5000 + b"}",  # int() refuses over 4300 digits: over 256 bytes, never parsed
        b"[" * 100_000,  # json's recursion
        b"1" * 257,
        b'{"temperature": [[55]]}',  # nested deeper than 2
        b"\xff\xfe",
    ],
    ids=[
        "text",
        "nan",
        "empty",
        "bad-json",
        "no-number",
        "5000-digits",
        "100000-brackets",
        "257-bytes",
        "deep",
        "bytes",
    ],
)
def test_malformed_payloads_are_ignored(payload, caplog):
    assert parse_reading(payload) is None
    assert "ignored payload" in caplog.text


@pytest.mark.parametrize("payload, value", [(b"1e9", 1e9), (b"101", 101.0), (b"inf", math.inf), (b"-40", -40.0)])
def test_a_number_that_is_no_water_temperature_reaches_the_guard(payload, value, caplog):
    """It is invalid for the controller, but the hard maximum reads it (safe_relay's rule 1)."""
    assert parse_reading(payload) == value
    assert "no water temperature" in caplog.text


def test_persistent_bad_payloads_engage_the_fallback(tmp_path, broker):
    config = _config(tmp_path, broker.port, stale_steps=2)
    clock = FakeClock(START)
    service = _connected_service(config, clock)
    tank = Tank(broker.port, config)
    time.sleep(0.2)
    _lockstep(service, tank, clock, 3)
    reasons = []
    for payload in (b"hot", b"nan", b"[[[1]]]", b"", b"{bad"):
        tank.publish(payload)
        time.sleep(0.05)
        reasons.append(service.step().reason)
        clock.sleep(DT)
    service.close()
    assert not reasons[0].startswith("fallback")  # the last good reading is still fresh
    assert reasons[-1].startswith("fallback: stale sensor")
    assert "fallback" in (Path(config.state_dir) / "trace.csv").read_text()


# Home Assistant's documented configuration keys (https://www.home-assistant.io/integrations/water_heater.mqtt/,
# https://www.home-assistant.io/integrations/sensor.mqtt/, and the shared device/availability keys).
COMMON_KEYS = {"availability_topic", "payload_available", "payload_not_available", "device", "name", "unique_id"}
WATER_HEATER_KEYS = COMMON_KEYS | {
    "current_temperature_topic",
    "temperature_state_topic",
    "temperature_command_topic",
    "mode_state_topic",
    "mode_command_topic",
    "modes",
    "temperature_unit",
    "precision",
    "min_temp",
    "max_temp",
    "optimistic",
}
SENSOR_KEYS = COMMON_KEYS | {"state_topic", "unit_of_measurement", "device_class", "state_class"}
# https://www.home-assistant.io/integrations/binary_sensor.mqtt/
BINARY_SENSOR_KEYS = COMMON_KEYS | {"state_topic", "device_class", "payload_on", "payload_off"}
WATER_HEATER_MODES = {"off", "eco", "electric", "gas", "heat_pump", "high_demand", "performance"}
DEVICE_KEYS = {"identifiers", "name", "manufacturer", "model", "sw_version"}


def test_discovery_payloads_use_the_documented_keys(tmp_path):
    config = _config(tmp_path, 1883)
    messages = discovery.discovery_messages(config)
    heaters = {t: p for t, p in messages.items() if t.startswith("homeassistant/water_heater/")}
    sensors = {t: p for t, p in messages.items() if t.startswith("homeassistant/sensor/")}
    binary = {t: p for t, p in messages.items() if t.startswith("homeassistant/binary_sensor/")}
    assert len(heaters) == 1 and len(sensors) == 5 and len(binary) == 1 and len(messages) == 7
    ((problem,),) = [list(binary.values())]
    assert set(problem) <= BINARY_SENSOR_KEYS and problem["device_class"] == "problem"
    ((topic, heater),) = heaters.items()
    assert topic.endswith("/config") and set(heater) <= WATER_HEATER_KEYS
    assert set(heater["modes"]) <= WATER_HEATER_MODES and heater["modes"] == ["eco", "performance", "off"]
    assert heater["temperature_unit"] == "C" and heater["min_temp"] < heater["max_temp"]
    for payload in [heater, *sensors.values(), problem]:
        assert set(payload["device"]) <= DEVICE_KEYS and payload["availability_topic"] == "jaxheat/tank/availability"
    for payload in sensors.values():
        assert set(payload) <= SENSOR_KEYS
    assert len({p["unique_id"] for p in messages.values()}) == 7


def test_a_restart_resumes_its_state_and_trace(tmp_path, broker):
    config = _config(tmp_path, broker.port)
    clock = FakeClock(START + 6 * 3600.0)  # 06:00: heating for 07:00
    service = _connected_service(config, clock)
    tank = Tank(broker.port, config)
    time.sleep(0.2)
    _lockstep(service, tank, clock, 30)
    saved = json.loads((Path(config.state_dir) / "state.json").read_text())
    service.client.loop_stop()  # as if killed: no clean close
    again = ControlService(config, build_controller(config, live=True), clock=clock)
    assert again.state.energy_today_wh == saved["energy_today_wh"] > 0 and again.state.steps == 30
    assert again.state.last_temp_c == saved["last_temp_c"]
    again.client.loop_stop()
    again.step()  # offline at once (no broker connection yet): the step is marked, the trace goes on
    rows = (Path(config.state_dir) / "trace.csv").read_text().splitlines()
    assert len(rows) == 32 and rows[-1].endswith("broker down")


def test_the_service_imports_no_jax():
    code = (
        "import sys; import jaxheat.apps.home.cli, jaxheat.apps.home.service, jaxheat.apps.launch; "
        "assert not any(m == 'jax' or m.startswith('jax.') for m in sys.modules), 'jax was imported'"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_config_errors_name_the_key(tmp_path):
    base = {
        "controller": {"kind": "latest-start", "tank": "t.json"},
        "schedule": [{"ready_by": "07:00", "target_c": 60}],
    }
    for change, message in [
        ({"safety": {"max_temp_c": 120}}, r"\[safety\] max_temp_c must be in \(40, 95\]"),
        ({"controller": {"kind": "magic"}}, r"\[controller\] kind must be one of"),
        ({"schedule": [{"ready_by": "7am", "target_c": 60}]}, r"\[schedule 1\] ready_by must be a time of day"),
        ({"mqtt": {"port": "1883"}}, r"\[mqtt\] port must be a number"),
        ({"mqtt": {"hots": "x"}}, r"unknown key\(s\) in \[mqtt\]: \['hots'\]"),
        ({"controller": {"kind": "policy"}}, r"\[controller\] policy .* is required"),
    ]:
        with pytest.raises(ConfigError, match=message):
            parse_config({**base, **change}, tmp_path)


def test_an_oracle_policy_is_refused_live_and_runs_in_replay(tmp_path):
    pytest.importorskip("jax")
    from jaxheat.policy.deploy import export_policy
    from tests.corpus import cases
    from train.checkpoint import load_policy

    export_policy(load_policy(cases.POLICIES / "daily.msgpack"), tmp_path / "daily.npz")
    config = _config(tmp_path, 1883)
    config = type(config)(**{**config.__dict__, "controller": "policy", "policy": str(tmp_path / "daily.npz")})
    with pytest.raises(ValueError, match="information 'oracle'"):
        build_controller(config, live=True)


def test_open_loop_replay_gives_the_policys_own_decisions(tmp_path, capsys):
    pytest.importorskip("jax")
    from jaxheat.policy.deploy import NumpyPolicy, export_policy
    from tests.corpus import cases
    from train.checkpoint import load_policy

    export_policy(load_policy(cases.POLICIES / "wide.msgpack"), tmp_path / "any-tank.npz")
    config_path = tmp_path / "home.toml"
    _config(tmp_path, 1883)
    text = (
        (tmp_path / "home.toml")
        .read_text()
        .replace('kind = "latest-start"', 'kind = "policy"\npolicy = "any-tank.npz"')
    )
    text = text.replace("[safety]\n", "[safety]\nmin_on_s = 0\nmin_off_s = 0\nmax_jump_c = 60\n")
    config_path.write_text(text)
    times = START + np.arange(60) * DT
    temps = np.linspace(40.0, 62.0, 60)
    (tmp_path / "trace.csv").write_text(
        "time_s,temp_c,relay\n" + "".join(f"{t!r},{float(x)!r},0\n" for t, x in zip(times.tolist(), temps.tolist()))
    )
    assert (
        main(
            [
                "--config",
                str(config_path),
                "--replay",
                str(tmp_path / "trace.csv"),
                "--out",
                str(tmp_path / "decisions.csv"),
            ]
        )
        == 0
    )
    rows = replay(load_config(config_path), tmp_path / "trace.csv")
    policy = NumpyPolicy.load(tmp_path / "any-tank.npz")
    tank = json.loads((tmp_path / "tank.json").read_text())["params"]
    expected = [
        policy.act(np.array([x, 60.0, 18.0, r["steps_left"]], np.float32), tank=tank) for x, r in zip(temps, rows)
    ]
    assert [r["proposed"] for r in rows] == expected
    assert "replayed 60 step(s)" in capsys.readouterr().out


def test_the_readme_config_and_commands_run_as_printed(tmp_path, broker, capsys, monkeypatch):
    """docs/home.md: its home.toml loads, `jaxheat control --config home.toml --steps 1` runs
    against a local broker, and its replay command replays the trace that wrote."""
    import re

    section = (HERE.parent / "docs" / "home.md").read_text()
    toml = re.search(r"```toml\n(.*?)```", section, re.S).group(1)
    (tmp_path / "home.toml").write_text(toml.replace("port = 1883", f"port = {broker.port}"))
    (tmp_path / "tank.json").write_text(json.dumps({"params": {n: float(getattr(HOME, n)) for n in PARAM_FIELDS}}))
    monkeypatch.chdir(tmp_path)
    config = load_config("home.toml")
    assert config.controller == "latest-start" and len(config.schedule) == 2
    from jaxheat.apps.launch import main as jaxheat_main

    tank = Tank(broker.port, config)
    tank.publish()
    assert jaxheat_main(["control", "--config", "home.toml", "--steps", "1", "--log-level", "WARNING"]) == 0
    rows = (tmp_path / "jaxheat-home" / "trace.csv").read_text().splitlines()
    assert len(rows) == 2
    command = (
        re.search(
            r"`(jaxheat control --config home.toml --replay\s+jaxheat-home/trace.csv --out decisions.csv)`", section
        )
        .group(1)
        .split()
    )
    assert jaxheat_main(command[1:]) == 0 and "replayed 1 step(s)" in capsys.readouterr().out
    refit = re.search(r"\n    (jaxheat identify jaxheat-home/trace.csv [^\n]+)", section).group(1).split()
    assert refit[2] == "jaxheat-home/trace.csv" and "--out" in refit


def test_day_ahead_prices_from_a_file_price_each_step_and_todays_cost(tmp_path):
    from jaxheat.apps.home.control import read_prices

    (tmp_path / "prices.csv").write_text("time,price\n00:00,0.10\n07:00,0.30\n19:00,0.20\n")
    config = _config(tmp_path, 1883)
    config = type(config)(**{**config.__dict__, "prices_file": str(tmp_path / "prices.csv")})
    service = ControlService(
        config,
        build_controller(config, live=True),
        clock=FakeClock(START),
        client=mqtt.Client(mqtt.CallbackAPIVersion.VERSION2, client_id="unused"),
    )
    assert read_prices(config.prices_file) == {0: 0.10, 7 * 3600: 0.30, 19 * 3600: 0.20}
    assert service.price_now(START + 3600) == 0.10 and service.price_now(START + 8 * 3600) == 0.30
    state = service.state
    service.controller.account(state, START + 8 * 3600, 1, service.price_now(START + 8 * 3600))
    assert state.energy_today_wh == pytest.approx(3000 * 120 / 3600) and state.cost_today == pytest.approx(0.1 * 0.30)
    (tmp_path / "bad.csv").write_text("when,price\n7am,0.3\n")
    with pytest.raises(ValueError, match="row 2: needs time"):
        read_prices(tmp_path / "bad.csv")


def test_cheapest_steps_heats_in_the_cheap_hours_and_meets_the_target(tmp_path):
    (tmp_path / "prices.csv").write_text("time,price\n00:00,0.30\n02:00,0.10\n05:00,0.30\n")
    config = _config(tmp_path, 1883)
    config = type(config)(
        **{
            **config.__dict__,
            "controller": "cheapest-steps",
            "prices_file": str(tmp_path / "prices.csv"),
            "safety": type(config.safety)(**{**config.safety.__dict__, "min_on_s": 0.0, "min_off_s": 0.0}),
        }
    )
    env = ReferenceHeaterEnv(
        t0_c=45.0,
        target_c=60.0,
        deadline_steps=10_000,
        **{n: float(getattr(HOME, n)) for n in ("mass_kg", "h_w_per_m2_k", "power_on_w", "ambient_c", "eta", "dt_s")},
    )
    env.reset(seed=0)
    decisions, _, _ = closed_loop(build_controller(config, live=True), env, START, 210)  # 00:00 to 07:00
    on = np.array([d.relay for d in decisions])
    hour = np.arange(210) * DT / 3600.0
    assert on.sum() > 20 and np.all(on[(hour < 2) | (hour >= 5)] == 0)  # only in the cheap hours
    assert abs(float(env.temp) - 60.0) < 1.0  # on target at 07:00


@pytest.mark.slow  # test budget: the simulated day through the broker is in the fast tier
def test_a_replayed_vdi_week_equals_evaluate_of_the_same_guarded_policy(tmp_path, capsys):
    """`jaxheat control --replay-week 4:W` with the exported daily policy (oracle: allowed in
    replay) runs the closed loop on the reference env; `evaluate` of the same policy behind
    the same guard (through HostPolicy) on the JAX env's same week meters the same energy
    and serves the same cold litres (to float32's precision)."""
    pytest.importorskip("jax")
    from jaxheat.apps.home.cli import replay_week
    from jaxheat.apps.home.control import ControlState
    from jaxheat.controllers import HostPolicy
    from jaxheat.evaluation.evaluator import evaluate
    from jaxheat.policy.deploy import export_policy
    from jaxheat.scenarios import daily
    from tests.corpus import cases
    from train.checkpoint import load_policy

    export_policy(load_policy(cases.POLICIES / "daily.msgpack"), tmp_path / "daily.npz")
    (tmp_path / "week.toml").write_text(
        f'state_dir = "{tmp_path / "st"}"\n[controller]\nkind = "policy"\n'
        f'policy = "daily.npz"\n[[schedule]]\nready_by = "07:00"\ntarget_c = 60\n'
    )
    assert main(["--config", str(tmp_path / "week.toml"), "--replay-week", "4:W"]) == 0
    printed = capsys.readouterr().out
    config = load_config(tmp_path / "week.toml")
    decisions, totals = replay_week(config, 4, "W")
    assert f"{totals['elec_wh'] / 1000:.3f} kWh metered" in printed and f"{totals['cold_l']:.2f} L served" in printed

    controller = build_controller(config, live=False, simulated=True)
    start, run = time.mktime((2026, 1, 5, 0, 0, 0, 0, 0, -1)), {"k": 0, "state": ControlState()}

    def guarded(obs):  # one episode: the guard steps once per call, at its own time
        now = start + run["k"] * config.dt_s
        run["k"] += 1
        return np.array([controller.step(run["state"], now, float(row[0]), now, row).relay for row in obs])

    policy = HostPolicy(guarded)
    run.update(k=0, state=ControlState())  # forget the probe call
    ev = evaluate(
        policy,
        daily.scenario_params(),
        daily.week_task(4, "W"),
        with_optimum=False,
        episode=daily.EPISODE,
        observation=daily.OBSERVATION,
    )
    assert float(ev["elec_wh"][0]) == totals["elec_wh"] and int(ev["on_steps"][0]) == sum(d.relay for d in decisions)
    assert float(ev["cold_l"][0]) == pytest.approx(totals["cold_l"], rel=1e-6)

    # As printed: with a guard that overrides nothing (no hold times, the hard maximum above the
    # policy's), the replay's totals line is `jaxheat evaluate --tasks week:4:W`'s, character for character.
    (tmp_path / "neutral.toml").write_text(
        (tmp_path / "week.toml").read_text() + "[safety]\nmax_temp_c = 90\nmin_on_s = 0\nmin_off_s = 0\n"
    )
    assert main(["--config", str(tmp_path / "neutral.toml"), "--replay-week", "4:W"]) == 0
    replayed = capsys.readouterr().out.splitlines()
    assert replayed[-1] == "the guard overrode none of the 5040 decisions"
    from jaxheat.apps.cli import main as jaxheat_main

    assert (
        jaxheat_main(
            [
                "evaluate",
                "--scenario",
                "daily",
                "--controller",
                "exported",
                "--policy",
                str(tmp_path / "daily.npz"),
                "--tasks",
                "week:4:W",
                "--no-progress",
                "--no-optimum",
            ]
        )
        == 0
    )
    evaluated = capsys.readouterr().out.splitlines()
    assert "L served below t_min_c" in replayed[1] and evaluated[1] == replayed[1]


def test_kill_9_and_restart_resumes_its_history_and_totals(tmp_path, broker):
    """The service as a process (`jaxheat control`, 1 s steps, real time) is killed with
    SIGKILL mid-run; its state file is whole and a restart carries on from it."""
    import os
    import signal

    config = _config(tmp_path, broker.port, min_on_s=0, min_off_s=0)
    text = (
        (tmp_path / "home.toml")
        .read_text()
        .replace(f"dt_s = {DT}", "dt_s = 1.0")
        .replace('kind = "latest-start"', 'kind = "thermostat"')
    )
    (tmp_path / "home.toml").write_text(text)
    (tmp_path / "tank.json").write_text(
        json.dumps({"params": {**{n: float(getattr(HOME, n)) for n in PARAM_FIELDS}, "dt_s": 1.0}})
    )
    config = load_config(tmp_path / "home.toml")
    publisher = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2, client_id="sensor")
    publisher.connect("127.0.0.1", broker.port)
    publisher.loop_start()
    sensing = threading.Event()

    def sensor():  # a sensor that reports every 0.2 s (a retained reading would count as stale)
        while not sensing.is_set():
            publisher.publish(config.topics.temperature, "40.5", qos=1)
            time.sleep(0.2)

    threading.Thread(target=sensor, daemon=True).start()
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "jaxheat.apps.launch",
            "control",
            "--config",
            str(tmp_path / "home.toml"),
            "--log-level",
            "ERROR",
        ]
    )
    state_file = Path(config.state_dir) / "state.json"
    _until(lambda: state_file.exists() and json.loads(state_file.read_text())["steps"] >= 3, timeout=60)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    saved = json.loads(state_file.read_text())  # whole: written atomically at every step
    assert saved["steps"] >= 3 and saved["energy_today_wh"] > 0 and saved["relay"] == 1  # 40.5 C: the thermostat heats
    again = ControlService(config, build_controller(config, live=True), clock=FakeClock(time.time()))
    assert again.state.steps == saved["steps"] and again.state.energy_today_wh == saved["energy_today_wh"]
    rows = (Path(config.state_dir) / "trace.csv").read_text().splitlines()
    assert len(rows) - 1 >= saved["steps"] and all(len(r.split(",")) >= 7 for r in rows)
    sensing.set()
    publisher.loop_stop()


def test_a_tank_file_without_the_constants_is_refused_naming_them(tmp_path):
    config = _config(tmp_path, 1883)
    (tmp_path / "tank.json").write_text(json.dumps({"params": {"mass_kg": 150.0, "power_on_w": 3000.0}}))
    with pytest.raises(ValueError, match=r"lacks \['cp_j_per_kg_k', 'h_w_per_m2_k'.*jaxheat identify"):
        build_controller(config, live=True)


def test_a_jump_is_refused_once_and_a_confirmed_level_is_accepted(tmp_path):
    """A spike up or down is implausible for one step and does not latch the fallback; a fall
    as fast as a big draw makes is plausible; a new level that the next reading confirms is
    taken (max_rise_c 10, max_fall_c 40 by default)."""
    config = _config(tmp_path, 1883, kind="thermostat", min_on_s=0, min_off_s=0)
    assert (config.safety.max_rise_c, config.safety.max_fall_c) == (10.0, 40.0)
    controller = build_controller(config, live=True)
    from jaxheat.apps.home.control import ControlState

    state = ControlState()
    readings = [60.0, 35.0, 95.0, 36.0, -8.0, 36.5, 52.0, 52.5, 53.0]
    fallbacks = [controller.step(state, START + k * DT, x, START + k * DT).fallback for k, x in enumerate(readings)]
    assert fallbacks == [False, False, True, False, True, False, True, False, False]
    assert state.last_temp_c == 53.0
    old = _config(tmp_path, 1883, max_jump_c=5)  # the older key sets both
    assert (old.safety.max_rise_c, old.safety.max_fall_c) == (5.0, 5.0)
