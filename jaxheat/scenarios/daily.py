"""The daily scenario (:mod:`jaxheat.daily`): a home's tank all day, with draws it does not choose."""

from __future__ import annotations

from jaxheat import daily
from jaxheat.scenarios import tanks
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
    signals="draws",
    summary_metrics=("net_heat_wh", "draw_l", "cold_l", "deficit_cl", "served_hot_share"),
    regret_as_share=True,
    reproduce=ReproduceSpec(run="jaxheat.apps.reproduce.daily_scenario:run_daily", out_dir="results/daily",
                            mcts_simulations=4, ppo=dict(eval_tasks=REAL_DAYS, eval_every_chunks=10),
                            check=check_reproduce, trains_on="generated draw days",
                            demo_args=dict(ppo_steps=1_000_000, mcts_days=2)),  # make demo's size
    gym_id="jaxheat/DailyHeater-v0",
    named_tasks=daily.tasks_from_spec,
    named_tasks_help=daily.TASK_SPECS,
)


WEEKS = Scenario(
    name="weeks",
    summary="the home tank for two weeks of a household in a row, tempered draws, and only the past draws in the "
            "observation (the last 24 h and a week ago): what a controller in a home can know (jaxheat.daily)",
    params=daily.weeks_params,
    training_tasks=daily.household_training_distribution,
    held_out_tasks=daily.held_out_households,
    tasks_help="{n} held-out generated households, two weeks each (home tank from 55 C on a Monday midnight, "
               "tempered draws, the past draws only; jaxheat.daily)",
    held_out_label="households (two weeks each)",
    features="daily-history",
    shaping="draws",
    ppo=dict(total_timesteps=PPO_STEPS, gamma=GAMMA, eval_tasks=8),
    horizon_steps=daily.WEEKS * daily.WEEK_STEPS,
    signals="draws",
    summary_metrics=SCENARIO.summary_metrics,
    regret_as_share=True,
    gym_id=None,
    reproduce=ReproduceSpec(run="jaxheat.apps.reproduce.weeks_scenario:run_weeks", out_dir="results/weeks",
                            ppo=dict(num_seeds=3), trains_on="generated households (3 seeds)"),
    named_tasks=daily.weeks_tasks_from_spec,
    named_tasks_help=daily.WEEKS_TASK_SPECS,
)


def stratified_params(base=None, **overrides):
    """The daily scenario's home tank as a 12-node stratified tank, 1.2 m tall, its one 3 kW
    element near the bottom and its thermostat at a quarter of the height (jaxheat.stratified)."""
    return daily.scenario_params(base or tanks.stratified_home(), **overrides)


def heat_pump_params(base=None, **overrides):
    """The daily scenario's home tank as a heat pump water heater on that 12-node tank: a
    500 W compressor at a nominal COP of 3.5, its 3 kW elements as backup (jaxheat.heatpump)."""
    return daily.scenario_params(base or tanks.heat_pump_home(), **overrides)


def heat_pump_modes_params(base=None, **overrides):
    """:func:`heat_pump_params` with three actions: the controller picks off, the compressor
    or the lower element (jaxheat.heatpump.HeatPumpModeParams)."""
    from jaxheat.heatpump import HeatPumpModeParams

    return heat_pump_params(base or tanks.heat_pump_home(HeatPumpModeParams), **overrides)


# The plant scenarios' report (jaxheat reproduce --scenario daily-stratified, ...).
PLANT_REPORT = ReproduceSpec(run="jaxheat.apps.reproduce.plant_scenario:run_daily_plant", out_dir="results",
                             mcts_simulations=4, ppo=dict(eval_tasks=REAL_DAYS, eval_every_chunks=10),
                             check=check_reproduce, trains_on="generated draw days")


STRATIFIED = SCENARIO.on_plant("daily-stratified", "the daily scenario on a 12-node stratified home tank "
                               "(jaxheat.stratified)", stratified_params, PLANT_REPORT)
HEAT_PUMP = SCENARIO.on_plant("daily-heat-pump", "the daily scenario on a heat pump water heater (jaxheat.heatpump)",
                              heat_pump_params, PLANT_REPORT)
# Not registered (no short run learns it yet: README "Tanks that stratify, and heat pumps");
# train it with --scenario jaxheat.scenarios.daily:HEAT_PUMP_MODES.
HEAT_PUMP_MODES = SCENARIO.on_plant("daily-heat-pump-modes", "the daily heat pump with three actions: off, compressor, "
                                    "element (jaxheat.heatpump.HeatPumpModeParams)", heat_pump_modes_params, PLANT_REPORT)
