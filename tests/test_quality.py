"""A short quality test per scenario (the fast tier): 200k PPO steps, about 10-15 s each.

The thresholds are loose, several times what these runs reach (measured: regret 3.7% of the
optimum's mean |return| on the paper's tasks, 8.7% on the tariff nights, 12.7% on the real
draw days), but far below what a trainer that does not learn gives: the paper's bang-bang
is at 112%, the tariff's bang-bang at 22%, the daily thermostat at 104%. The full recipes,
with the targets the README reports, are the slow tests.
"""

import jax
import numpy as np
import pytest

from jaxheat import scenarios
from jaxheat.controllers import Thermostat
from jaxheat.controllers.ppo import PPOPolicy
from jaxheat.evaluation.comfort import thermostat_frontier
from jaxheat.evaluation.evaluator import evaluate
from train import PPOConfig
from train.loop import held_out_tanks
from train.trainer import make_train, scenario_distribution, scenario_params

# A short run learns at the base rate: the tariff recipe's 5e-4 is for its 8M steps (at 200k it left
# 23% regret, where 1e-3 leaves 8.7%).
SHORT = dict(
    num_envs=64, num_steps=32, num_minibatches=4, chunk_updates=10, total_timesteps=200_000, learning_rate=1e-3
)
# scenario -> (held-out tasks scored, largest regret share, smallest on_target rate or None, most cold litres a day)
LIMITS = {"paper": (64, 0.15, 0.7, None), "tariff": (16, 0.15, None, None), "daily": (8, 0.4, None, 5.0)}


@pytest.mark.parametrize("name", sorted(LIMITS))
def test_a_short_run_of_every_scenario_learns(name):
    n_tasks, max_regret_share, min_on_target, max_cold_l = LIMITS[name]
    config = PPOConfig(scenario=name, **SHORT)
    params = scenario_params(config)
    runner, _ = jax.jit(make_train(config, params, scenario_distribution(config)))(jax.random.key(0))
    policy = PPOPolicy.from_config(runner.network, config, params)
    scenario = scenarios.make(name)
    ev = evaluate(policy, params, scenario.held_out_tasks(n_tasks), **scenario.specs)
    regret_share = float(np.mean(ev["regret"])) / abs(float(np.mean(ev["optimal_return"])))
    assert regret_share <= max_regret_share, f"{name}: regret {regret_share:.3f} of the optimum's |return|"
    if min_on_target is not None:
        assert np.mean(ev["on_target"]) >= min_on_target
    if max_cold_l is not None:
        assert np.mean(ev["cold_l"]) <= max_cold_l


def test_every_registered_builtin_scenario_has_a_quality_test():
    assert set(scenarios.demo_names()) <= set(LIMITS) | {"home"}
    assert set(scenarios.names()) <= set(LIMITS) | set(PLANT_LIMITS) | set(TARIFF_PLANT_LIMITS) | {"weeks", "home"}


def test_a_short_run_on_the_past_alone_learns_to_serve_the_weeks():
    """weeks: PPO on the history for 20k steps, on a held-out household's two weeks, against
    the 60 C thermostat (no optimum: two weeks of it cost more than the run). Measured: 0.86x
    the thermostat's net heat and 56.8 L a day below 45 C (the thermostat 10.9 L; 50k steps on
    2 households: 0.87x, 58.6 L); never heating serves 89.3 L a day cold, always heating takes
    1.27x the net heat."""
    config = PPOConfig(scenario="weeks", **{**SHORT, "total_timesteps": 20_000})
    params = scenario_params(config)
    runner, _ = jax.jit(make_train(config, params, scenario_distribution(config)))(jax.random.key(0))
    weeks = scenarios.make("weeks")
    tasks = weeks.held_out_tasks(1)
    policy = PPOPolicy.from_config(runner.network, config, params)
    ev = evaluate(policy, params, tasks, with_optimum=False, **weeks.specs)
    thermostat = evaluate(Thermostat(60.0, 5.0), params, tasks, with_optimum=False, **weeks.specs)
    days = 14
    share = float(np.mean(ev["net_heat_wh"])) / float(np.mean(thermostat["net_heat_wh"]))
    assert share <= 1.0, f"weeks: net heat {share:.2f} of the thermostat's"
    assert float(np.mean(ev["cold_l"])) / days <= 75.0


def test_a_short_run_for_any_home_learns_to_keep_the_tank_warm():
    """home: PPO for 20k steps on held-out home tanks, two pairs, against thermostats (no
    optimum: two weeks of it cost more than the run). Measured: return -199 EUR per pair (cost
    15.4 EUR, 941 L below 45 C); the 45 C thermostat (the comfort minimum) -273 (15.1 EUR,
    1,313 L), the 60 C one -49.5 (18.3 EUR, 90 L), the 80 C one -22.3 (22.3 EUR, 0 L); 50k
    steps: -187. The full recipe is the home report (README)."""
    config = PPOConfig(scenario="home", **{**SHORT, "total_timesteps": 20_000})
    params = scenario_params(config)
    runner, _ = jax.jit(make_train(config, params, scenario_distribution(config)))(jax.random.key(0))
    home = scenarios.make("home")
    tasks = home.held_out_tasks(2)
    tanks = held_out_tanks(config, params, 2)
    ev = evaluate(PPOPolicy.from_config(runner.network, config, params), tanks, tasks, with_optimum=False, **home.specs)
    thermostats = thermostat_frontier(tanks, tasks, grid_c=(45.0, 80.0, 35.0)).metrics  # 45 and 80 C, in one run
    lowest, hottest = ({name: v[i] for name, v in thermostats.items()} for i in (0, 1))
    assert float(np.mean(ev["episode_return"])) > float(np.mean(lowest["episode_return"])) + 30.0
    assert float(np.mean(ev["cost"])) < float(np.mean(hottest["cost"]))


# plant scenario -> (the energy it saves on: net heat or metered electricity, largest share of
# the 60 C thermostat's, most cold litres a day). On 8 held-out days a 100k-step run measured 0.83x of the
# thermostat's net heat and 0 L on the stratified tank, 0.44x of its electricity and 0 L on
# the heat pump; the test's 50k-step run measured 0.86x and 0 L, 0.44x and 0 L on its 4 days;
# never heating serves 14.6 L and 3.1 L cold a day, always heating 1.6x and 4x the energy.
# The three-action heat pump's 50k-step run measured 0.52x, 0.68x and 0.65x (seeds 0-2) and
# 0 L, with the learner's comfort x1 and x0.3 (its recipe) alike; rewarded on delivered heat
# instead of metered kWh, PPO ran the element and metered 1.04x the thermostat's electricity
# (4M steps).
PLANT_LIMITS = {
    "daily-stratified": ("net_heat_wh", 0.95, 2.0),
    "daily-heat-pump": ("elec_wh", 0.8, 1.5),
    "daily-heat-pump-modes": ("elec_wh", 0.8, 1.5),
}


@pytest.mark.parametrize("name", sorted(PLANT_LIMITS))
def test_a_short_run_learns_on_each_plant_scenario(name):
    """The plants have no exact optimum: PPO is held to the 60 C thermostat instead."""
    energy, max_share, max_cold_l = PLANT_LIMITS[name]
    config = PPOConfig(scenario=name, **{**SHORT, "total_timesteps": 50_000})  # 100k measured too: see above
    params = scenario_params(config)
    runner, _ = jax.jit(make_train(config, params, scenario_distribution(config)))(jax.random.key(0))
    scenario = scenarios.make(name)
    tasks = scenario.held_out_tasks(4)
    with pytest.warns(UserWarning, match="no regret in these results"):  # no optimum solves this plant
        ev = evaluate(PPOPolicy.from_config(runner.network, config, params), params, tasks, **scenario.specs)
    thermostat = evaluate(Thermostat(60.0, 5.0), params, tasks, with_optimum=False, **scenario.specs)
    assert "regret" not in ev.metrics
    share = float(np.mean(ev[energy])) / float(np.mean(thermostat[energy]))
    assert share <= max_share, f"{name}: {energy} {share:.2f} of the thermostat's"
    assert float(np.mean(ev["cold_l"])) <= max_cold_l


# tariff plant scenario -> the one-node model a model-based cheapest-steps plans with (the home
# tank's, with the element's power; for the heat pump, about what its compressor delivers)
# and the largest share of bang-bang's cost. Measured on 8 held-out nights: 0.82x on the
# stratified tank and 0.74x on the heat pump, every night on target.
TARIFF_PLANT_LIMITS = {"tariff-stratified": (3000.0, 0.9), "tariff-heat-pump": (1800.0, 0.85)}


@pytest.mark.parametrize("name", sorted(TARIFF_PLANT_LIMITS))
def test_a_price_aware_controller_is_cheaper_than_bang_bang_on_each_tariff_plant(name):
    """No optimum solves these plants: cheapest-steps on a one-node model of the plant
    (PlanWith, MPC) is held to bang-bang, on the same nights and targets."""
    from jaxheat.controllers import BangBang, CheapestSteps, PlanWith
    from jaxheat.scenarios import tariff

    power_w, max_share = TARIFF_PLANT_LIMITS[name]
    scenario = scenarios.make(name)
    params, tasks = scenario.params(), scenario.held_out_tasks(8)
    model = tariff.scenario_params().replace(power_on_w=power_w)
    baseline = evaluate(BangBang(), params, tasks, with_optimum=False)
    planned = evaluate(PlanWith(CheapestSteps(), model), params, tasks, with_optimum=False)
    share = float(np.mean(planned["cost"])) / float(np.mean(baseline["cost"]))
    assert share <= max_share, f"{name}: cost {share:.2f} of bang-bang's"
    assert float(np.mean(planned["on_target"])) >= 7 / 8
