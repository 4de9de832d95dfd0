"""The home service's safety rules (jaxheat.apps.home.control.safe_relay) as properties over
reading sequences, and the hardening of its config, state file and network thread."""

import json
import logging
import math
import threading
import time
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from jaxheat.apps.home.cli import build_controller, main, replay
from jaxheat.apps.home.config import ConfigError, Safety, parse_config
from jaxheat.apps.home.control import Controller, ControlState, safe_relay

START = time.mktime((2026, 3, 2, 0, 0, 0, 0, 0, -1))
DT = 120.0
TANK = {
    "mass_kg": 150.0,
    "cp_j_per_kg_k": 4186.0,
    "h_w_per_m2_k": 1.3333,
    "area_m2": 1.5,
    "dt_s": DT,
    "eta": 1.0,
    "power_on_w": 3000.0,
    "ambient_c": 18.0,
    "alpha_per_j": 0.0,
    "beta_per_c": 0.0,
}


def _config(tmp_path, kind="thermostat", safety=None, mqtt=None, topics=None, **extra):
    (tmp_path / "tank.json").write_text(json.dumps({"params": TANK}))
    data = {
        "state_dir": str(tmp_path / "state"),
        "controller": {"kind": kind, "tank": "tank.json", "dt_s": DT},
        "schedule": [{"ready_by": "07:00", "target_c": 60}],
        "safety": dict(safety or {}),
        "mqtt": dict(mqtt or {}),
        "topics": dict(topics or {}),
        **extra,
    }
    return parse_config(data, tmp_path)


# -- the rules as a property ---------------------------------------------------------------
class Raising(Controller):
    """A controller that fails on some steps (the guard's fallback thermostat then decides)."""

    def propose(self, temp_c, target_c, steps_left, state, now_s=0.0, observation=None):
        if int(now_s / DT) % 3 == 0:
            raise RuntimeError("no")
        return super().propose(temp_c, target_c, steps_left, state, now_s, observation)


READING = st.one_of(
    st.none(),
    st.floats(-20.0, 130.0, allow_nan=False),
    st.sampled_from([math.nan, math.inf, -math.inf, 1e9, 74.99, 75.0, 70.0, 45.0, 101.0]),
)
# how old the reading is when read: fresh, a step, stale, retained (None)
AGE = st.sampled_from([0.0, DT, 3.5 * DT, 40 * DT, None])


@settings(max_examples=300, deadline=None)
@given(
    steps=st.lists(st.tuples(READING, AGE, st.sampled_from(["eco", "eco", "performance", "off"])), max_size=40),
    kind=st.sampled_from(["thermostat", "latest-start", "raising"]),
    holds=st.sampled_from([(0.0, 0.0), (240.0, 240.0), (3600.0, 600.0)]),
    resumed=st.booleans(),
)
def test_the_relay_is_never_on_against_the_safety_rules(tmp_path_factory, steps, kind, holds, resumed):
    """Over any sequence of readings (valid or not, stale, retained, none), any controller and
    any hold times: the relay is never commanded on while the newest reading, valid or not,
    is at or above max_temp_c (rule 1); without a valid reading it is on only while the last
    valid one is recent, below fallback_low_c and max_temp_c less the margin (rule 2); and
    never before the first valid reading since the start (rule 3), even when resumed from a
    state that had the relay on."""
    tmp_path = tmp_path_factory.mktemp("rules")
    config = _config(
        tmp_path, "latest-start" if kind == "raising" else kind, {"min_on_s": holds[0], "min_off_s": holds[1]}
    )
    safety = config.safety
    controller = (Raising if kind == "raising" else Controller)(config, tank=dict(TANK))
    state = ControlState()
    if resumed:  # a restart: the state says the relay was on at 70 C a moment ago
        state = ControlState.from_json(
            json.dumps({"relay": 1, "switched_at_s": START - 10.0, "last_temp_c": 70.0, "last_valid_at_s": START - 10})
        )
    newest, seen_valid = None, False
    for k, (temp, age, mode) in enumerate(steps):
        now = START + k * DT
        state.mode = mode
        at = None if temp is None or age is None else now - age
        decision = controller.step(state, now, temp, at)
        if temp is not None and not math.isnan(temp):
            newest = temp
        seen_valid |= decision.temp_c is not None
        if decision.relay:
            assert newest is None or newest < safety.max_temp_c, (k, decision)
            assert seen_valid, (k, decision)
            assert state.last_temp_c < safety.max_temp_c
            if decision.temp_c is None:
                assert now - state.last_valid_at_s <= safety.fallback_max_age_s
                assert state.last_temp_c < min(safety.fallback_low_c, safety.max_temp_c - safety.fallback_margin_c)


def test_safe_relay_holds_off_but_never_holds_on_against_a_rule():
    safety = Safety(min_on_s=600.0, min_off_s=600.0)
    common = dict(last_valid_c=50.0, last_valid_age_s=0.0, valid_since_start=True)
    # a hold keeps the relay off, or on when nothing forbids it
    assert safe_relay(safety, 1, 0, 10.0, newest_c=50.0, valid_c=50.0, **common)[0] == 0
    assert safe_relay(safety, 0, 1, 10.0, newest_c=50.0, valid_c=50.0, **common)[0] == 1
    # but not on against rule 1, 2 or 3
    assert safe_relay(safety, 1, 1, 10.0, newest_c=80.0, valid_c=None, **common) == (
        0,
        "hard maximum (80 >= 75 C)",
    )
    stale = dict(common, last_valid_age_s=7200.0)
    assert safe_relay(safety, 1, 1, 10.0, newest_c=50.0, valid_c=None, **stale)[1].startswith("off: the last valid")
    fresh = dict(common, valid_since_start=False)
    assert safe_relay(safety, 1, 1, 10.0, newest_c=50.0, valid_c=None, **fresh)[1] == (
        "off: no valid reading since the start"
    )


def test_the_issues_trace_turns_the_relay_off_at_the_implausible_hot_readings(tmp_path, capsys):
    """`jaxheat control --replay` of 58, 58, 58, 90, 90, 58.5 C with max_temp_c 75: the jump to
    90 is implausible, but it is at the maximum, so the relay is off (it was commanded on)."""
    config = _config(tmp_path, "thermostat", {"max_temp_c": 75, "min_on_s": 0, "min_off_s": 0})
    trace = tmp_path / "trace.csv"
    temps = [58.0, 58.0, 58.0, 90.0, 90.0, 58.5]
    trace.write_text("time_s,temp_c\n" + "".join(f"{START + k * DT},{t}\n" for k, t in enumerate(temps)))
    rows = replay(config, trace)
    assert [r["relay"] for r in rows[3:5]] == [0, 0]
    assert rows[3]["reason"].startswith("hard maximum (90 >= 75 C)")
    for temps in ([70.0, 99.0], [58.0, 101.0, 101.0, None, None, None, None]):
        trace.write_text(
            "time_s,temp_c\n" + "".join(f"{START + k * DT},{'' if t is None else t}\n" for k, t in enumerate(temps))
        )
        assert [r["relay"] for r in replay(config, trace)][1:] == [0] * (len(temps) - 1)


def test_a_restart_does_not_heat_before_a_valid_reading(tmp_path):
    """Resumed with the relay on at 70 C and min_on_s 240 s: no reading yet, so off at once;
    a retained reading is stale, so still off; a fresh one lets the controller decide."""
    config = _config(tmp_path, "thermostat", {"min_on_s": 240})
    controller = build_controller(config, live=True)
    state = ControlState.from_json(json.dumps({"relay": 1, "switched_at_s": START - 5.0, "last_temp_c": 70.0}))
    first = controller.step(state, START, None, None)
    assert first.relay == 0 and "no valid reading since the start" in first.reason
    retained = controller.step(state, START + DT, 40.0, None)
    assert retained.relay == 0 and "retained" in retained.reason
    fresh = controller.step(state, START + 2 * DT, 40.0, START + 2 * DT)
    assert fresh.relay == 1 and fresh.reason == "controller"


# -- the state file --------------------------------------------------------------------------
@pytest.mark.parametrize(
    "text, message",
    [
        ("[]", "must hold a JSON object"),
        ('{"relay": 1, "mode": "eco', "is not JSON"),
        ("", "is not JSON"),
        ('{"energy_today_wh": "lots"}', "energy_today_wh must be a finite number, got 'lots'"),
        ('{"relay": 7}', "relay must be 0 or 1"),
        ('{"mode": "boost"}', "mode must be one of"),
        ('{"last_temp_c": NaN}', "last_temp_c must be a finite number or null"),
    ],
    ids=["list", "truncated", "empty", "lots", "relay", "mode", "nan"],
)
def test_a_bad_state_file_is_refused_naming_it(tmp_path, capsys, text, message):
    config = _config(tmp_path, "thermostat")
    (tmp_path / "home.toml").write_text(
        f'state_dir = "{tmp_path / "state"}"\n[controller]\nkind = "thermostat"\ndt_s = {DT}\n'
    )
    state = tmp_path / "state" / "state.json"
    state.parent.mkdir()
    state.write_text(text)
    with pytest.raises(ValueError, match=message):
        ControlState.from_json(text, source=str(state))
    with pytest.raises(SystemExit) as exited:
        main(["--config", str(tmp_path / "home.toml"), "--steps", "1"])
    assert str(state) in str(exited.value) and message.split(" ")[0] in str(exited.value)
    assert config.state_dir == str(tmp_path / "state")


def test_a_saved_state_loads_back_and_the_start_flag_is_not_saved():
    state = ControlState(relay=1, last_temp_c=55.5, energy_today_wh=12.0, valid_since_start=True, mode="performance")
    again = ControlState.from_json(state.to_json())
    assert again.valid_since_start is False and "valid_since_start" not in json.loads(state.to_json())
    assert (again.relay, again.last_temp_c, again.energy_today_wh, again.mode) == (1, 55.5, 12.0, "performance")


# -- the config ------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "section, key, topic",
    [
        ("topics", "temperature", "#"),
        ("topics", "temperature", "home/+/temperature"),
        ("topics", "relay", "home/tank/#"),
        ("topics", "litres", "home/tank/+"),
        ("mqtt", "base_topic", "jaxheat/+"),
        ("mqtt", "discovery_prefix", "#"),
        ("topics", "price", "$SYS/price"),
        ("topics", "power", "a" * 70_000),
    ],
)
def test_a_topic_with_a_wildcard_or_over_mqtts_limits_is_refused_naming_the_key(tmp_path, section, key, topic):
    with pytest.raises(ConfigError, match=rf"\[{section}\] {key} must"):
        _config(tmp_path, **{section: {key: topic}})


def test_topics_that_collide_are_refused(tmp_path):
    with pytest.raises(ConfigError, match=r"\[topics\] temperature and \[topics\] relay are the same topic"):
        _config(tmp_path, topics={"temperature": "home/t", "relay": "home/t"})
    with pytest.raises(ConfigError, match=r"\[topics\] temperature .* is under \[mqtt\] base_topic"):
        _config(tmp_path, topics={"temperature": "jaxheat/tank/temperature"})


def test_a_password_without_tls_is_warned(tmp_path, caplog):
    with caplog.at_level(logging.WARNING, "jaxheat.control"):
        _config(tmp_path, mqtt={"username": "u", "password": "p"})
    assert "plain text" in caplog.text
    caplog.clear()
    with caplog.at_level(logging.WARNING, "jaxheat.control"):
        _config(tmp_path, mqtt={"username": "u", "password": "p", "tls": True})
    assert "plain text" not in caplog.text


def test_the_safety_keys_of_the_fallback_are_read_and_checked(tmp_path):
    config = _config(tmp_path, safety={"fallback_max_age_s": 600, "fallback_margin_c": 8})
    assert (config.safety.fallback_max_age_s, config.safety.fallback_margin_c) == (600.0, 8.0)
    with pytest.raises(ConfigError, match=r"\[safety\] fallback_max_age_s must be in \[0, 86400\]"):
        _config(tmp_path, safety={"fallback_max_age_s": -1})


def test_what_a_controller_needs_is_required_naming_the_key(tmp_path):
    base = {
        "controller": {"kind": "cheapest-steps", "tank": "t.json"},
        "schedule": [{"ready_by": "07:00", "target_c": 60}],
    }
    with pytest.raises(ConfigError, match=r"prices_file \(.*\) is required with kind = 'cheapest-steps'"):
        parse_config(base, tmp_path)
    with pytest.raises(ConfigError, match=r"\[\[schedule\]\] .* is required with kind = 'latest-start'"):
        parse_config({"controller": {"kind": "latest-start", "tank": "t.json"}}, tmp_path)
    with pytest.raises(ConfigError, match=r"\[controller\] tank .* is required with kind = 'latest-start'"):
        parse_config({**base, "controller": {"kind": "latest-start"}}, tmp_path)


def test_a_one_tank_policy_without_the_tank_is_refused_live(tmp_path):
    pytest.importorskip("jax")
    from jaxheat.policy.deploy import export_policy
    from tests.corpus import cases
    from train.checkpoint import load_policy

    export_policy(load_policy(cases.POLICIES / "paper.msgpack"), tmp_path / "paper.npz")
    data = {
        "state_dir": str(tmp_path / "state"),
        "controller": {"kind": "policy", "policy": "paper.npz", "dt_s": DT},
        "schedule": [{"ready_by": "07:00", "target_c": 60}],
    }
    config = parse_config(data, tmp_path)
    with pytest.raises(ValueError, match=r"checks yours against it .* \[controller\] tank"):
        build_controller(config, live=True)
    assert build_controller(config, live=False).policy is not None  # replay runs


# -- the service's messages, without a broker ---------------------------------------------
class Message:
    def __init__(self, topic, payload, retain=False):
        self.topic, self.payload, self.retain = topic, payload, retain


class Recorder:
    """A stand-in for paho's client: it records what is published."""

    def __init__(self):
        self.published = []

    def publish(self, topic, payload, qos=0, retain=False):
        self.published.append((topic, payload))


def _service(tmp_path, **safety):
    from jaxheat.apps.home.service import ControlService

    config = _config(tmp_path, "thermostat", {"min_on_s": 0, "min_off_s": 0, **safety}, topics={"litres": "home/l"})
    clock = type("Clock", (), {"t": START, "now": lambda self: self.t, "sleep": lambda self, s: None})()
    return ControlService(config, build_controller(config, live=True), clock=clock, client=Recorder()), config


def test_no_message_raises_in_the_network_thread(tmp_path, caplog, monkeypatch):
    service, config = _service(tmp_path)
    for payload in (b"[" * 100_000, b'{"temperature": ' + b"1" * 5000 + b"}", b"\xff", b"55.5"):
        service._on_message(None, None, Message(config.topics.temperature, payload))
    assert service.latest["temperature"][0] == 55.5
    monkeypatch.setattr(service, "_message", lambda message: 1 / 0)
    service._on_message(None, None, Message(config.topics.temperature, b"50"))  # logged, not raised
    assert "ZeroDivisionError" in caplog.text


def test_litres_out_of_range_are_warned_and_not_counted(tmp_path, caplog):
    service, config = _service(tmp_path)
    for payload in (b"2.5", b"-1", b"1e308", b"inf", b"1.5"):
        service._on_message(None, None, Message("home/l", payload))
    assert service.litres == 4.0
    assert "litres must be in [0, 1000]" in caplog.text and caplog.text.count("ignored payload") == 3


def test_a_retained_reading_is_stale_and_a_retained_command_is_ignored(tmp_path):
    service, config = _service(tmp_path)
    service._on_message(None, None, Message(config.topics.temperature, b"40", retain=True))
    service._on_message(None, None, Message(service.topics["mode/set"], b"off", retain=True))
    assert service.latest["temperature"] == (40.0, None) and service.state.mode == "eco"
    decision = service.step()
    assert decision.relay == 0 and "retained" in decision.reason


def test_the_state_is_published_under_the_lock(tmp_path):
    """A (re)connect's publish waits for a step's: the retained values cannot go back in time."""
    service, _ = _service(tmp_path)
    service.connected.set()
    service._lock.acquire()
    publisher = threading.Thread(target=service._publish_state, args=(None,))
    publisher.start()
    time.sleep(0.2)
    assert service.client.published == []  # waiting for the lock
    service._lock.release()
    publisher.join(5)
    assert any(topic.endswith("/energy_today") for topic, _ in service.client.published)


def test_a_dead_sensor_shows_as_a_problem_in_home_assistant(tmp_path):
    service, config = _service(tmp_path)
    service.connected.set()
    service._on_message(None, None, Message(config.topics.temperature, b"45"))
    service.step()
    service.clock.t += 10 * DT  # the sensor went quiet
    service.step()
    problems = [p for t, p in service.client.published if t.endswith("/sensor_problem")]
    assert problems == ["OFF", "ON"]


# -- the network thread, through a broker ------------------------------------------------------
@pytest.fixture
def broker():
    pytest.importorskip("amqtt")
    from tests.test_home import Broker

    b = Broker()
    b.start()
    yield b
    b.kill()


@pytest.mark.filterwarnings("ignore::pytest.PytestUnhandledThreadExceptionWarning")  # the thread's end, on purpose
def test_a_stopped_network_thread_is_found_marked_and_restarted(tmp_path, broker, caplog):
    """Should paho's thread end anyway (here: a callback that raises, with paho told not to
    catch it), the next step marks "broker down", starts it again, and it reconnects."""
    pytest.importorskip("paho.mqtt")
    import paho.mqtt.client as mqtt

    from jaxheat.apps.home.service import ControlService
    from tests.test_home import FakeClock, _until

    config = _config(tmp_path, "thermostat", mqtt={"host": "127.0.0.1", "port": broker.port, "client_id": "svc"})
    service = ControlService(config, build_controller(config, live=True), clock=FakeClock(START))
    service.connect()
    _until(service.connected.is_set)
    sensor = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2, client_id="sensor")
    sensor.connect("127.0.0.1", broker.port)
    sensor.loop_start()
    service.client.suppress_exceptions = False
    service.client.on_message = lambda *a: 1 / 0
    sensor.publish(config.topics.temperature, "45", qos=1)
    _until(lambda: not any(t.name == "paho-mqtt-client-svc" for t in threading.enumerate()))
    service.client.on_message = service._on_message
    assert service.step().reason and "MQTT network thread had stopped" in caplog.text
    assert (Path(config.state_dir) / "trace.csv").read_text().splitlines()[-1].endswith("broker down")
    _until(service.connected.is_set)
    service.clock.sleep(DT)

    def fresh():
        sensor.publish(config.topics.temperature, "46", qos=1)
        time.sleep(0.05)
        return service.latest.get("temperature", (None, None))[0] == 46.0

    _until(fresh)
    assert service.step().temp_c == 46.0
    service.close()
    sensor.loop_stop()


def _documented_acl() -> dict:
    """The Mosquitto ACL of docs/home.md as amqtt's topic-ACL rules: ``read`` lets a user
    subscribe, ``write`` publish, ``readwrite`` both."""
    import re

    text = (Path(__file__).resolve().parent.parent / "docs" / "home.md").read_text()
    block = re.search(r"```acl\n(.*?)```", text, re.S).group(1)
    rules, user = {"publish": {}, "subscribe": {}}, None
    for line in block.splitlines():
        words = line.split()
        if words[:1] == ["user"]:
            user = words[1]
            rules["publish"][user], rules["subscribe"][user] = [], []
        elif words[:1] == ["topic"]:
            access, topic = words[1], words[2]
            if access in ("write", "readwrite"):
                rules["publish"][user].append(topic)
            if access in ("read", "readwrite"):
                rules["subscribe"][user].append(topic)
    return rules


def test_the_documented_acl_keeps_each_client_to_its_topics(tmp_path):
    """docs/home.md's access list, on amqtt with passwords: the service runs; the tank's user
    cannot set the mode; Home Assistant's cannot send a reading, but sets the mode; an
    anonymous client is refused."""
    pytest.importorskip("amqtt")
    import paho.mqtt.client as mqtt
    from pwdlib import PasswordHash
    from pwdlib.hashers.argon2 import Argon2Hasher

    from jaxheat.apps.home.service import ControlService
    from tests.test_home import Broker, FakeClock, _until

    hasher = PasswordHash((Argon2Hasher(),))
    users = {"jaxheat": "s1", "tank": "s2", "homeassistant": "s3"}
    (tmp_path / "passwd").write_text("".join(f"{u}:{hasher.hash(p)}\n" for u, p in users.items()))
    (tmp_path / "acl.json").write_text(json.dumps(_documented_acl()))
    broker = Broker(["--password-file", str(tmp_path / "passwd"), "--acl", str(tmp_path / "acl.json")])
    broker.start()
    clients = []

    def client(name):
        c = mqtt.Client(mqtt.CallbackAPIVersion.VERSION2, client_id=name)
        if name in users:
            c.username_pw_set(name, users[name])
        refused = []
        c.on_connect = lambda cl, u, f, rc, p=None: refused.append(rc.is_failure)
        c.connect("127.0.0.1", broker.port)
        c.loop_start()
        clients.append(c)
        _until(lambda: refused)
        return c, refused[0]

    try:
        mqtt_table = {"host": "127.0.0.1", "port": broker.port, "username": "jaxheat", "password": "s1"}
        config = _config(tmp_path, "thermostat", mqtt=mqtt_table)
        service = ControlService(config, build_controller(config, live=True), clock=FakeClock(START))
        service.connect()
        _until(service.connected.is_set)
        tank, _ = client("tank")
        home, _ = client("homeassistant")
        time.sleep(0.3)
        tank.publish(service.topics["mode/set"], "off", qos=1).wait_for_publish(5)
        home.publish(config.topics.temperature, "20", qos=1).wait_for_publish(5)
        time.sleep(0.5)
        assert service.state.mode == "eco" and "temperature" not in service.latest  # both dropped by the broker
        home.publish(service.topics["mode/set"], "performance", qos=1).wait_for_publish(5)
        tank.publish(config.topics.temperature, "48.5", qos=1).wait_for_publish(5)
        _until(lambda: service.state.mode == "performance" and "temperature" in service.latest)
        assert service.latest["temperature"][0] == 48.5
        _, anonymous_refused = client("anonymous")
        assert anonymous_refused
        service.close()
    finally:
        for c in clients:
            c.loop_stop()
        broker.kill()


def test_a_state_saved_after_an_infinite_reading_loads_and_still_forbids_heat(tmp_path):
    """An inf reading is the newest (rule 1 keeps the relay off); the state it leaves loads again."""
    config = _config(tmp_path)
    controller = Controller(config, tank=dict(TANK))
    state = ControlState()
    controller.step(state, START, 50.0, START)
    controller.step(state, START + DT, math.inf, START + DT)
    again = ControlState.from_json(state.to_json())
    assert again.newest_c == math.inf
    assert controller.step(again, START + 2 * DT, None, None).relay == 0
    with pytest.raises(ValueError, match="newest_c"):
        ControlState.from_json(state.to_json().replace("Infinity", "NaN"))
