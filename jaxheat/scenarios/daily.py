"""The daily scenario (:mod:`jaxheat.daily`): a home's tank all day, with draws it does not choose."""

from __future__ import annotations

from jaxheat import daily
from jaxheat.scenarios.base import ReproduceSpec, Scenario

PPO_STEPS = 4_000_000  # the recipe (bench/daily.py): the targets met on the held-out real days
GAMMA = 0.995  # a continuing day is discounted: about 200 steps (6.7 h) ahead, the draw forecast's reach
REAL_DAYS = 150


def check_reproduce(args) -> None:
    if int(args.mcts_days) != args.mcts_days or not 1 <= args.mcts_days <= REAL_DAYS:
        raise ValueError(f"--mcts-days must be an integer in [1, {REAL_DAYS}] (the real days), got {args.mcts_days}")


SCENARIO = Scenario(
    name="daily",
    summary="the home tank run all day on hot-water draw days, with the time of day and 6 hours of draws ahead in "
            "the observation; comfort below 45 C (jaxheat.daily)",
    params=daily.scenario_params,
    training_tasks=daily.training_distribution,
    held_out_tasks=daily.held_out_tasks,
    tasks_help="{n} days taken in turn from the 150 real VDI 4655 draw days of the daily scenario (home tank from "
               "55 C at midnight, 720 steps, comfort below 45 C; jaxheat.daily)",
    held_out_label="real draw days",
    features="daily",
    shaping="draws",
    ppo=dict(total_timesteps=PPO_STEPS, gamma=GAMMA),
    horizon_steps=daily.DAY_STEPS,
    signals=True,
    summary_metrics=("net_heat_wh", "draw_l", "cold_l", "deficit_cl", "served_hot_share"),
    regret_as_share=True,
    reproduce=ReproduceSpec(run="jaxheat.apps.reproduce.daily_scenario:run_daily", out_dir="results/daily",
                            mcts_simulations=4, ppo=dict(eval_tasks=REAL_DAYS, eval_every_chunks=10),
                            check=check_reproduce, trains_on="generated draw days"),
    gym_id="jaxheat/DailyHeater-v0",
)
