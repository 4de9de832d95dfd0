"""Weeks in a row under what a home can know: the information modes end to end (issue 23)."""

import jax
import numpy as np
import pytest

import jaxheat
from jaxheat import controllers
from jaxheat.apps.cli import main
from jaxheat.apps.reproduce.weeks_scenario import score_weeks, targets
from jaxheat.episode.information import information
from jaxheat.scenarios import daily
from jaxheat.world.draws import vdi_week
from train.config import PPOConfig


def test_information_picks_the_features_that_read_it_and_refuses_what_cannot():
    assert PPOConfig(scenario="weeks").features == "daily-history"
    assert PPOConfig(scenario="weeks").information == "history"
    assert PPOConfig(scenario="daily", information="history").features == "daily-history"
    assert PPOConfig(scenario="daily", information="forecast").features == "daily-forecast"
    assert PPOConfig(scenario="weeks", information="oracle").features == "daily"
    assert PPOConfig(scenario="weeks", features="clock").information == "history"
    with pytest.raises(ValueError, match="PPOConfig.information: features 'physics' read no draws"):
        PPOConfig(scenario="paper", information="history")
    with pytest.raises(ValueError, match="PPOConfig.information must be one of auto, oracle, history, forecast"):
        PPOConfig(scenario="weeks", information="psychic")
    with pytest.raises(TypeError, match="Informed.information must be an information mode"):
        controllers.Informed(controllers.JustInTime(), "psychic")
    with pytest.raises(ValueError, match="information must be one of oracle, history, forecast, got 'psychic'"):
        information("psychic")
    bad = daily.WEEKS_OBSERVATION.replace(draw_bin_steps=10)
    with pytest.raises(
        ValueError, match="draw_bin_steps \\* HeaterParams.dt_s under information 'history' must be 1800 s"
    ):
        jaxheat.reset(
            jax.random.key(0), daily.scenario_params(), daily.week_task(), episode=daily.EPISODE, observation=bad
        )
    with pytest.raises(ValueError, match="information 'history' needs a continuing day"):
        jaxheat.reset(
            jax.random.key(0), daily.scenario_params(), daily.week_task(), observation=daily.WEEKS_OBSERVATION
        )


def test_the_weeks_table_says_what_each_controller_knew_and_matches_its_comfort():
    params, tasks = daily.scenario_params(), daily.held_out_households(1)
    named = {
        "thermostat": controllers.Thermostat(60.0, 5.0),
        "just-in-time (oracle)": controllers.Informed(controllers.JustInTime(), jaxheat.ORACLE),
        "just-in-time": controllers.JustInTime(),
    }
    rows, results = score_weeks(named, params, tasks, with_optimum=False)
    row = {r["controller"]: r for r in rows}
    assert [row[n]["knows"] for n in named] == ["present", "oracle", "history"]
    assert row["thermostat"]["saving_vs_thermostat_pct"] == 0.0
    oracle = row["just-in-time (oracle)"]
    assert oracle["cold_l_day"] < row["just-in-time"]["cold_l_day"]  # knowing the draws serves them
    assert oracle["net_heat_kwh_day"] < row["thermostat"]["net_heat_kwh_day"]
    assert row["thermostat"]["matched_setpoint_c"] <= 60.0  # the 60 degC thermostat matches itself at most
    goal = targets([{"days": "households", **r} for r in rows], ["just-in-time (oracle)"])
    assert goal["households"]["mean_pct"] == oracle["saving_vs_matched_pct"]


def test_evaluate_runs_two_real_weeks_on_the_past_alone_and_refuses_a_policy_of_other_information(tmp_path, capsys):
    assert (
        main(
            [
                "evaluate",
                "--scenario",
                "weeks",
                "--controller",
                "just-in-time",
                "--tasks",
                "households:1",
                "--no-optimum",
                "--no-progress",
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert "what it knew of the draws: the past draws only (history)" in out
    assert (
        main(
            [
                "evaluate",
                "--scenario",
                "weeks",
                "--controller",
                "just-in-time",
                "--information",
                "oracle",
                "--tasks",
                "week:4:W",
                "--no-optimum",
                "--no-progress",
            ]
        )
        == 0
    )
    assert "the task's own draws ahead (oracle: a bound)" in capsys.readouterr().out
    with pytest.raises(SystemExit, match="--information history: information 'history' needs a continuing day"):
        main(["evaluate", "--scenario", "paper", "--controller", "bang-bang", "--information", "history"])
    tasks = daily.vdi_weeks_tasks()
    assert tasks.draw_l.shape == (45, 2 * 5040)
    np.testing.assert_array_equal(tasks.draw_l[3, :5040], vdi_week(region=2, season="W"))


def test_the_gym_env_shows_the_history_in_a_space_that_holds_it():
    import gymnasium as gym

    import jaxheat  # noqa: F401  (registers the envs)
    from jaxheat.episode.information import HISTORY_DAY_BINS
    from jaxheat.policy.features import HISTORY_PAST_BINS

    assert HISTORY_PAST_BINS == HISTORY_DAY_BINS  # the features (NumPy alone) read what the env shows
    env = gym.make("jaxheat/DailyHeater-v0", observation=daily.WEEKS_OBSERVATION)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.shape == obs.shape == (7 + 3 + 48 + 12,)
    for _ in range(40):
        obs, *_ = env.step(1)
    assert env.observation_space.contains(obs)
