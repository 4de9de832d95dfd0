"""The home scenario (:mod:`jaxheat.home`): one policy for any home tank, tariff and household."""

from __future__ import annotations

from jaxheat import daily, home
from jaxheat.scenarios import daily as daily_scenario
from jaxheat.scenarios.base import ReproduceSpec, Scenario

DEMO_STEPS, DEMO_PAIRS = 163_840, 4  # make demo: one chunk of PPO (its evaluation on 2 pairs), scored on 4 pairs a set (the full recipe: make demo-all)

SCENARIO = Scenario(
    name="home",
    summary="a home tank per episode (constants as identified), 2018 day-ahead prices 12 h ahead, two weeks of a "
            "household with only the past draws in the observation; reward in EUR (jaxheat.home)",
    params=home.scenario_params,
    training_tasks=home.training_distribution,
    held_out_tasks=home.held_out_tasks,
    tasks_help="{n} held-out (household, fortnight) pairs, a home tank each (two weeks from 55 C on a Monday "
               "midnight, 2018 day-ahead prices, the past draws only; jaxheat.home)",
    held_out_label="(tank, household, fortnight) pairs",
    tank_sets=("home",),
    features="home",
    # measured, 4M steps: with "draws" 2.7x the 60 C thermostat's cold litres (32 held-out pairs), with "stored" 1.06x (24)
    shaping="stored",
    ppo=dict(total_timesteps=daily_scenario.PPO_STEPS, gamma=daily_scenario.GAMMA, eval_tasks=8),
    horizon_steps=daily.WEEKS * daily.WEEK_STEPS,
    signals="draws",  # continuing days: the optimum plans them by temperature, prices included
    summary_metrics=("cost", "net_heat_wh", "draw_l", "cold_l", "deficit_cl", "served_hot_share"),
    regret_as_share=True,
    reproduce=ReproduceSpec(run="jaxheat.apps.reproduce.home_scenario:run_home", out_dir="results/home",
                            trains_on="generated households on home tanks and 2018 training fortnights",
                            demo_args=dict(ppo_steps=DEMO_STEPS, held_out=DEMO_PAIRS, ppo_eval_tasks=2)),
    named_tasks=home.tasks_from_spec,
    named_tasks_help=home.TASK_SPECS,
)
