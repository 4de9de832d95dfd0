"""The daily scenario end to end: the Gymnasium env, the heuristics, PPO with its draw
forecast (trained, exported, run with NumPy), the command line and the reproduction."""

import csv
import json
from functools import partial

import gymnasium as gym
import jax
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import jaxheat
from jaxheat.apps.cli import main
from jaxheat.controllers import Constant, JustInTime, Optimal, Thermostat
from jaxheat.evaluation import evaluator
from jaxheat.scenarios import daily
from train.config import PPOConfig
from train.loop import train_run

SPECS = dict(episode=daily.EPISODE, observation=daily.OBSERVATION)  # the daily scenario's
evaluate = partial(evaluator.evaluate, **SPECS)

TINY_DAILY = PPOConfig(
    scenario="daily",
    total_timesteps=2 * 2 * 16 * 8,
    num_envs=16,
    num_steps=8,
    num_minibatches=2,
    update_epochs=1,
    chunk_updates=2,
    eval_tasks=4,
    eval_every_chunks=1,
    hidden=(8, 8),
)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    run = tmp_path_factory.mktemp("daily") / "run"
    train_run(TINY_DAILY, run, progress=False, params=daily.scenario_params())
    return run


@pytest.mark.slow  # test budget: 12 s; the registered daily env's space is checked in test_weeks.py
def test_the_daily_env_is_registered_truncates_at_midnight_and_passes_the_checker():
    env = gym.make(jaxheat.DAILY_ENV_ID)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (4 + 3 + daily.FORECAST_BINS,) and env.observation_space.contains(obs)
    steps, terminated, truncated = 0, False, False
    while not (terminated or truncated):
        obs, reward, terminated, truncated, info = env.step(int(obs[0] < 50.0))
        steps += 1
    assert (steps, terminated, truncated) == (daily.DAY_STEPS, False, True)
    assert {"draw_l", "cold_l", "deficit_cl", "overdue_s"} <= set(info)
    check_env(env.unwrapped, skip_render_check=True)
    vec = gym.make_vec(jaxheat.DAILY_ENV_ID, num_envs=3, vectorization_mode="vector_entry_point")
    vec.reset(seed=1)
    for _ in range(daily.DAY_STEPS):
        _, _, terminated, truncated, infos = vec.step(np.ones(3, int))
    assert truncated.all() and not terminated.any() and infos["_final_obs"].all()


def test_the_gym_env_refuses_draws_larger_than_its_tank():
    with pytest.raises(ValueError, match="Task.draw_l"):
        gym.make(jaxheat.DAILY_ENV_ID).reset(options={"draw_l": np.full(daily.DAY_STEPS, 500.0)})
    with pytest.raises(ValueError, match="Task.draw_l"):
        gym.make(jaxheat.DAILY_ENV_ID, draw_l=np.full(daily.DAY_STEPS, -1.0))


def test_the_observation_holds_the_clock_and_the_draws_ahead():
    params = daily.scenario_params()
    draws = np.zeros(daily.DAY_STEPS, np.float32)
    draws[40:45] = 6.0  # 30 litres in the third half hour
    state, obs = jaxheat.reset(jax.random.key(0), params, daily.day_tasks(draws[None]), **SPECS)
    obs = np.asarray(obs)[0]
    np.testing.assert_allclose(obs[4:7], [0.0, 1.0, 0.0], atol=1e-6)  # midnight, just disinfected
    np.testing.assert_allclose(obs[7:10], [0.0, 0.0, 30.0])
    six_hours = jax.jit(lambda s: jax.lax.fori_loop(0, 180, lambda _, s: jaxheat.step(params, s, 0, **SPECS)[0], s))
    state = six_hours(state)
    obs = jaxheat.observe(params, state, daily.OBSERVATION)
    np.testing.assert_allclose(np.asarray(obs)[0, 4:6], [1.0, 0.0], atol=1e-5)


@pytest.mark.slow  # test budget: docs/daily.md's block (test_docs, fast) holds the same claim on real days
def test_just_in_time_serves_the_draws_with_less_energy_than_the_thermostat():
    params = daily.scenario_params()
    tasks = daily.held_out_tasks(30)
    optimum = evaluate(Optimal(), params, tasks, with_optimum=False)
    runs = {
        name: evaluate(c, params, tasks, optimum=optimum)
        for name, c in (("off", Constant(0)), ("thermostat", Thermostat()), ("jit", JustInTime()))
    }
    assert runs["jit"]["cold_l"].mean() < runs["thermostat"]["cold_l"].mean() < runs["off"]["cold_l"].mean()
    assert runs["jit"]["net_heat_wh"].mean() < runs["thermostat"]["net_heat_wh"].mean()
    for ev in runs.values():  # the optimum is the best return of them all
        assert np.all(ev["regret"] >= -1e-5)
    with pytest.raises(ValueError, match="draw forecast"):  # an observation without draw bins
        evaluator.evaluate(JustInTime(), jaxheat.home_tank(), tasks, with_optimum=False, episode=daily.EPISODE)


# test budget: exported policies act as their JAX checkpoint in the fast tier on the paper (test_train), on the
# home features with history and prices (test_home_scenario) and through HostPolicy (test_host_policy)
@pytest.mark.slow
def test_a_daily_policy_acts_the_same_exported_to_numpy(tiny_run, tmp_path):
    from jaxheat.episode.env import init_state, observe, step
    from jaxheat.policy.deploy import NumpyPolicy, export_policy
    from train.checkpoint import load_policy

    policy = load_policy(tiny_run)
    assert policy.features == "daily" and policy.forecast_steps == daily.FORECAST_BINS
    numpy_policy = NumpyPolicy.load(export_policy(policy, tmp_path / "p.npz"))
    params = daily.scenario_params()
    state = init_state(daily.held_out_tasks(4))
    act = jax.jit(jax.vmap(policy.act, in_axes=(None, 0, None)))
    nine_steps = jax.jit(lambda s, a: jax.lax.fori_loop(0, 9, lambda _, s: step(params, s, a, **SPECS)[0], s))
    for _ in range(0, daily.DAY_STEPS, 9):
        obs = np.asarray(observe(params, state, daily.OBSERVATION))
        actions = np.asarray(act(params, state, jax.random.key(0)))
        np.testing.assert_array_equal(numpy_policy.act(obs), actions)
        state = nine_steps(state, actions)
    with pytest.raises(ValueError, match="bins of litres"):
        numpy_policy.act(np.zeros(4))


@pytest.mark.slow  # test budget: the CLI trains and evaluates in the fast tier on the paper (test_train_cli) and a toy scenario (test_scenarios)
def test_cli_evaluates_and_trains_on_the_daily_scenario(tiny_run, tmp_path, capsys):
    assert (
        main(
            [
                "evaluate",
                "--scenario",
                "daily",
                "--controller",
                "thermostat",
                "--n-tasks",
                "6",
                "--no-progress",
                "--out",
                str(tmp_path / "t.csv"),
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert "VDI 4655" in text and "cold_l" in text and "legionella_ok" in text
    rows = list(csv.DictReader((tmp_path / "t.csv").open()))
    assert len(rows) == 6 and float(rows[0]["draw_l"]) > 0
    assert (
        main(
            [
                "train",
                "--scenario",
                "daily",
                "--total-timesteps",
                "512",
                "--num-envs",
                "16",
                "--num-steps",
                "8",
                "--num-minibatches",
                "2",
                "--chunk-updates",
                "2",
                "--eval-tasks",
                "4",
                "--hidden",
                "8,8",
                "--no-progress",
                "--runs-dir",
                str(tmp_path),
                "--name",
                "d",
            ]
        )
        == 0
    )
    assert "on the held-out real draw days" in capsys.readouterr().out
    with pytest.raises(SystemExit, match="evaluate it with --scenario daily"):
        main(["evaluate", "--controller", "ppo", "--checkpoint", str(tmp_path / "d"), "--n-tasks", "4"])


def test_daily_training_refuses_what_does_not_fit():
    with pytest.raises(ValueError, match="features 'daily'"):
        PPOConfig(scenario="daily", features="physics")
    with pytest.raises(ValueError, match="go with scenario 'daily'"):
        PPOConfig(features="daily")
    assert PPOConfig(scenario="daily").gamma < 1.0


@pytest.mark.slow
def test_daily_reproduction_writes_its_table_week_figure_and_readme(tiny_run, tmp_path):
    out = tmp_path / "daily"
    assert (
        main(
            [
                "reproduce",
                "--scenario",
                "daily",
                "--checkpoint",
                str(tiny_run),
                "--mcts-days",
                "1",
                "--mcts-simulations",
                "4",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    for name in ("table.md", "table.csv", "README.md", "daily_week.png", "summary.json", "ppo_seeds.csv"):
        assert (out / name).stat().st_size > 0
    (seed,) = csv.DictReader((out / "ppo_seeds.csv").open())  # a loaded --checkpoint is one policy
    real_rows = {r["controller"]: r for r in csv.DictReader((out / "table.csv").open()) if r["days"] == "vdi-4655-real"}
    matched_kwh, ppo_kwh = (float(real_rows[n]["net_heat_kwh"]) for n in ("thermostat-matched", "ppo"))
    assert seed["controller"] == "ppo" and float(seed["net_saving_vs_matched_pct"]) == pytest.approx(
        100 * (1 - ppo_kwh / matched_kwh), abs=0.05
    )  # the first seed's match is the table's thermostat-matched row
    rows = list(csv.DictReader((out / "table.csv").open()))
    assert {r["days"] for r in rows} == {"vdi-4655-real", "generated", "vdi-4655-week"}
    real = {r["controller"]: r for r in rows if r["days"] == "vdi-4655-real"}
    assert {"thermostat", "thermostat-50", "thermostat-matched", "just-in-time", "ppo", "optimum", "mcts-mctx"} <= set(
        real
    )
    assert float(real["thermostat-matched"]["cold_l"]) <= float(real["ppo"]["cold_l"])  # the comfort-matched baseline
    assert float(real["optimum"]["regret_pct"]) == 0.0 and float(real["thermostat"]["regret_pct"]) > 0
    assert json.loads((out / "summary.json").read_text())["targets"]["ceiling_pct"] > 0
    readme = (out / "README.md").read_text()
    assert "Targets" in readme and "comfort-matched thermostat" in readme


def test_more_days_than_the_real_ones_are_described_as_taken_in_turn(capsys):
    from jaxheat.apps.cli import main

    assert (
        main(
            [
                "evaluate",
                "--scenario",
                "daily",
                "--controller",
                "thermostat",
                "--n-tasks",
                "300",
                "--no-optimum",
                "--no-progress",
            ]
        )
        == 0
    )
    assert "300 days taken in turn from the 150 real VDI 4655 draw days" in capsys.readouterr().out


def test_the_comfort_matched_thermostat_is_the_lowest_setpoint_that_serves_as_little_cold_water():
    from jaxheat.evaluation.comfort import comfort_matched_thermostat

    params, tasks = (
        daily.scenario_params(mass_kg=100.0, tap_c=0.0),
        daily.held_out_tasks(12),
    )  # small, untempered: cold at 60
    cold = lambda setpoint: float(  # noqa: E731
        np.mean(
            evaluate(
                Thermostat(setpoint, 5.0),
                params,
                tasks,
                with_optimum=False,
            )["cold_l"]
        )
    )
    target = cold(62.0)  # a controller that serves what the 62 degC thermostat serves
    match = comfort_matched_thermostat(params, tasks, target, grid_c=(55.0, 70.0, 0.5))
    assert match.matched and match.setpoint_c <= 62.0 and cold(match.setpoint_c) <= target
    assert cold(match.setpoint_c - 0.5) > target  # the grid point below serves more
    assert match.label == f"thermostat matched at {match.setpoint_c:g} degC"
    unmatched = comfort_matched_thermostat(params, tasks, 1.0, grid_c=(78.0, 80.0, 1.0))  # 80 degC still serves ~7 L
    assert (unmatched.matched, unmatched.setpoint_c) == (False, 80.0) and "unmatched" in unmatched.label
    with pytest.raises(ValueError, match="cold_l must be a number of litres >= 0"):
        comfort_matched_thermostat(params, tasks, -1.0)


def test_a_households_draws_per_minute_run_as_one_continuing_task(tmp_path, capsys):
    minutes = np.zeros(1440)
    minutes[[420, 421, 422, 1200]] = [8.0, 8.0, 8.0, 5.5]  # a 3-minute shower at 07:00 and a tap at 20:00
    path = tmp_path / "home.csv"
    path.write_text("litres\n" + "\n".join(f"{v:g}" for v in minutes) + "\n")
    steps = daily.minutes_to_steps(minutes)
    assert steps.shape == (720,) and steps[210] == 16.0 and steps[211] == 8.0 and steps.sum() == minutes.sum()
    out = tmp_path / "t.json"
    assert (
        main(
            [
                "evaluate",
                "--scenario",
                "daily",
                "--controller",
                "thermostat",
                "--draws",
                str(path),
                "--no-optimum",
                "--no-progress",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    assert "29.5 L drawn" in capsys.readouterr().out  # the one task's totals line
    assert json.loads(out.read_text())[0]["draw_l_mean"] == pytest.approx(29.5)
    path.write_text("litres\n" + "\n".join(["1"] * 1441) + "\n")
    with pytest.raises(SystemExit, match="1441 minutes of draws are not a whole number of 120 s steps"):
        main(["evaluate", "--scenario", "daily", "--draws", str(path), "--no-optimum"])
    with pytest.raises(SystemExit, match="--draws FILE is --tasks minutes:FILE; give one of them"):
        main(["evaluate", "--scenario", "daily", "--draws", str(path), "--tasks", "week:4:W"])
