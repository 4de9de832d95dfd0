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


def _config(tmp_path, kind, comfort_scale=10):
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
comfort_scale = {comfort_scale}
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


def _cost_eur(controller, decisions) -> float:
    """What the relay's steps cost at the config's prices (EUR)."""
    prices = controller.prices_ahead(MONDAY, len(decisions))
    on = np.array([d.relay for d in decisions], np.float64)
    return float(np.sum(on * prices) * float(_tank_fields()["power_on_w"]) * DT / 3.6e6)


def test_the_home_causal_optimum_plans_learns_the_draws_and_heats_for_less(tmp_path):
    """Over four days of a real VDI week in closed loop on the reference tank, at the home
    scenario's comfort weight (x3): every decision is the planner's own (no fallback: a planner
    that raises leaves the heating to the guard's thermostat, which once hid a tank field it
    lacked); it serves no more litres below 45 degC than the thermostat at 60 degC and pays at
    least 10% less at the two-rate prices; it learnt the draws (its model has seen every half
    hour), and it never heats at or above max_temp_c. Measured: 0 L below 45 degC for both,
    5.12 EUR and 23.5 kWh against the thermostat's 6.66 EUR and 24.2 kWh (comfort x1: 4.51 EUR,
    22.2 kWh; x10: 6.58 EUR, 26.8 kWh; all at 0 L)."""
    days = 4
    config, causal = _config(tmp_path, "causal-optimum", comfort_scale=3)
    env = _week_env(days)
    decisions, state, totals = closed_loop(causal, env, MONDAY, days * 720)
    _, thermostat = _config(tmp_path, "thermostat")
    env_t = _week_env(days)
    base_decisions, _, base = closed_loop(thermostat, env_t, MONDAY, days * 720)
    raised = [d.reason for d in decisions if d.fallback]
    assert not raised, raised[0]
    assert totals["cold_l"] <= base["cold_l"] + 1.0
    assert _cost_eur(causal, decisions) < 0.9 * _cost_eur(thermostat, base_decisions)
    assert state.draw_model["seen"] - state.draw_model["first"] == days * 48  # from the half hour before the start
    assert sum(np.asarray(state.draw_model["binned_l"]).reshape(-1)) == pytest.approx(totals["draw_l"], rel=0.05)
    assert all(
        d.relay == 0 for d in decisions if d.temp_c is not None and d.temp_c >= float(_tank_fields()["max_temp_c"])
    )


def test_a_tank_file_of_identify_is_planned_on_the_homes_reward_not_its_own_weights(tmp_path):
    """A tank.json of ``jaxheat identify`` holds the paper's weights (energy alone, no comfort):
    the planner reads its physics only and plans on the home's reward in EUR, so from a cold
    tank with draws to come it heats, and a tank file with other weights plans the same."""
    from jaxheat.core.params import HeaterParams

    _config(tmp_path, "causal-optimum", comfort_scale=3)
    paper_weights = {name: float(getattr(HeaterParams(), name)) for name in ("w_energy", "w_cost", "w_comfort")}
    assert paper_weights == {"w_energy": 1.0, "w_cost": 0.0, "w_comfort": 0.0}  # what identify writes
    plans = []
    for weights in (paper_weights, {"w_energy": 0.0, "w_cost": 5.0, "w_comfort": 9.0}):
        (tmp_path / "tank.json").write_text(json.dumps({"params": {**_tank_fields(), **weights}}))
        config = load_config(tmp_path / "home.toml")
        controller = Controller(config, tank=read_tank(config.tank))
        decision = controller.step(ControlState(), MONDAY + 6 * 3600, 20.0, MONDAY + 6 * 3600)
        assert decision.reason == "controller" and decision.relay == 1, decision
        plans.append(controller.part.plan.values)
    np.testing.assert_array_equal(plans[0], plans[1])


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


def test_asking_when_it_heats_next_leaves_its_plan_for_the_real_readings(tmp_path):
    """``next_heating_s`` (the "next heating" the service publishes) asks the controller about
    later steps on a model of the tank; late in the plan's day that question runs past the plan,
    and the planner plans again from a hypothetical reading. That plan stays in the question:
    the controller's own is the one it made from the real readings."""
    _config(tmp_path, "thermostat")
    text = (tmp_path / "home.toml").read_text().replace('kind = "thermostat"', 'kind = "causal-optimum"')
    text = text.replace("[controller]", '[[schedule]]\nready_by = "07:00"\ntarget_c = 60\n\n[controller]')
    (tmp_path / "home.toml").write_text(text)
    config = load_config(tmp_path / "home.toml")
    controller = Controller(config, tank=read_tank(config.tank))
    state, start = ControlState(), MONDAY + 8 * 3600
    for k in range(701):  # 75 degC: it need not heat for a while
        controller.step(state, start + k * DT, 75.0, start + k * DT)
    plan = controller.part.plan
    assert plan.start_s == start
    upcoming = controller.next_heating_s(state, start + 700 * DT)
    assert upcoming is not None and upcoming > start + 720 * DT  # the question did run past the plan's day
    assert controller.part.plan is plan
