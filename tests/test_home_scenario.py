"""The home scenario (jaxheat.scenarios.home): any home tank as identified, day-ahead prices, the past draws."""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxheat
from jaxheat import scenarios
from jaxheat.evaluation.evaluator import evaluate
from jaxheat.policy.deploy import NumpyPolicy, export_policy
from jaxheat.policy.features import feature_set, policy_inputs
from jaxheat.policy.networks import network_observation
from jaxheat.scenarios import home

SPECS = dict(episode=home.EPISODE, observation=home.OBSERVATION)  # the home scenario's
STEPS = 2 * 720  # two days of the held-out pairs: enough to see the history and the prices act


def _real_days(n: int):
    """``n`` home tasks on real VDI 4655 weeks (cheap: no households to generate), each on a
    held-out fortnight of prices in turn, as :func:`jaxheat.scenarios.home.held_out_tasks` builds them."""
    from jaxheat.scenarios import daily
    from jaxheat.world.draws import vdi_week

    tasks = daily.day_tasks(np.stack([np.tile(vdi_week(region=1 + i, season="W"), 2) for i in range(n)]))
    bank = home.price_bank(held_out=True)
    rows = np.arange(n) % len(bank)
    return tasks.replace(price=bank.price[rows], carbon=bank.carbon[rows])


def _short(tasks, steps=STEPS):
    """The tasks cut to their first ``steps`` (prices kept 12 h beyond, as the observation reads them)."""
    return tasks.replace(
        deadline_steps=np.full(np.shape(tasks.t0_c), steps, np.int32),
        draw_l=tasks.draw_l[:, :steps],
        price=tasks.price[:, : steps + home.PRICE_FORECAST_STEPS],
        carbon=tasks.carbon[:, : steps + home.PRICE_FORECAST_STEPS],
    )


def _policy(hidden=(16,), seed=3):
    from jaxheat.controllers.ppo import PPOPolicy
    from jaxheat.policy.networks import init_network, make_network
    from train.config import PPOConfig

    config = PPOConfig(scenario="home", hidden=hidden)
    params = scenarios.make("home").params()
    network = init_network(make_network(config, params, home.OBSERVATION, home.EPISODE), jax.random.key(seed))
    return PPOPolicy.from_config(network, config, params, home.OBSERVATION, home.EPISODE), params


def _tanks(n, params, seed=0):
    return scenarios.tank_set("home").sample(jax.random.key(seed), n, params)


def test_the_home_tanks_are_told_with_identifys_error_and_the_physics_never_reads_it():
    errors = home.identification_errors(12)
    assert np.all(np.abs(errors) < 0.1)
    assert 0.3 * home.IDENTIFICATION_ERROR < float(np.std(errors)) < 3 * home.IDENTIFICATION_ERROR
    params = scenarios.make("home").params()
    tanks = _tanks(4000, params)
    for name in ("id_loss_error", "id_rise_error"):
        told = np.asarray(getattr(tanks, name))
        assert abs(float(np.std(told)) / home.IDENTIFICATION_ERROR - 1) < 0.1 and np.max(np.abs(told)) <= 0.04
    mass = np.asarray(tanks.mass_kg)
    assert mass.min() >= 80 and mass.max() <= 300
    # the physics: the same tank told the truth or not heats and cools alike
    one = jax.tree.map(lambda x: x[:2], tanks)
    truth = one.replace(id_loss_error=jnp.zeros(2), id_rise_error=jnp.zeros(2))
    tasks = _short(_real_days(2), 60)

    @jax.jit
    def sixty_steps(p):  # one compilation serves both params
        state, _ = jaxheat.reset(jax.random.key(0), p, tasks, **SPECS)
        return jax.lax.fori_loop(0, 60, lambda t, s: jaxheat.step(p, s, jnp.full(2, t % 2), **SPECS)[0], state).temp_c

    temps = [np.asarray(sixty_steps(p)) for p in (one, truth)]
    np.testing.assert_array_equal(*temps)
    # what the policy reads: the told constants
    told = np.asarray(network_observation("home", one, jnp.zeros((2, feature_set("home").sensor_width(360)))))[:, -3:]
    np.testing.assert_allclose(
        told[:, 0], np.asarray(truth.loss_factor) * (1 + np.asarray(one.id_loss_error)), rtol=1e-6
    )
    np.testing.assert_allclose(
        told[:, 1], np.asarray(truth.heat_rise_c) * (1 + np.asarray(one.id_rise_error)), rtol=1e-6
    )
    np.testing.assert_allclose(told[:, 2], np.asarray(one.mass_kg), rtol=1e-6)
    with pytest.raises(ValueError, match="HeaterParams.id_loss_error must be in"):
        jaxheat.validate_params(params.replace(id_loss_error=0.7))


@pytest.mark.slow  # test budget; its fast sibling: the exported home policy acts as the JAX one, step for step
def test_the_home_inputs_are_the_same_in_numpy_and_jax():
    params = scenarios.make("home").params()
    tanks = _tanks(3, params, seed=1)
    state, obs = jaxheat.reset(jax.random.key(0), tanks, _short(_real_days(3)), **SPECS)
    state = jax.lax.fori_loop(0, 40, lambda t, s: jaxheat.step(tanks, s, jnp.ones(3, jnp.int32), **SPECS)[0], state)
    obs = jaxheat.episode.env.observe(tanks, state, home.OBSERVATION)
    full = network_observation("home", tanks, obs)
    policy, _ = _policy()
    kwargs = dict(
        features="home",
        obs_center=policy.obs_center,
        obs_scale=policy.obs_scale,
        loss_factor=0.0,
        heat_rise_c=0.0,
        forecast_steps=360,
        costs=policy.costs,
    )
    with_jax = np.asarray(policy_inputs(full, xp=jnp, **kwargs))
    with_numpy = policy_inputs(np.asarray(full), xp=np, **kwargs)
    assert with_jax.shape == (3, feature_set("home").num_inputs(360)) and np.all(np.isfinite(with_numpy))
    np.testing.assert_allclose(with_numpy, with_jax, rtol=1e-5, atol=1e-5)


def test_a_home_policy_reads_prices_and_the_past_but_never_the_draws_to_come(tmp_path):
    policy, params = _policy()
    assert policy.knows(home.OBSERVATION) is jaxheat.HISTORY
    tasks = _short(_real_days(1))
    cut = 700
    changed = np.asarray(tasks.draw_l).copy()
    changed[0, cut:] = np.where(np.arange(STEPS - cut) % 9 == 0, 12.0, 0.0)
    dearer = np.asarray(tasks.price).copy()
    dearer[0, cut:] += 0.3  # a price spike from step `cut` on: seen 12 h ahead
    both = tasks.replace(
        draw_l=np.concatenate([tasks.draw_l, changed]),
        price=np.concatenate([tasks.price, dearer]),
        carbon=np.concatenate([tasks.carbon, tasks.carbon]),
        t0_c=np.repeat(tasks.t0_c, 2),
        target_c=np.repeat(tasks.target_c, 2),
        deadline_steps=np.repeat(tasks.deadline_steps, 2),
    )
    tank = jax.tree.map(lambda x: jnp.repeat(x, 2), _tanks(1, params, seed=2))
    draws_only = both.replace(price=np.concatenate([tasks.price, tasks.price]))
    actions = np.asarray(
        evaluate(policy, tank, draws_only, trajectory=True, with_optimum=False, **SPECS).trajectory["action"]
    )
    assert np.array_equal(actions[0, : cut + 1], actions[1, : cut + 1]) and not np.array_equal(actions[0], actions[1])
    prices_only = both.replace(draw_l=np.concatenate([tasks.draw_l, tasks.draw_l]))
    actions = np.asarray(
        evaluate(policy, tank, prices_only, trajectory=True, with_optimum=False, **SPECS).trajectory["action"]
    )
    ahead = cut - home.PRICE_FORECAST_STEPS
    assert np.array_equal(actions[0, : ahead + 1], actions[1, : ahead + 1])  # the spike enters the forecast 12 h before
    # and what it reads of the prices ahead moves its logits (an untrained network's argmax may not flip)
    cheap_nights = np.asarray(tasks.price) * (1.0 + 0.8 * np.cos(np.arange(np.shape(tasks.price)[-1]) * np.pi / 360))
    _, obs = jaxheat.reset(
        jax.random.key(0), tank, prices_only.replace(price=np.concatenate([tasks.price, cheap_nights])), **SPECS
    )
    numpy_policy = NumpyPolicy.load(export_policy(policy, tmp_path / "home.npz"))
    told = {name: float(np.asarray(getattr(tank, name))[0]) for name in jaxheat.core.params.PARAM_FIELDS}
    logits = numpy_policy.logits(np.asarray(obs), tank=told)
    assert np.abs(logits[0] - logits[1]).max() > 1e-3


def test_an_exported_home_policy_steps_on_prices_and_its_tank_as_the_jax_policy(tmp_path):
    policy, params = _policy(hidden=(32,), seed=5)
    numpy_policy = NumpyPolicy.load(export_policy(policy, tmp_path / "home.npz"))
    spec = json.loads(str(np.load(tmp_path / "home.npz")["spec"]))
    assert spec["history"]["bin_steps"] == 15 and spec["feature_spec"]["tank_constants"] == [
        "loss_factor",
        "heat_rise_c",
        "mass_kg",
    ]
    tasks = _short(_real_days(1))
    tank_params = _tanks(1, params, seed=4)
    ev = evaluate(policy, tank_params, tasks, trajectory=True, with_optimum=False, **SPECS)
    temps, actions = np.asarray(ev.trajectory["temp_c"][0]), np.asarray(ev.trajectory["action"][0])
    assert 10 < actions.sum() < actions.size - 10  # it switches
    tank = {name: float(np.asarray(getattr(tank_params, name))[0]) for name in jaxheat.core.params.PARAM_FIELDS}
    draws, price = np.asarray(tasks.draw_l[0]), np.asarray(tasks.price[0])
    carbon = np.asarray(tasks.carbon[0])
    k = home.PRICE_FORECAST_STEPS
    numpy_policy.reset_history()
    chosen = [
        numpy_policy.step(
            float(temps[t]),
            float(draws[t - 1]) if t else 0.0,
            ambient_c=tank["ambient_c"],
            price_ahead=price[t : t + k],
            carbon_ahead=carbon[t : t + k],
            tank=tank,
        )
        for t in range(STEPS)
    ]
    assert np.array_equal(chosen, actions)
    with pytest.raises(ValueError, match="reads the prices of the next 360 steps"):
        numpy_policy.step(50.0, 0.0, tank=tank)
    with pytest.raises(ValueError, match="price_ahead must be 360 finite values"):
        numpy_policy.step(50.0, 0.0, price_ahead=price[:10], tank=tank)
    steps_before = numpy_policy._history["t"]
    with pytest.raises(ValueError, match="give the tank"):
        numpy_policy.step(50.0, 0.0, price_ahead=price[:k])
    assert numpy_policy._history["t"] == steps_before  # a refused step leaves the history as it was


def test_the_home_tasks_hold_out_their_fortnights_and_name_a_two_rate_tariff():
    train_starts = set(home._training_starts().tolist())
    assert train_starts
    held = home.HELD_OUT_WEEKS
    for start in train_starts:  # no training fortnight touches a held-out week's fortnight
        week = start // home.WEEK_HOURS
        assert all(not (week - 1 <= h <= week + 1) for h in held)
    assert len(home.price_bank(held_out=True)) == len(held) and len(home.price_bank()) >= 30
    scenario = scenarios.make("home")
    tasks = scenario.tasks_named("two-rate:3")
    assert np.shape(tasks.price) == (3, 2 * 7 * 720) and len(np.unique(np.asarray(tasks.price))) == 2
    with pytest.raises(ValueError, match="two-rate:N need a whole number"):
        scenario.tasks_named("two-rate:x")
    assert scenario.check_features("home") == "home"
    with pytest.raises(ValueError, match="do not read the observation"):
        scenario.check_features("daily-history")


def test_the_stored_shaping_asks_the_heat_the_tank_must_hold_now():
    """Phi = -30 L * w_comfort * max(0, shortfall): "draws" credits the heating before each
    draw (a tank at the comfort minimum lacks nothing until a draw is near); "stored" does
    not, so it asks for the whole heat the draws ahead take, now."""
    from train.shaping import SHORTFALL_LITRES, draw_potential

    params = scenarios.make("home").params()
    draws = np.zeros((1, 2 * 720), np.float32)
    draws[0, 3 * 15] = 60.0  # 60 L in the fourth half hour from now
    state, _ = jaxheat.reset(
        jax.random.key(0), params, jaxheat.Task(t0_c=48.0, target_c=45.0, deadline_steps=1440, draw_l=draws), **SPECS
    )
    assert float(state.temp_c[0]) == 48.0
    mass, mains = float(params.mass_kg), float(params.mains_c)
    need_c = mains + (45.0 - mains) * np.exp(
        60.0 / mass
    )  # the tank's temperature that serves the draw's last litre hot
    scale = -SHORTFALL_LITRES * float(params.w_comfort)
    np.testing.assert_allclose(
        float(draw_potential(params, state, home.OBSERVATION, recovery=False)[0]), scale * (need_c - 48.0), rtol=1e-4
    )
    recovered = need_c - 3 * 15 * float(params.heat_rise_c) - 48.0  # full power for three half hours first
    assert recovered < 0 and float(draw_potential(params, state, home.OBSERVATION)[0]) == 0.0
    hot, _ = jaxheat.reset(
        jax.random.key(0),
        params,
        jaxheat.Task(t0_c=need_c + 1.0, target_c=45.0, deadline_steps=1440, draw_l=draws),
        **SPECS,
    )
    assert float(draw_potential(params, hot, home.OBSERVATION, recovery=False)[0]) == 0.0


@pytest.mark.slow  # about 3 minutes; its fast siblings: the tests above and the home quality test
def test_the_home_report_writes_every_controller_and_its_targets_from_the_command_line(tmp_path):
    from jaxheat.apps.cli import main

    out = tmp_path / "home"
    assert (
        main(
            [
                "reproduce",
                "--scenario",
                "home",
                "--runs-dir",
                str(tmp_path / "runs"),
                "--out",
                str(out),
                "--held-out",
                "1",
                "--ppo-steps",
                "100000",
                "--num-seeds",
                "2",
                "--distill-iterations",
                "1",
            ]
        )
        == 0
    )
    rows = (out / "table.csv").read_text().splitlines()
    assert len(rows) == 1 + 2 * (5 + 2 + 2) and rows[0].startswith("set,controller,knows")  # 5 + 2 learners x 2
    goal = json.loads((out / "targets.json").read_text())
    assert set(goal) == {"history PPO", "distilled from the causal optimum"}
    for per_set in goal.values():
        assert set(per_set) == {"households", "two-rate"}
        assert all(g["seeds"] == 2 and isinstance(g["met_vs_causal"], bool) for g in per_set.values())
    assert {g["gap_mean_limit"] for g in (goal["history PPO"]["households"], goal["history PPO"]["two-rate"])} == {
        2.0,
        3.0,
    }
    seeds = (out / "ppo_seeds.csv").read_text().splitlines()
    assert len(seeds) == 1 + 2 * 4 and seeds[0].startswith("set,controller")
    assert "a short run, not the recipe's" in (out / "README.md").read_text()
