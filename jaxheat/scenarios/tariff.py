"""The tariff scenario (:mod:`jaxheat.tariff`): the home tank overnight at real 2018 prices."""

from __future__ import annotations

from jaxheat import tariff
from jaxheat.scenarios import tanks
from jaxheat.scenarios.base import ReproduceSpec, Scenario

# Normalisation of [T, T_target, Ta, D - t] for its tasks (T0 25-45, target 55-60, D 360).
OBS_CENTER = (40.0, 57.5, 20.0, 180.0)
OBS_SCALE = (12.0, 2.5, 10.0, 180.0)
PPO_STEPS = 4_000_000  # the recipe: 1.84% regret on the held-out nights (bench/tariff.py)
HELD_OUT_NIGHTS = 73


def check_reproduce(args) -> None:
    if int(args.mcts_nights) != args.mcts_nights or not 1 <= args.mcts_nights <= HELD_OUT_NIGHTS:
        raise ValueError(f"--mcts-nights must be an integer in [1, {HELD_OUT_NIGHTS}] (the held-out nights), "
                         f"got {args.mcts_nights}")


SCENARIO = Scenario(
    name="tariff",
    summary="the home tank overnight (19:00 to 07:00) on real 2018 day-ahead prices, with the prices to 07:00 in "
            "the observation; reward in EUR (jaxheat.tariff)",
    params=tariff.scenario_params,
    training_tasks=tariff.training_distribution,
    held_out_tasks=tariff.held_out_tasks,
    tasks_help="{n} tasks on the held-out 2018 nights of the tariff scenario (home tank, 19:00 to 07:00, T0 25-45 C, "
               "target 55-60 C; jaxheat.tariff)",
    held_out_label="nights",
    features="tariff",
    shaping="heat",
    ppo=dict(total_timesteps=PPO_STEPS, obs_center=OBS_CENTER, obs_scale=OBS_SCALE),
    horizon_steps=tariff.DEADLINE_STEPS,
    signals=True,
    summary_metrics=("cost", "carbon_g"),
    regret_as_share=True,
    # Its periodic evaluation scores the 73 held-out nights once each, every 10 chunks.
    reproduce=ReproduceSpec(run="jaxheat.apps.reproduce.tariff_scenario:run_tariff", out_dir="results/tariff",
                            mcts_simulations=32, ppo=dict(eval_tasks=HELD_OUT_NIGHTS, eval_every_chunks=10),
                            check=check_reproduce, trains_on="random 2018 training nights",
                            demo_args=dict(ppo_steps=1_000_000, mcts_nights=8)),  # make demo's size
    gym_id="jaxheat/TariffHeater-v0",
)


def stratified_params(base=None, **overrides):
    """The tariff scenario's home tank as a 12-node stratified tank, 1.2 m tall, its one 3 kW
    element near the bottom and its thermostat sensor at a quarter of the height."""
    return tariff.scenario_params(base=base or tanks.stratified_home(), **overrides)


def heat_pump_params(base=None, **overrides):
    """The tariff scenario's home tank as a heat pump water heater on that 12-node tank: a
    500 W compressor at a nominal COP of 3.5, its 3 kW elements as backup."""
    return tariff.scenario_params(base=base or tanks.heat_pump_home(), **overrides)


# The plant scenarios' report (jaxheat reproduce --scenario tariff-stratified, ...).
PLANT_REPORT = ReproduceSpec(run="jaxheat.apps.reproduce.plant_scenario:run_tariff_plant", out_dir="results",
                             mcts_simulations=16, ppo=dict(eval_tasks=HELD_OUT_NIGHTS, eval_every_chunks=10),
                             check=check_reproduce, trains_on="random 2018 training nights")


STRATIFIED = SCENARIO.on_plant("tariff-stratified", "the tariff scenario on a 12-node stratified home tank "
                               "(jaxheat.stratified)", stratified_params, PLANT_REPORT)
HEAT_PUMP = SCENARIO.on_plant("tariff-heat-pump", "the tariff scenario on a heat pump water heater (jaxheat.heatpump)",
                              heat_pump_params, PLANT_REPORT)
