"""The heat pump water heater (jaxheat.plants.heatpump): parity with the float64 reference, the
unit's own logic (minimum run time, backup, lockout), COP that depends on the tank, and
metered energy that the evaluator and the cost follow."""

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from jaxheat.controllers import LatestStart, Thermostat
from jaxheat.core.params import validate_params
from jaxheat.core.tasks import Task
from jaxheat.episode import env
from jaxheat.episode.env import init_state, observe
from jaxheat.episode.reference import ReferenceHeaterEnv, ReferenceHeatPump
from jaxheat.episode.specs import CONTINUING
from jaxheat.evaluation import evaluator
from jaxheat.plants.base import plant_for
from jaxheat.plants.heatpump import COMPRESSOR, LOWER, UPPER, HeatPumpModeParams, HeatPumpParams, condenser_weights
from tests.budget import examples

# A heat pump water heater runs continuing days (its own thermostat logic, the cut-out)
step = partial(env.step, episode=CONTINUING)
reset = partial(env.reset, episode=CONTINUING)
evaluate = partial(evaluator.evaluate, episode=CONTINUING)

units = st.fixed_dictionaries(
    dict(
        nodes=st.sampled_from([4, 6, 12]),
        ambient_c=st.floats(0.0, 30.0),
        wetbulb_drop=st.floats(0.0, 8.0),
        min_on_s=st.sampled_from([0.0, 300.0, 600.0]),
        cop_nominal=st.floats(2.5, 4.5),
        tap_c=st.sampled_from([0.0, 40.0]),
    )
)


@settings(max_examples=examples(12), deadline=None)
@given(units, st.floats(15.0, 55.0), st.integers(0, 2**31 - 1), st.booleans(), st.sampled_from([2, 3]))
def test_the_heat_pump_agrees_with_the_reference_on_every_step(unit, t0, seed, weather, num_actions):
    """... also with the ambient and wet bulb as per-step conditions (``weather``): a garage
    whose air wanders across the compressor's lockout limits; and in the three-action mode
    (``HeatPumpModeParams``), where the controller picks the device."""
    wetbulb = unit["ambient_c"] - unit["wetbulb_drop"]
    own = dict(
        nodes=unit["nodes"],
        wetbulb_c=wetbulb,
        min_on_s=unit["min_on_s"],
        cop_nominal=unit["cop_nominal"],
        tap_c=unit["tap_c"],
    )
    kind = HeatPumpParams if num_actions == 2 else HeatPumpModeParams
    params = validate_params(kind(ambient_c=unit["ambient_c"], **own))
    assert plant_for(params).num_actions == num_actions
    constants = {
        k: float(getattr(params, k))
        for k in ("mass_kg", "h_w_per_m2_k", "power_on_w", "dt_s", "ambient_c", "mains_c", "eta", "area_m2")
    }
    rng = np.random.default_rng(seed)
    horizon = 120
    draws = rng.choice([0.0, 0.0, 0.0, 0.0, 3.0, 12.0], size=horizon)
    actions = rng.integers(0, num_actions, horizon)
    conditions = {}
    if weather:
        ambient = np.clip(unit["ambient_c"] + np.cumsum(rng.normal(0.0, 2.0, horizon)), -5.0, 45.0)
        conditions = dict(
            ambient_c=ambient.astype(np.float32), wetbulb_c=(ambient - unit["wetbulb_drop"]).astype(np.float32)
        )
    ref = ReferenceHeaterEnv(
        t0_c=t0,
        target_c=55.0,
        deadline_steps=horizon,
        continuing=True,
        draw_l=draws,
        plant=ReferenceHeatPump(height_m=float(params.height_m), num_actions=num_actions, **own),
        conditions=conditions,
        **constants,
    )
    ref_obs, _ = ref.reset(seed=0)
    state, obs = reset(
        jax.random.key(0), params, Task(t0, 55.0, horizon, draw_l=jnp.asarray(draws, jnp.float32), **conditions)
    )
    np.testing.assert_allclose(np.asarray(obs), ref_obs, atol=1e-4)
    jit_step = jax.jit(step)
    devices = {"off": 0, "compressor": COMPRESSOR, "lower": LOWER, "upper": UPPER}
    for action in actions:
        r_obs, r_rew, _, _, r_info = ref.step(int(action))
        state, obs, reward, _, info = jit_step(params, state, int(action))
        assert int(state.plant.device) == devices[ref.plant.device]
        np.testing.assert_allclose(np.asarray(state.plant.node_c), ref.plant.nodes_c, atol=2e-3)
        np.testing.assert_allclose(float(reward), r_rew, atol=1e-5)
        for name in ("heat_wh", "elec_wh", "cold_l"):
            np.testing.assert_allclose(float(info[name]), r_info[name], rtol=1e-4, atol=1e-3, err_msg=name)
        np.testing.assert_allclose(np.asarray(obs)[:4], r_obs[:4], rtol=1e-5, atol=2e-3)  # the ambient it shows


def test_condenser_weights_are_ochres_at_12_nodes_and_sum_to_one():
    np.testing.assert_allclose(
        condenser_weights(12), np.array([0, 0, 0, 0, 0, 5, 10, 15, 20, 25, 30, 5]) / 110, atol=1e-12
    )
    for n in (2, 3, 7, 24):
        weights = condenser_weights(n)
        assert weights.sum() == pytest.approx(1.0) and weights[: n // 2].sum() < 0.1  # into the lower half


def run(params, action, steps, t0=30.0, draws=None):
    task = Task(t0_c=t0, target_c=55.0, deadline_steps=steps, draw_l=draws)
    state = init_state(task, params)
    infos = []
    jit_step = jax.jit(step)
    for a in np.broadcast_to(action, (steps,)):
        state, _, _, _, info = jit_step(params, state, int(a))
        infos.append({k: float(v) for k, v in info.items()})
    return state, infos


def test_the_compressor_runs_its_minimum_time_whatever_the_action():
    params = validate_params(HeatPumpParams(min_on_s=600.0))
    state, infos = run(params, [1] + [0] * 14, 15, t0=45.0)
    on = [i["heat_wh"] > 0 for i in infos]
    assert on == [True] * 10 + [False] * 5  # 600 s at 60 s steps


def test_a_cold_tank_gets_the_backup_element_and_a_locked_out_compressor_the_lower_one():
    params = validate_params(HeatPumpParams())
    state, infos = run(params, 1, 3, t0=20.0)  # upper node far below setpoint: the backup element
    assert int(state.plant.device) == UPPER and infos[0]["elec_wh"] == pytest.approx(4500 / 60)
    cold_room = validate_params(HeatPumpParams(ambient_c=2.0, wetbulb_c=1.0))
    state, infos = run(cold_room, 1, 3, t0=50.0)
    assert int(state.plant.device) == LOWER
    state, infos = run(params, 1, 3, t0=50.0)
    assert int(state.plant.device) == COMPRESSOR and 5.0 < infos[0]["elec_wh"] < 15.0


@pytest.mark.slow  # test budget: test_plant.py steps a three-action tank in the fast tier
def test_in_the_three_action_mode_the_controller_picks_the_device_and_pays_for_it(tmp_path):
    """HeatPumpModeParams: 1 runs the compressor, 2 the lower element; locked out, 1 runs
    nothing; the minimum run holds the compressor; a step's reward is its own device's cost,
    so an element step costs about COP times a compressor step. The policy stack takes three
    actions: PPO's network has three logits, and its export runs on NumPy and in Gymnasium."""
    params = validate_params(HeatPumpModeParams(min_on_s=0.0))
    assert plant_for(params).num_actions == 3
    rewards = {}
    for action, device in ((1, COMPRESSOR), (2, LOWER), (0, 0)):
        state = init_state(Task(t0_c=50.0, target_c=55.0, deadline_steps=5), params)
        state, _, reward, _, info = step(params, state, action)
        assert int(state.plant.device) == device
        rewards[action] = float(reward)
    assert rewards[0] == 0.0 and 2.0 < rewards[2] / rewards[1] < 6.0
    cold = validate_params(HeatPumpModeParams(ambient_c=2.0, wetbulb_c=1.0))
    state, infos = run(cold, 1, 2, t0=50.0)
    assert int(state.plant.device) == 0 and infos[0]["heat_wh"] == 0.0  # locked out: the compressor may not run
    held = validate_params(HeatPumpModeParams(min_on_s=600.0))
    state, infos = run(held, [1, 2, 0, 0], 4, t0=50.0)
    assert int(state.plant.device) == COMPRESSOR  # its minimum run, whatever the action

    from jaxheat import scenarios
    from jaxheat.apps.gym import HeaterEnv
    from jaxheat.controllers import HostPolicy
    from jaxheat.controllers.ppo import PPOPolicy
    from jaxheat.policy.deploy import NumpyPolicy, export_policy
    from jaxheat.policy.networks import init_network, make_network
    from jaxheat.scenarios import daily
    from train import PPOConfig

    config = PPOConfig(scenario="jaxheat.scenarios.daily:HEAT_PUMP_MODES")
    assert type(scenarios.make(config.scenario).params()) is HeatPumpModeParams
    home = daily.scenario_params(HeatPumpModeParams(nodes=4, dt_s=120.0))  # its tank, on 4 nodes (quicker to compile)
    network = make_network(config, home, daily.OBSERVATION, daily.EPISODE)
    weights = init_network(network, jax.random.key(0))
    assert network.num_actions == 3 and weights["params"]["actor"]["Dense_2"]["kernel"].shape[-1] == 3
    policy = PPOPolicy.from_config(weights, config, home, daily.OBSERVATION, daily.EPISODE)
    exported = NumpyPolicy.load(export_policy(policy, tmp_path / "modes.npz"))
    assert exported.num_actions == 3
    tasks = Task(t0_c=50.0, target_c=45.0, deadline_steps=30, draw_l=jnp.zeros(30))
    ours = evaluate(HostPolicy.from_numpy(exported), home, tasks, trajectory=True)
    theirs = evaluate(policy, home, tasks, trajectory=True)
    np.testing.assert_array_equal(ours.trajectory["action"], theirs.trajectory["action"])
    assert HeaterEnv(params=HeatPumpModeParams()).action_space.n == 3


def test_the_cop_falls_as_the_tank_warms_so_an_hour_of_heating_costs_more_when_it_is_hot():
    params = validate_params(HeatPumpParams(upper_on_below_c=5.0, lower_backup_below_c=5.0))
    _, cool = run(params, 1, 10, t0=25.0)
    _, hot = run(params, 1, 10, t0=55.0)
    cop = lambda infos: sum(i["heat_wh"] for i in infos) / sum(i["elec_wh"] for i in infos)  # noqa: E731
    assert cop(cool) > cop(hot) + 0.5
    assert 2.0 < cop(hot) < cop(cool) < 6.0


def test_the_evaluator_meters_the_heat_pumps_own_energy_and_refuses_closed_form_controllers():
    params = validate_params(HeatPumpParams())
    draws = jnp.zeros(1440).at[420:430].set(10.0)
    tasks = Task(t0_c=50.0, target_c=55.0, deadline_steps=1440, draw_l=draws)
    ev = evaluate(Thermostat(setpoint_c=55.0, deadband_c=8.0), params, tasks, with_optimum=False)
    heat, elec = float(ev.metrics["heat_wh"]), float(ev.metrics["elec_wh"])
    assert 2.0 < heat / elec < 4.5  # COP, with the fan and standby in the meter
    assert float(ev.metrics["cold_l"]) == 0.0
    with pytest.raises(ValueError, match="LatestStart cannot run here.*HeatPumpWaterHeater"):
        evaluate(LatestStart(), params, tasks, with_optimum=False)
    assert plant_for(params).num_actions == 2


def test_a_cold_garage_locks_the_compressor_out_and_the_element_meters_the_heat():
    """Per-step conditions (Task.ambient_c, wetbulb_c): the same day in a 20 C room and in
    a garage that falls to 2 C at night: locked out (below 7.2 C), the unit heats with its
    element, at a COP of about 1, and meters far more electricity."""
    params = validate_params(HeatPumpParams())
    draws = jnp.zeros(720).at[200:210].set(10.0).at[560:570].set(10.0)
    hour = np.arange(720) * 120.0 / 3600.0
    garage = (10.0 + 8.0 * np.cos(2 * np.pi * (hour - 15.0) / 24.0)).astype(np.float32)  # 2 C at 03:00, 18 C at 15:00
    room = Task(t0_c=50.0, target_c=45.0, deadline_steps=720, draw_l=draws)
    cold = room.replace(ambient_c=garage, wetbulb_c=garage - 2.0)
    thermostat = Thermostat(setpoint_c=55.0, deadband_c=8.0)
    ev_room, ev_cold = (evaluate(thermostat, params, task) for task in (room, cold))  # no regret: a heat pump
    cop = lambda ev: float(ev["heat_wh"]) / float(ev["elec_wh"])  # noqa: E731
    assert cop(ev_room) > 2.0 > cop(ev_cold) and float(ev_cold["elec_wh"]) > 1.5 * float(ev_room["elec_wh"])
    state, _ = reset(jax.random.key(0), params, cold)
    assert float(observe(params, state)[2]) == pytest.approx(float(garage[0]))  # the observation shows the air
    with pytest.raises(ValueError, match=r"Task.wetbulb_c must be <= the ambient"):
        evaluate(thermostat, params, cold.replace(wetbulb_c=garage + 1.0))
    from jaxheat.plants.stratified import StratifiedParams

    with pytest.raises(ValueError, match=r"Task.wetbulb_c is a condition .* StratifiedParams does not have"):
        evaluate(thermostat, StratifiedParams(), cold)


@pytest.mark.parametrize(
    "field, value, message",
    [
        ("nodes", 1, r"HeatPumpParams.nodes must be >= 2"),
        ("cop_nominal", 0.0, r"HeatPumpParams.cop_nominal must be > 0"),
        ("wetbulb_c", 30.0, r"HeatPumpParams.wetbulb_c must be <= ambient_c"),
        ("lockout_high_c", 0.0, r"HeatPumpParams.lockout_high_c must be > lockout_low_c"),
        ("upper_element_height", None, r"HeatPumpParams.upper_element_height must be a height"),
    ],
)
def test_bad_heat_pump_fields_are_refused_by_name(field, value, message):
    with pytest.raises(ValueError, match=message):
        validate_params(HeatPumpParams(**{field: value}))


def test_a_three_action_policy_is_refused_on_a_two_action_plant_naming_the_action_count(tmp_path):
    """Its action 2 used to count as on, with --allow-outside-domain, or with a recorded domain
    edited to cover the tank; the refusal named heat_rise_c, not the action count."""
    from jaxheat.controllers import HostPolicy
    from jaxheat.controllers.ppo import PPOPolicy
    from jaxheat.policy.deploy import NumpyPolicy, export_policy
    from jaxheat.policy.networks import init_network, make_network
    from jaxheat.scenarios import daily
    from train import PPOConfig

    config = PPOConfig(scenario="jaxheat.scenarios.daily:HEAT_PUMP_MODES")
    home = daily.scenario_params(HeatPumpModeParams(nodes=4, dt_s=120.0))
    network = make_network(config, home, daily.OBSERVATION, daily.EPISODE)
    policy = PPOPolicy.from_config(init_network(network, jax.random.key(0)), config, home, daily.OBSERVATION)
    exported = NumpyPolicy.load(export_policy(policy, tmp_path / "modes.npz"), allow_outside_domain=True)
    two = daily.scenario_params(HeatPumpParams(nodes=4, dt_s=120.0))
    assert plant_for(two).num_actions == 2
    tasks = Task(t0_c=50.0, target_c=45.0, deadline_steps=30, draw_l=jnp.zeros(30))
    for controller in (policy, HostPolicy.from_numpy(exported)):
        with pytest.raises(ValueError, match=r"picks one of 3 actions \(0 to 2\), and this plant .* takes 2"):
            evaluate(controller, two, tasks, allow_outside_domain=True, with_optimum=False)
