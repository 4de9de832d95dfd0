"""The tariff scenario: heat a home's tank overnight at time-varying prices.

"Heat by 07:00, it is 19:00 now": 360 steps of 120 s, on the :func:`jaxheat.core.params.home_tank`
(150 L, h*A 2 W/K, 3 kW), with the built-in German 2018 day-ahead prices
(:func:`jaxheat.world.signals.load_de_2018`) plus a flat retail adder (network charges, levies
and taxes, as dynamic tariffs charge them), and the grid's carbon intensity.

The reward is money: ``w_energy = 0``, ``w_cost = 1`` (EUR), and ``beta = 0.1`` EUR per
degC missed at 07:00, so an on-step (0.55 degC for 0.1 kWh) pays while the price is
below 0.55 EUR/kWh. The carbon objective puts 100 EUR/t on CO2 instead of the price
(``w_carbon = 1e-4`` EUR/g). The 364 nights of 2018 are split: every 5th is held out
for evaluation (73 nights), PPO trains on the other 291.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from jaxheat.core.params import HeaterParams, home_tank
from jaxheat.core.tasks import Task, TaskDistribution
from jaxheat.episode.specs import ObservationSpec
from jaxheat.scenarios import tanks
from jaxheat.scenarios.base import ReproduceSpec, Scenario
from jaxheat.world.signals import TARIFF_PRESETS, SignalBank, daily_starts, load_de_2018, windows

START_HOUR = 19  # 19:00
DEADLINE_STEPS = 360  # 07:00 with steps of 120 s
RETAIL_ADDER_EUR_PER_KWH = 0.20  # added to the day-ahead price: what a household pays besides energy
FORECAST_STEPS = DEADLINE_STEPS  # PPO sees the prices to the deadline (a day-ahead market publishes them)
T0_RANGE_C = (25.0, 45.0)  # the tank in the evening, after the day's use
TARGET_RANGE_C = (55.0, 60.0)
OBJECTIVES = ("cost", "carbon")
HELD_OUT_EVERY = 5
EVAL_SEED = 20_018


OBSERVATION = ObservationSpec(forecast_steps=FORECAST_STEPS)  # the prices and carbon to 07:00


def scenario_params(objective: str = "cost", base: HeaterParams | None = None) -> HeaterParams:
    """The home tank with the scenario's reward (``objective`` "cost" or "carbon"); its
    observation is :data:`OBSERVATION`."""
    if objective not in OBJECTIVES:
        raise ValueError(f"objective must be one of {OBJECTIVES}, got {objective!r}")
    weights = dict(w_cost=1.0, w_carbon=0.0) if objective == "cost" else dict(w_cost=0.0, w_carbon=1e-4)
    return home_tank(base, w_energy=0.0, beta_per_c=0.1, **weights)


def real_nights(dt_s: float = 120.0, num_steps: int = DEADLINE_STEPS) -> SignalBank:
    """Every night of 2018 from 19:00 (364 rows): retail price (EUR/kWh) and carbon (g/kWh) per step."""
    data = load_de_2018()
    starts = daily_starts(START_HOUR, num_steps, dt_s)
    return SignalBank(
        windows(data.price, starts, num_steps, dt_s) + RETAIL_ADDER_EUR_PER_KWH,
        windows(data.carbon, starts, num_steps, dt_s),
    )


def night_split(bank: SignalBank | None = None) -> tuple[SignalBank, SignalBank]:
    """``(training nights, held-out nights)``: every 5th night held out."""
    return (bank or real_nights()).split(HELD_OUT_EVERY)


def training_distribution(bank: SignalBank | None = None) -> TaskDistribution:
    """Tasks on random training nights: T0 25-45 degC, target 55-60 degC, deadline 07:00."""
    return TaskDistribution(
        t0_c=T0_RANGE_C,
        target_c=TARGET_RANGE_C,
        deadline_steps=(DEADLINE_STEPS, DEADLINE_STEPS),
        signals=night_split(bank)[0],
    )


def night_tasks(bank: SignalBank, seed: int = EVAL_SEED) -> Task:
    """One task per night of ``bank``, with start and target temperatures drawn by ``seed``."""
    rng = np.random.default_rng(seed)
    n = len(bank)
    return Task(
        t0_c=rng.uniform(*T0_RANGE_C, n).astype(np.float32),
        target_c=rng.uniform(*TARGET_RANGE_C, n).astype(np.float32),
        deadline_steps=np.full(n, bank.horizon, np.int32),
        price=bank.price,
        carbon=bank.carbon,
    )


def held_out_tasks(n: int | None = None) -> Task:
    """The evaluation tasks: one per held-out night (73), or ``n`` cycling over those nights."""
    held = night_split()[1]
    if n is None:
        return night_tasks(held)
    if int(n) != n or n < 1:
        raise ValueError(f"n must be an integer >= 1, got {n}")
    rows = np.arange(int(n)) % len(held)
    return night_tasks(SignalBank(held.price[rows], held.carbon[rows]))


def preset_tasks(name: str, n: int = 64, seed: int = EVAL_SEED) -> Task:
    """``n`` tasks on a synthetic tariff ("two_rate_night" or "peak_window"), 19:00 to 07:00."""
    make = TARIFF_PRESETS.get(name)
    if make is None:
        raise ValueError(f"preset must be one of {sorted(TARIFF_PRESETS)}, got {name!r}")
    price = make(DEADLINE_STEPS, 120.0, START_HOUR)
    bank = SignalBank(np.broadcast_to(price, (n, DEADLINE_STEPS)))
    return night_tasks(bank, seed)


# ----------------------------------------------------------------------------------
# The scenario: its registration's parts (jaxheat.scenarios registers it by name).
# ----------------------------------------------------------------------------------
# Normalisation of [T, T_target, Ta, D - t] for its tasks (T0 25-45, target 55-60, D 360).
OBS_CENTER = (40.0, 57.5, 20.0, 180.0)
OBS_SCALE = (12.0, 2.5, 10.0, 180.0)
# The recipe: 8M steps at half the base learning rate, 5 seeds held to the worst one
# (bench/tariff.py). 4M at 1e-3 left the worst seed at 2.29%, 8M at 1e-3 at 1.97% (cheapest-steps':
# 1.97%), 12M at 1e-3 collapsed one seed to 3.01% (docs/prices.md).
PPO_STEPS = 8_000_000
PPO_LEARNING_RATE = 5e-4
PLANT_PPO = dict(total_timesteps=4_000_000, obs_center=OBS_CENTER, obs_scale=OBS_SCALE)  # the plant reports' recipe
HELD_OUT_NIGHTS = 73


def check_reproduce(args) -> None:
    if int(args.mcts_nights) != args.mcts_nights or not 1 <= args.mcts_nights <= HELD_OUT_NIGHTS:
        raise ValueError(
            f"--mcts-nights must be an integer in [1, {HELD_OUT_NIGHTS}] (the held-out nights), got {args.mcts_nights}"
        )


SCENARIO = Scenario(
    name="tariff",
    summary="the home tank overnight (19:00 to 07:00) on real 2018 day-ahead prices, with the prices to 07:00 in "
    "the observation; reward in EUR (jaxheat.scenarios.tariff)",
    params=scenario_params,
    training_tasks=training_distribution,
    held_out_tasks=held_out_tasks,
    tasks_help="{n} tasks on the held-out 2018 nights of the tariff scenario (home tank, 19:00 to 07:00, T0 25-45 C, "
    "target 55-60 C; jaxheat.scenarios.tariff)",
    held_out_label="nights",
    features="tariff",
    shaping="heat",
    ppo=dict(total_timesteps=PPO_STEPS, learning_rate=PPO_LEARNING_RATE, obs_center=OBS_CENTER, obs_scale=OBS_SCALE),
    horizon_steps=DEADLINE_STEPS,
    signals=True,
    observation=OBSERVATION,
    summary_metrics=("cost", "carbon_g"),
    regret_as_share=True,
    # Its periodic evaluation scores 73 validation nights once each, every 10 chunks; 5 seeds are
    # trained together (a learned result is a distribution), the demo trains one and says so.
    reproduce=ReproduceSpec(
        report="tariff",
        out_dir="results/tariff",
        mcts_simulations=32,
        ppo=dict(eval_tasks=HELD_OUT_NIGHTS, eval_every_chunks=10, num_seeds=5),
        check=check_reproduce,
        trains_on="random 2018 training nights",
        demo_args=dict(ppo_steps=1_000_000, mcts_nights=8, num_seeds=1),
    ),  # make demo's size
    gym_id="jaxheat/TariffHeater-v0",
)


def stratified_params(base=None, **overrides):
    """The tariff scenario's home tank as a 12-node stratified tank, 1.2 m tall, its one 3 kW
    element near the bottom and its thermostat sensor at a quarter of the height."""
    return scenario_params(base=base or tanks.stratified_home(), **overrides)


def heat_pump_params(base=None, **overrides):
    """The tariff scenario's home tank as a heat pump water heater on that 12-node tank: a
    500 W compressor at a nominal COP of 3.5, its 3 kW elements as backup."""
    return scenario_params(base=base or tanks.heat_pump_home(), **overrides)


# The plant scenarios' report (jaxheat reproduce --scenario tariff-stratified, ...).
PLANT_REPORT = ReproduceSpec(
    report="tariff-plant",
    out_dir="results",
    mcts_simulations=16,
    ppo=dict(eval_tasks=HELD_OUT_NIGHTS, eval_every_chunks=10, num_seeds=5),  # a learned result is a distribution
    check=check_reproduce,
    trains_on="random 2018 training nights",
)


STRATIFIED = dataclasses.replace(
    SCENARIO.on_plant(
        "tariff-stratified",
        "the tariff scenario on a 12-node stratified home tank (jaxheat.plants.stratified)",
        stratified_params,
        PLANT_REPORT,
    ),
    ppo=PLANT_PPO,
)
HEAT_PUMP = dataclasses.replace(
    SCENARIO.on_plant(
        "tariff-heat-pump",
        "the tariff scenario on a heat pump water heater (jaxheat.plants.heatpump)",
        heat_pump_params,
        PLANT_REPORT,
    ),
    ppo=PLANT_PPO,
)
