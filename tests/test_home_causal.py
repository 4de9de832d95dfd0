"""The home service's causal optimum (``kind = "causal-optimum"``), NumPy only: it learns the draws
from the litres topic, keeps its model in state.json, and plans on the identified tank."""

from __future__ import annotations

import json
import math
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from jaxheat.apps.home.config import load_config
from jaxheat.apps.home.control import Controller, ControlState, closed_loop, read_tank
from jaxheat.episode.reference import DEFAULTS, ReferenceHeaterEnv

DT = 120.0
MONDAY = time.mktime((2026, 1, 5, 0, 0, 0, 0, 0, -1))  # local midnight


def _tank_fields():
    from jaxheat.core.params import PARAM_FIELDS
    from jaxheat.scenarios import daily

    params = daily.scenario_params()
    return {n: float(getattr(params, n)) for n in PARAM_FIELDS}


def _config(tmp_path, kind):
    (tmp_path / "tank.json").write_text(json.dumps({"params": _tank_fields()}))
    (tmp_path / "prices.csv").write_text("time,price\n00:00,0.20\n06:00,0.30\n22:00,0.20\n")
    (tmp_path / "home.toml").write_text(
        f"""
state_dir = "{tmp_path / "state"}"
prices_file = "prices.csv"
[mqtt]
host = "127.0.0.1"
[topics]
temperature = "home/tank/temperature"
relay = "home/tank/relay/set"
litres = "home/tank/litres"
[controller]
kind = "{kind}"
tank = "tank.json"
dt_s = {DT}
comfort_scale = 10
[safety]
min_on_s = 0
min_off_s = 0
"""
    )
    config = load_config(tmp_path / "home.toml")
    return config, Controller(config, tank=read_tank(config.tank))


def _week_env(days: int):
    from jaxheat.scenarios import daily
    from jaxheat.world.draws import vdi_week

    fields = {k: v for k, v in _tank_fields().items() if k in DEFAULTS}
    draws = np.tile(np.asarray(vdi_week(region=4, season="W"), np.float64), 2)[: days * 720]
    return ReferenceHeaterEnv(
        t0_c=55.0,
        target_c=45.0,
        deadline_steps=len(draws),
        draw_l=draws,
        continuing=daily.EPISODE.continuing,
        **fields,
    )


def test_the_home_causal_optimum_plans_learns_the_draws_and_keeps_the_water_hot(tmp_path):
    """Over four days of a real VDI week in closed loop on the reference tank, every decision is
    the planner's own (no fallback: a planner that raises leaves the heating to the guard's
    thermostat, which once hid a tank field it lacked); it serves no more litres below 45 degC
    than the thermostat at 60 degC, it learnt the draws (its model has seen every half hour), and
    it never heats at or above max_temp_c. Measured: 0 L below 45 degC for both, 27.3 kWh
    against the thermostat's 24.2 (its comfort weighed x10 here; x3: 26.4 kWh, x1: 23.0 kWh and
    67.6 L below 45 degC). It is not held to meter less: the 60 degC thermostat serves this week
    without a cold litre, and the planner hedges for draws its young model cannot rule out."""
    days = 4
    config, causal = _config(tmp_path, "causal-optimum")
    env = _week_env(days)
    decisions, state, totals = closed_loop(causal, env, MONDAY, days * 720)
    _, thermostat = _config(tmp_path, "thermostat")
    env_t = _week_env(days)
    _, _, base = closed_loop(thermostat, env_t, MONDAY, days * 720)
    raised = [d.reason for d in decisions if d.fallback]
    assert not raised, raised[0]
    assert totals["cold_l"] <= base["cold_l"] + 1.0
    assert state.draw_model["seen"] - state.draw_model["first"] == days * 48  # from the half hour before the start
    assert sum(np.asarray(state.draw_model["binned_l"]).reshape(-1)) == pytest.approx(totals["draw_l"], rel=0.05)
    assert all(
        d.relay == 0 for d in decisions if d.temp_c is not None and d.temp_c >= float(_tank_fields()["max_temp_c"])
    )


def test_its_draw_model_survives_a_restart_and_a_damaged_one_is_named(tmp_path):
    config, causal = _config(tmp_path, "causal-optimum")
    state = ControlState()
    for k in range(40):
        causal.step(state, MONDAY + k * DT, 50.0, MONDAY + k * DT, litres=2.0 if k % 10 == 0 else 0.0)
    again = ControlState.from_json(state.to_json())
    assert again.draw_model == state.draw_model
    assert again.draw_model["seen"] - again.draw_model["first"] == 3  # the half hour before the start and two more
    causal.check_state(again)
    broken = json.loads(state.to_json())
    broken["draw_model"]["binned_l"][0][0] = -5.0
    with pytest.raises(ValueError, match="state.json: state: draw_model.binned_l must be"):
        causal.check_state(ControlState.from_json(json.dumps(broken)), "state.json")
    with pytest.raises(ValueError, match="draw_model must be a JSON object"):
        ControlState.from_json(json.dumps({**broken, "draw_model": [1, 2]}))


def test_it_needs_the_tank_and_the_prices_and_a_sane_comfort_scale(tmp_path):
    from jaxheat.apps.home.config import ConfigError

    _config(tmp_path, "causal-optimum")
    text = (tmp_path / "home.toml").read_text()
    (tmp_path / "home.toml").write_text(text.replace('prices_file = "prices.csv"\n', ""))
    with pytest.raises(ConfigError, match="prices_file"):
        load_config(tmp_path / "home.toml")
    (tmp_path / "home.toml").write_text(text.replace("comfort_scale = 10", "comfort_scale = 0"))
    with pytest.raises(ConfigError, match=r"\[controller\] comfort_scale must be"):
        load_config(tmp_path / "home.toml")


READING = st.one_of(
    st.none(),
    st.floats(-20.0, 130.0, allow_nan=False),
    st.sampled_from([math.nan, math.inf, 84.99, 85.0, 75.0, 70.0, 45.0, 101.0]),
)


@settings(max_examples=40, deadline=None)
@given(
    steps=st.lists(
        st.tuples(
            READING,
            st.sampled_from([0.0, DT, 3.5 * DT, None]),
            st.sampled_from(["eco", "eco", "performance"]),
            st.sampled_from([0.0, 0.0, 3.0, 40.0]),
        ),
        max_size=30,
    ),
    gap=st.sampled_from([DT, 3600.0, 2 * 86400.0]),
)
def test_the_causal_optimum_never_heats_against_the_rules_or_past_its_limit(tmp_path_factory, steps, gap):
    """Over any sequence of readings (valid or not, stale, retained), litres and modes, with the
    service away for a while in the middle: the relay is never on while the newest reading is at
    or above the guard's max_temp_c, nor before the first valid reading; the planner itself
    never proposes heat at or above the tank's max_temp_c, and it never raises (a fallback would decide)."""
    tmp_path = tmp_path_factory.mktemp("causal")
    config, controller = _config(tmp_path, "causal-optimum")
    limit = float(_tank_fields()["max_temp_c"])
    state, newest, seen_valid, now = ControlState(), None, False, MONDAY
    for k, (temp, age, mode, litres) in enumerate(steps):
        now += gap if k == len(steps) // 2 else DT
        state.mode = mode
        at = None if temp is None or age is None else now - age
        decision = controller.step(state, now, temp, at, litres=litres)
        if temp is not None and not math.isnan(temp):
            newest = temp
        seen_valid |= decision.temp_c is not None
        if decision.relay:
            assert newest is None or newest < config.safety.max_temp_c, (k, decision)
            assert seen_valid
        if decision.proposed and decision.temp_c is not None:
            assert decision.temp_c < limit
        assert not decision.reason.startswith("fallback: the controller raised"), (k, decision.reason)  # it planned
        controller.check_state(ControlState.from_json(state.to_json()))  # what it saves loads again
