"""The home scenario: one policy for any home tank, tariff and household, knowing what a home knows.

Everything of issue 23 together, for two weeks in a row (the weeks scenario's households,
:mod:`jaxheat.scenarios.daily`):

* **a home tank per episode** (:data:`HOME_TANKS`: 80-300 L, h*A 1-4 W/K, 1.5-4.5 kW,
  indoors at 15-25 degC), whose constants the controller is told as ``jaxheat identify``
  finds them: the loss factor and the heat rise with the relative error that identify has on
  a draw-free day of noisy thermostat log with the ambient measured
  (:data:`IDENTIFICATION_ERROR`, measured by :func:`identification_errors`), and the
  nameplate volume;
* **a tariff**: the German 2018 day-ahead prices plus the retail adder of the tariff scenario
  (:mod:`jaxheat.scenarios.tariff`), as a 12-hour forecast in the observation (a day-ahead market
  publishes tomorrow's prices at noon, so at least 12 hours are always known); or, with
  ``--tasks two-rate:N``, the two-rate night tariff (:func:`jaxheat.world.signals.two_rate_night`);
* **draws under** ``draw_information = "history"``: only the past draws;
* **continuing days**, tempered draws (litres at a 40 degC tap).

The reward is money: ``w_cost = 1`` (EUR), ``w_energy = 0``, and the daily scenario's
comfort terms in EUR at the mean retail price: the daily reward pays 0.0064 per on-step of
0.1 kWh (0.064 per kWh), about 0.25 EUR per kWh here, so ``w_comfort = 0.01 * 0.25 / 0.064
= 0.04`` EUR per degree-litre below 45 degC and ``w_cold_l = 0.016`` EUR per litre.

Prices come in fortnights from a Monday midnight of 2018 (the history's week starts on a
Monday). Five fortnights, one in each tenth of the year from week 5 on, are held out: the
fortnights that touch their weeks are never trained on. A held-out pair is a household
after the training ones (:func:`jaxheat.scenarios.daily.held_out_households`) with a held-out
fortnight in turn; the tank is drawn per pair by the tank set ``home`` with a key training
never uses.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from jaxheat.core.memory import check_work
from jaxheat.core.params import HOME_TANK_RANGES, HeaterParams
from jaxheat.core.reward import HOME_REWARD_EUR
from jaxheat.core.tasks import TankDistribution, Task, TaskDistribution
from jaxheat.scenarios import daily
from jaxheat.scenarios.base import ReproduceSpec, Scenario, TankSet
from jaxheat.scenarios.tariff import RETAIL_ADDER_EUR_PER_KWH
from jaxheat.world.signals import SignalBank, load_de_2018, two_rate_night, windows

HOME_TANKS = HOME_TANK_RANGES  # the home tanks' ranges, one place for them and the fleet's homes (jaxheat.core.params)
# The relative standard deviation of the identified loss factor and heat rise: of 200 home
# tanks (HOME_TANKS) each logged for a draw-free day under a 55-60 degC thermostat from 57 degC
# (jaxheat.episode.reference.thermostat_log: noise 0.3 degC, 0.5 degC steps, 5% of rows lost), with the
# ambient measured, identify's errors had sd 1.54% (loss factor) and 1.13% (heat rise), means
# +0.03% and +0.04% (identification_errors(200); bench/home.py prints it). Both are drawn at
# 1.3%, about their root mean square (1.35%).
IDENTIFICATION_ERROR = 0.013
PRICE_FORECAST_STEPS = 360  # 12 h of 120 s
WEEK_HOURS = 168
# The MPC baseline's comfort margin (controllers.ForecastMPC plans as if t_min_c were this much
# higher): the best of 8, 12, ..., 32 K by the scenario's mean return on 32 training pairs
# (python bench/mpc_margin.py): -68.06 EUR (+8 K), -49.47, -39.53, -35.45, -33.61, -32.72 and
# -32.70 (+32 K, 2.18 EUR and 0.50 L below 45 C a day); the 60 degC thermostat -58.51 (1.88 EUR,
# 9.07 L). The return is flat from about +28 K: a point forecast of bursty draws needs a hot
# tank to serve the draws it misses.
MPC_MARGIN_C = 32.0
# The causal optimum's comfort weight (controllers.CausalOptimum plans with w_comfort and w_cold_l
# times this): of x1, 3, 10, 30, 100, the cheapest (the mean EUR a day over day-ahead and
# two-rate prices) among those that serve no more cold litres than the 60 degC thermostat on
# either, on the 32 training pairs (python bench/causal_home.py, 2026-12-21): x3, 1.791 EUR and
# 5.40 L below 45 C a day on day-ahead prices, 1.896 EUR and 6.58 L on two-rate (the 60 degC
# thermostat: 1.880 and 2.481 EUR, 9.07 L; x1 is cheaper but serves 13.21 and 11.42 L). The
# rule asks what a home pays at the comfort it has now. The earlier rule, the best saving
# against the comfort-matched thermostat, chose x10 (17.69% against x3's 16.42%, the mean of
# the two tariffs).
CAUSAL_COMFORT_SCALE = 3.0
HELD_OUT_WEEKS = (5, 15, 25, 35, 45)  # a held-out fortnight starts on each of these weeks of 2018
EVAL_T0_C = daily.EVAL_T0_C
TWO_RATE = "two-rate"


def home_tanks(identification_error: float = IDENTIFICATION_ERROR) -> TankDistribution:
    """The home tanks (:data:`HOME_TANKS`), told with identify's error."""
    return TankDistribution(**HOME_TANKS, log_uniform=("loss_w_per_k",), identification_error=identification_error)


EPISODE = daily.EPISODE  # continuing days
# the weeks scenario's observation (the past draws only) with a 12-hour price forecast
OBSERVATION = daily.WEEKS_OBSERVATION.replace(forecast_steps=PRICE_FORECAST_STEPS)


def scenario_params(base: HeaterParams | None = None, **overrides) -> HeaterParams:
    """The weeks scenario's params (tempered draws) with the reward in EUR
    (:data:`jaxheat.core.reward.HOME_REWARD_EUR`); its observation is :data:`OBSERVATION`."""
    return daily.scenario_params(base, **{**HOME_REWARD_EUR, **overrides})


def fortnight_starts() -> np.ndarray:
    """The first hour of every two weeks of 2018 from a Monday midnight (1 January 2018 was one)."""
    span = daily.WEEKS * WEEK_HOURS
    return np.arange(0, 8760 - span + 1, WEEK_HOURS)


def _held_out_starts() -> np.ndarray:
    return np.asarray(HELD_OUT_WEEKS) * WEEK_HOURS


def _training_starts() -> np.ndarray:
    starts = fortnight_starts()
    held = _held_out_starts()
    span = daily.WEEKS * WEEK_HOURS
    touches = np.any((starts[:, None] < held[None, :] + span) & (held[None, :] < starts[:, None] + span), axis=1)
    return starts[~touches]


@lru_cache(maxsize=2)
def price_bank(held_out: bool = False) -> SignalBank:
    """Fortnights of retail price (EUR/kWh: day-ahead plus the adder) and carbon per 120 s step:
    the training ones, or (``held_out``) the 5 held out."""
    data = load_de_2018()
    starts = _held_out_starts() if held_out else _training_starts()
    steps = daily.WEEKS * daily.WEEK_STEPS
    return SignalBank(
        windows(data.price, starts, steps) + RETAIL_ADDER_EUR_PER_KWH, windows(data.carbon, starts, steps)
    )


def training_distribution() -> TaskDistribution:
    """Two weeks of a training household on a training fortnight of prices, from 45-60 degC."""
    households = daily.household_training_distribution()
    return TaskDistribution(
        t0_c=households.t0_c,
        target_c=households.target_c,
        deadline_steps=households.deadline_steps,
        draws=households.draws,
        signals=price_bank(),
    )


def held_out_tasks(n: int | None = None) -> Task:
    """``n`` (default 150) held-out (household, fortnight) pairs: the held-out households in
    turn, each on the held-out fortnights in turn, from 55 degC on a Monday midnight."""
    tasks = daily.held_out_households(n)
    bank = price_bank(held_out=True)
    rows = np.arange(np.shape(tasks.t0_c)[0]) % len(bank)
    return tasks.replace(price=bank.price[rows], carbon=bank.carbon[rows])


def two_rate_tasks(n: int) -> Task:
    """``n`` held-out households on the two-rate night tariff (no carbon)."""
    tasks = daily.held_out_households(n)
    steps = daily.WEEKS * daily.WEEK_STEPS
    price = np.broadcast_to(two_rate_night(steps, start_hour=0), (np.shape(tasks.t0_c)[0], steps))
    return tasks.replace(price=np.asarray(price, np.float32), carbon=np.zeros(price.shape, np.float32))


TASK_SPECS = (
    "households:N (N held-out households, each on a held-out fortnight of 2018 prices)",
    f"{TWO_RATE}:N (N held-out households on the two-rate night tariff)",
)


def tasks_from_spec(spec: str) -> Task:
    """``households:N`` or ``two-rate:N``."""
    kind, _, rest = str(spec).partition(":")
    if kind in ("households", TWO_RATE):
        if not (rest.isascii() and rest.isdigit()) or int(rest) < 1:
            raise ValueError(f"tasks {kind}:N need a whole number N >= 1, got {spec!r}")
        # draws, price and carbon of each step, float32, and the rollout's own per-step inputs
        check_work(str(spec), int(rest), daily.WEEKS * daily.WEEK_STEPS, 4 * 4)
        return held_out_tasks(int(rest)) if kind == "households" else two_rate_tasks(int(rest))
    raise ValueError(f"tasks {spec!r}: give one of {'; '.join(TASK_SPECS)}")


def identification_errors(n: int = 200, seed: int = 0) -> np.ndarray:
    """``[n, 2]`` relative errors of identify's loss factor and heat rise on ``n`` home tanks
    (:data:`HOME_TANKS`, drawn with ``seed``), each from a draw-free day of thermostat log
    (55-60 degC, from 57 degC) with the ambient measured (NumPy only; about 0.1 s a tank)."""
    from jaxheat.core.params import home_tank
    from jaxheat.episode.reference import thermostat_log
    from jaxheat.plants.identify import identify

    rng = np.random.default_rng(seed)
    area = float(HeaterParams().area_m2)
    errors = []
    for i in range(int(n)):
        lo, hi = HOME_TANKS["loss_w_per_k"]
        tank = dict(
            mass_kg=rng.uniform(*HOME_TANKS["mass_kg"]),
            power_on_w=rng.uniform(*HOME_TANKS["power_on_w"]),
            h_w_per_m2_k=float(np.exp(rng.uniform(np.log(lo), np.log(hi)))) / area,
            ambient_c=rng.uniform(*HOME_TANKS["ambient_c"]),
            eta=HOME_TANKS["eta"][0],
        )
        truth = home_tank(**tank)
        log = thermostat_log(tank, steps=daily.DAY_STEPS, t0_c=57.0, seed=i)
        fit = identify(
            log["temp_c"],
            log["relay"],
            dt_s=float(truth.dt_s),
            ambient_c=np.full(daily.DAY_STEPS, tank["ambient_c"]),
            check_fit=False,
        )
        errors.append(
            (fit.loss_factor / float(truth.loss_factor) - 1.0, fit.heat_rise_c / float(truth.heat_rise_c) - 1.0)
        )
    return np.asarray(errors)


# Home tanks (HOME_TANKS), their constants told as `jaxheat identify` finds them.
HOME_TANK_SET = TankSet(
    "home",
    "a home tank per episode (80-300 L, h*A 1-4 W/K, 1.5-4.5 kW, indoors at 15-25 C), its "
    "constants told with identify's error (jaxheat.scenarios.home)",
    lambda base: home_tanks(),
    evaluate_note=" on a home tank each (jaxheat.scenarios.home.HOME_TANKS)",
)


# ----------------------------------------------------------------------------------
# The scenario: its registration's parts (jaxheat.scenarios registers it by name).
# ----------------------------------------------------------------------------------
SCENARIO = Scenario(
    name="home",
    summary="a home tank per episode (constants as identified), 2018 day-ahead prices 12 h ahead, two weeks of a "
    "household with only the past draws in the observation; reward in EUR (jaxheat.scenarios.home)",
    params=scenario_params,
    episode=EPISODE,
    observation=OBSERVATION,
    training_tasks=training_distribution,
    held_out_tasks=held_out_tasks,
    tasks_help="{n} held-out (household, fortnight) pairs, a home tank each (two weeks from 55 C on a Monday "
    "midnight, 2018 day-ahead prices, the past draws only; jaxheat.scenarios.home)",
    held_out_label="(tank, household, fortnight) pairs",
    tank_sets=("home",),
    features="home",
    # measured, 4M steps: with "draws" 2.7x the 60 C thermostat's cold litres (32 held-out pairs), with "stored" 1.06x (24)
    shaping="stored",
    ppo=dict(total_timesteps=daily.PPO_STEPS, gamma=daily.GAMMA, eval_tasks=8),
    causal=dict(model=daily.CAUSAL_MODEL, comfort_scale=CAUSAL_COMFORT_SCALE),
    horizon_steps=daily.WEEKS * daily.WEEK_STEPS,
    signals=True,  # continuing days: the optimum plans them by temperature, prices included
    summary_metrics=("cost", "net_heat_wh", "draw_l", "cold_l", "deficit_cl", "served_hot_share"),
    regret_as_share=True,
    reproduce=ReproduceSpec(
        report="home",
        out_dir="results/home",
        ppo=dict(num_seeds=5),  # a learned result is a distribution: the mean, a 95% interval, the worst
        trains_on="generated households on home tanks and 2018 training fortnights",
        stages=6,
    ),
    named_tasks=tasks_from_spec,
    named_tasks_help=TASK_SPECS,
)
