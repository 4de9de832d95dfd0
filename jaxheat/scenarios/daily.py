"""The daily scenario: a home's tank run all day, with hot-water draws it does not choose.

A day is 720 steps of 120 s from midnight, on :func:`jaxheat.core.params.home_tank` (150 L,
h*A 2 W/K, 3 kW), as a continuing task (:data:`EPISODE`): truncated at
midnight, the heater's cut-out at 85 degC. Draws come from the stochastic
:class:`jaxheat.world.draws.DrawGenerator` for training and from the real VDI 4655 days
(:func:`jaxheat.world.draws.load_vdi_4655`, 150 days, never trained on) for evaluation.

The reward is the energy term (``w_energy = 1``: alpha per J delivered, 0.0064 per on-step)
minus ``w_comfort = 0.01`` per degree-litre served below 45 degC (about 130 times what the
missing heat itself costs) and ``w_cold_l = 0.004`` per litre served below it (so that
10 litres served just below 45 degC weigh as much as heating the whole tank by 3.4 K; at
0.002, with tempered draws, one PPO seed in three served more cold litres than the 60 degC
thermostat): a controller does not save energy by serving lukewarm water. The observation adds the time of day, the days since the last disinfection and the
litres to be drawn in each half hour of the next 6 hours (a forecast from the task's own
draws). A
task's ``target_c`` is set to the comfort minimum, so the observation shows it.
Legionella is reported (held at >= 60 degC for an hour, once in 7 days) but not rewarded
(``w_legionella = 0``): a day-long episode starts just disinfected.
"""

from __future__ import annotations

import dataclasses
from functools import lru_cache

import numpy as np

from jaxheat.core.params import HeaterParams, home_tank
from jaxheat.core.tasks import Task, TaskDistribution
from jaxheat.episode.information import HISTORY
from jaxheat.episode.specs import CONTINUING, ObservationSpec
from jaxheat.scenarios import tanks
from jaxheat.scenarios.base import ReproduceSpec, Scenario
from jaxheat.world.draw_model import SlotDrawModel
from jaxheat.world.draws import DrawBank, DrawGenerator, load_vdi_4655, read_step_csv, vdi_week

DAY_STEPS = 720  # 24 h of 120 s
FORECAST_BINS = 12  # bins of draws ahead in the observation: 6 hours ...
BIN_STEPS = 15  # ... of 30 minutes
T0_RANGE_C = (45.0, 60.0)  # the tank at midnight
EVAL_T0_C = 55.0
W_COMFORT = 0.01  # reward per degree-litre below t_min_c
W_COLD_L = 0.004  # and per litre below it: a litre served cold is unmet demand, however little below
TAP_C = 40.0  # draws are litres at the tap at 40 degC, mixed down by a tempering valve (tap_c)


EPISODE = CONTINUING  # a day truncated at midnight, its heater's cut-out at max_temp_c
OBSERVATION = ObservationSpec(draw_forecast_bins=FORECAST_BINS, draw_bin_steps=BIN_STEPS)  # 6 h of draws ahead
WEEKS_OBSERVATION = OBSERVATION.replace(information=HISTORY)  # the past draws only


def scenario_params(base: HeaterParams | None = None, **overrides) -> HeaterParams:
    """The home tank of a continuing day (:data:`EPISODE`): comfort-weighted reward, tempered
    draws (litres at a 40 degC tap; ``tap_c=0`` for litres at the tank's temperature)."""
    settings = dict(w_comfort=W_COMFORT, w_cold_l=W_COLD_L, tap_c=TAP_C)
    return home_tank(base, **{**settings, **overrides})


TRAINING_DAYS = 8192  # generated once (seed TRAINING_SEED) and drawn from at every reset ...
GENERATED_HELD_OUT = 150  # ... and these days after them, never trained on
TRAINING_SEED = 0


@lru_cache(maxsize=1)
def _generated_days() -> np.ndarray:
    import jax

    return np.asarray(DrawGenerator().sample(jax.random.key(TRAINING_SEED), (TRAINING_DAYS + GENERATED_HELD_OUT,)))


def training_days() -> DrawBank:
    """A bank of 8,192 days of the stochastic generator: drawing a row at each reset is far
    cheaper inside the training loop than generating a day (which resets every step of the
    batch and keeps the envs that ended)."""
    return DrawBank(_generated_days()[:TRAINING_DAYS])


def training_distribution(draws=None) -> TaskDistribution:
    """Random days (default: of :func:`training_days`), from a tank at 45-60 degC at midnight."""
    t_min = float(HeaterParams().t_min_c)
    return TaskDistribution(
        t0_c=T0_RANGE_C,
        target_c=(t_min, t_min),
        deadline_steps=(DAY_STEPS, DAY_STEPS),
        draws=draws if draws is not None else training_days(),
    )


def day_tasks(draws, t0_c: float = EVAL_T0_C) -> Task:
    """One continuing task per row of ``draws`` ([N, H] litres per step), from ``t0_c``."""
    draws = np.asarray(draws, np.float32)
    n, horizon = draws.shape
    t_min = float(HeaterParams().t_min_c)
    return Task(
        t0_c=np.full(n, t0_c, np.float32),
        target_c=np.full(n, t_min, np.float32),
        deadline_steps=np.full(n, horizon, np.int32),
        draw_l=draws,
    )


def held_out_tasks(n: int | None = None) -> Task:
    """The evaluation days: the 150 real VDI 4655 days (15 regions x 10 day types), or ``n``
    of them cycling over those days; each from 55 degC at midnight."""
    draws, _ = load_vdi_4655()
    if n is not None:
        if int(n) != n or n < 1:
            raise ValueError(f"n must be an integer >= 1, got {n}")
        draws = draws[np.arange(int(n)) % len(draws)]
    return day_tasks(draws)


def generated_tasks(n: int = GENERATED_HELD_OUT) -> Task:
    """``n`` (<= 150) days of the stochastic generator that training never draws (generated
    with its bank, after its days), from 55 degC."""
    if int(n) != n or not 1 <= n <= GENERATED_HELD_OUT:
        raise ValueError(f"n must be an integer in [1, {GENERATED_HELD_OUT}], got {n}")
    return day_tasks(_generated_days()[TRAINING_DAYS : TRAINING_DAYS + int(n)])


def week_task(region: int = 4, season: str = "W") -> Task:
    """One real week (Monday to Sunday of :func:`jaxheat.world.draws.vdi_week`) from 55 degC."""
    return day_tasks(vdi_week(region=region, season=season)[None])


TASK_SPECS = (
    "week:REGION:SEASON (a real VDI 4655 week, Monday to Sunday: region 1-15, season W, U or S, e.g. week:4:W)",
    "draws:FILE.csv (your own draws: a 'litres' column, one row per 120 s step, and "
    "optionally the air's 'ambient_c' and 'wetbulb_c' in each step)",
    "minutes:FILE.csv (a household's draws as litres per minute, one row per minute, the format of the "
    "OCHRE validation; summed into steps of dt_s; jaxheat evaluate --draws FILE.csv)",
)
MINUTE_S = 60.0


def minutes_to_steps(litres_per_minute, dt_s: float = 120.0) -> np.ndarray:
    """Litres drawn in each minute as litres in each step of ``dt_s`` (a whole number of
    minutes): the sum over the step's minutes. ``ValueError`` if the minutes do not fill
    whole steps."""
    litres = np.asarray(litres_per_minute, np.float64)
    per_step = dt_s / MINUTE_S
    if per_step < 1 or abs(per_step - round(per_step)) > 1e-9:
        raise ValueError(f"minutes sum into steps of whole minutes: dt_s {dt_s:g} s is not")
    per_step = int(round(per_step))
    if litres.size == 0 or litres.size % per_step:
        raise ValueError(
            f"{litres.size} minutes of draws are not a whole number of {dt_s:g} s steps "
            f"({per_step} minutes each): give whole steps"
        )
    return litres.reshape(-1, per_step).sum(1).astype(np.float32)


def tasks_from_spec(spec: str) -> Task:
    """One continuing task from 55 degC named by ``spec`` (see :data:`TASK_SPECS`):
    ``week:4:W`` is :func:`week_task`; ``draws:FILE.csv`` runs the draws of a CSV, as long
    as it is (a day, a week, a year), with the state carried from step to step, and its
    ``ambient_c`` and ``wetbulb_c`` columns, where it has them, as the task's conditions;
    ``minutes:FILE.csv`` a household's litres per minute summed into 120 s steps
    (:func:`minutes_to_steps`)."""
    kind, _, rest = str(spec).partition(":")
    if kind == "week":
        region, _, season = rest.partition(":")
        if not (region.isascii() and region.isdigit()) or not 1 <= int(region) <= 15 or season not in ("W", "U", "S"):
            raise ValueError(f"tasks week:REGION:SEASON need a region 1-15 and a season W, U or S, got {spec!r}")
        return week_task(int(region), season)
    if kind == "draws" and rest:
        columns = read_step_csv(rest)
        task = day_tasks(columns.pop("litres")[None])
        return task.replace(**{name: values[None].astype(np.float32) for name, values in columns.items()})
    if kind == "minutes" and rest:
        return day_tasks(minutes_to_steps(read_step_csv(rest, optional=())["litres"], float(HeaterParams().dt_s))[None])
    raise ValueError(f"tasks {spec!r}: give one of {'; '.join(TASK_SPECS)}")


# ----------------------------------------------------------------------------------
# Weeks in a row (the "weeks" scenario): what a controller in a home can know.
# ----------------------------------------------------------------------------------

WEEKS = 2  # an evaluation runs two weeks back to back, the state and the history carried
WEEK_STEPS = 7 * DAY_STEPS
TRAINING_HOUSEHOLDS = 1024  # generated once (seed HOUSEHOLD_SEED), a household's two weeks per row ...
HELD_OUT_HOUSEHOLDS = 150  # ... and these households after them, never trained on
HOUSEHOLD_SEED = 1


# The weeks scenario trains on households of which this share keeps a strict weekly routine
# (each week a copy of its first, as the VDI weeks are): in the others a week ago tells less,
# and a learner trained on them alone learns to discount it (docs/information.md, "Routines in
# the training households").
WEEKS_ROUTINE_SHARE = 0.5


@lru_cache(maxsize=4)
def _household_weeks(weeks: int = WEEKS, routine_share: float = 0.0) -> np.ndarray:
    import jax

    from jaxheat.world.draws import HouseholdGenerator

    generator = HouseholdGenerator(weeks=weeks, routine_share=routine_share)
    return np.asarray(generator.sample(jax.random.key(HOUSEHOLD_SEED), (TRAINING_HOUSEHOLDS + HELD_OUT_HOUSEHOLDS,)))


def household_training_distribution(routine_share: float = 0.0) -> TaskDistribution:
    """Two weeks of a generated household (:class:`jaxheat.world.draws.HouseholdGenerator`, 1,024
    of them, ``routine_share`` of them on a weekly routine) from Monday midnight, from a tank at
    45-60 degC."""
    t_min = float(HeaterParams().t_min_c)
    return TaskDistribution(
        t0_c=T0_RANGE_C,
        target_c=(t_min, t_min),
        deadline_steps=(WEEKS * WEEK_STEPS,) * 2,
        draws=DrawBank(_household_weeks(WEEKS, float(routine_share))[:TRAINING_HOUSEHOLDS]),
    )


def weeks_training_distribution() -> TaskDistribution:
    """The weeks scenario's training households: :func:`household_training_distribution` with
    :data:`WEEKS_ROUTINE_SHARE` of them on a weekly routine (the held-out ones keep none)."""
    return household_training_distribution(WEEKS_ROUTINE_SHARE)


MAX_HOUSEHOLD_WEEKS = 8

# The causal optimum's draw model and comfort weight on the weeks scenario, chosen on the first 16
# *training* households for 4 weeks, scored on weeks 3-4 against the comfort-matched thermostat
# (python bench/causal_settings.py, 2026-12-21): comfort weight x1 0.6%, x3 5.3%, x10 6.5% (0.55
# L/day below 45 degC); day-type weight 0.3 with decay 0.7 4.8%, one neighbour 4.9% (both at x3).
CAUSAL_MODEL = SlotDrawModel(weeks=4, neighbours=2, decay=0.9, day_type_weight=0.1, prior_weeks=0.5, outcomes=12)
CAUSAL_COMFORT_SCALE = 10.0
LONG_WEEKS = 4  # the longer held-out runs: the same households for 4 weeks, scored on weeks 3-4


def held_out_households(n: int | None = None, weeks: int = WEEKS) -> Task:
    """``weeks`` (default two) weeks of each of ``n`` (default all 150) generated households that
    training never sees (cycled past 150), from 55 degC on a Monday midnight. Longer runs
    draw the same households (their habits, the generator's key) for more weeks; their first
    two weeks are not those of the two-week set (the generator draws each run's days anew)."""
    if isinstance(weeks, bool) or int(weeks) != weeks or not 1 <= weeks <= MAX_HOUSEHOLD_WEEKS:
        raise ValueError(f"weeks must be an integer in [1, {MAX_HOUSEHOLD_WEEKS}], got {weeks!r}")
    rows = _household_weeks(int(weeks), 0.0)[TRAINING_HOUSEHOLDS:]
    if n is not None:
        if int(n) != n or n < 1:
            raise ValueError(f"n must be an integer >= 1, got {n}")
        rows = rows[np.arange(int(n)) % len(rows)]
    return day_tasks(rows)


VDI_REGIONS, VDI_SEASONS = range(1, 16), ("W", "U", "S")


def vdi_weeks_tasks() -> Task:
    """The 45 real VDI 4655 weeks (15 regions x 3 seasons, :func:`jaxheat.world.draws.vdi_week`),
    each run twice back to back, from 55 degC: labelled synthetic, since every week repeats
    (so "a week ago" is an oracle there)."""
    weeks = [vdi_week(region=r, season=s) for r in VDI_REGIONS for s in VDI_SEASONS]
    return day_tasks(np.stack([np.tile(w, WEEKS) for w in weeks]))


WEEKS_TASK_SPECS = (
    "vdi-weeks (the 45 real VDI 4655 weeks, each twice in a row: synthetic, they repeat)",
    "households:N (N held-out generated households, two weeks each)",
    f"households:N:WEEKS (the same households for WEEKS weeks in a row, 1-{MAX_HOUSEHOLD_WEEKS})",
) + TASK_SPECS


def weeks_tasks_from_spec(spec: str) -> Task:
    """``vdi-weeks``, ``households:N`` or any of :data:`TASK_SPECS`."""
    kind, _, rest = str(spec).partition(":")
    if spec == "vdi-weeks":
        return vdi_weeks_tasks()
    if kind == "households":
        count, _, weeks = rest.partition(":")
        if not count.isdigit() or int(count) < 1:
            raise ValueError(f"tasks households:N need a whole number N >= 1, got {spec!r}")
        if weeks and (not weeks.isdigit() or not 1 <= int(weeks) <= MAX_HOUSEHOLD_WEEKS):
            raise ValueError(f"tasks households:N:WEEKS need WEEKS in 1..{MAX_HOUSEHOLD_WEEKS}, got {spec!r}")
        return held_out_households(int(count), int(weeks) if weeks else WEEKS)
    return tasks_from_spec(spec)


# ----------------------------------------------------------------------------------
# The scenario: its registration's parts (jaxheat.scenarios registers it by name).
# ----------------------------------------------------------------------------------
PPO_STEPS = 4_000_000  # the recipe (bench/py): the targets met on the held-out real days
GAMMA = 0.995  # a continuing day is discounted: about 200 steps (6.7 h) ahead, the draw forecast's reach
REAL_DAYS = 150


def check_reproduce(args) -> None:
    if int(args.mcts_days) != args.mcts_days or not 1 <= args.mcts_days <= REAL_DAYS:
        raise ValueError(f"--mcts-days must be an integer in [1, {REAL_DAYS}] (the real days), got {args.mcts_days}")


SCENARIO = Scenario(
    name="daily",
    summary="the home tank run all day on hot-water draw days, with the time of day and 6 hours of draws ahead in "
    "the observation; comfort below 45 C (jaxheat.scenarios.daily)",
    params=scenario_params,
    episode=EPISODE,
    observation=OBSERVATION,
    training_tasks=training_distribution,
    held_out_tasks=held_out_tasks,
    tasks_help="{n} days taken in turn from the 150 real VDI 4655 draw days of the daily scenario (home tank from "
    "55 C at midnight, 720 steps, comfort below 45 C; jaxheat.scenarios.daily)",
    held_out_label="real draw days",
    features="daily",
    shaping="draws",
    ppo=dict(total_timesteps=PPO_STEPS, gamma=GAMMA),
    horizon_steps=DAY_STEPS,
    signals=True,
    summary_metrics=("net_heat_wh", "draw_l", "cold_l", "deficit_cl", "served_hot_share"),
    regret_as_share=True,
    reproduce=ReproduceSpec(
        report="daily",
        out_dir="results/daily",
        mcts_simulations=4,
        # a learned result is a distribution: the mean, a 95% interval, the worst (5 seeds trained together)
        ppo=dict(eval_tasks=REAL_DAYS, eval_every_chunks=10, num_seeds=5),
        check=check_reproduce,
        trains_on="generated draw days",
        demo_args=dict(ppo_steps=1_000_000, mcts_days=2, num_seeds=1),
    ),  # make demo's size: one seed
    gym_id="jaxheat/DailyHeater-v0",
    named_tasks=tasks_from_spec,
    named_tasks_help=TASK_SPECS,
)


WEEKS_SCENARIO = Scenario(
    name="weeks",
    summary="the home tank for two weeks of a household in a row, tempered draws, and only the past draws in the "
    "observation (the last 24 h and a week ago): what a controller in a home can know (jaxheat.scenarios.daily)",
    params=scenario_params,
    episode=EPISODE,
    observation=WEEKS_OBSERVATION,
    training_tasks=weeks_training_distribution,
    held_out_tasks=held_out_households,
    tasks_help="{n} held-out generated households, two weeks each (home tank from 55 C on a Monday midnight, "
    "tempered draws, the past draws only; jaxheat.scenarios.daily)",
    held_out_label="households (two weeks each)",
    features="daily-history",
    shaping="draws",
    ppo=dict(total_timesteps=PPO_STEPS, gamma=GAMMA, eval_tasks=8),
    causal=dict(model=CAUSAL_MODEL, comfort_scale=CAUSAL_COMFORT_SCALE),
    horizon_steps=WEEKS * WEEK_STEPS,
    signals=True,
    summary_metrics=SCENARIO.summary_metrics,
    regret_as_share=True,
    gym_id=None,
    reproduce=ReproduceSpec(
        report="weeks",
        out_dir="results/weeks",
        ppo=dict(num_seeds=5),  # a learned result is a distribution: the mean, a 95% interval, the worst
        trains_on="generated households",
        stages=6,
    ),
    named_tasks=weeks_tasks_from_spec,
    named_tasks_help=WEEKS_TASK_SPECS,
)


def stratified_params(base=None, **overrides):
    """The daily scenario's home tank as a 12-node stratified tank, 1.2 m tall, its one 3 kW
    element near the bottom and its thermostat at a quarter of the height (jaxheat.plants.stratified)."""
    return scenario_params(base or tanks.stratified_home(), **overrides)


def heat_pump_params(base=None, **overrides):
    """The daily scenario's home tank as a heat pump water heater on that 12-node tank: a
    500 W compressor at a nominal COP of 3.5, its 3 kW elements as backup (jaxheat.plants.heatpump)."""
    return scenario_params(base or tanks.heat_pump_home(), **overrides)


def heat_pump_modes_params(base=None, **overrides):
    """:func:`heat_pump_params` with three actions: the controller picks off, the compressor
    or the lower element (jaxheat.plants.heatpump.HeatPumpModeParams)."""
    from jaxheat.plants.heatpump import HeatPumpModeParams

    return heat_pump_params(base or tanks.heat_pump_home(HeatPumpModeParams), **overrides)


# The plant scenarios' report (jaxheat reproduce --scenario daily-stratified, ...).
PLANT_REPORT = ReproduceSpec(
    report="daily-plant",
    out_dir="results",
    mcts_simulations=4,
    ppo=dict(eval_tasks=REAL_DAYS, eval_every_chunks=10, num_seeds=5),  # a learned result is a distribution
    check=check_reproduce,
    trains_on="generated draw days",
)


STRATIFIED = SCENARIO.on_plant(
    "daily-stratified",
    "the daily scenario on a 12-node stratified home tank (jaxheat.plants.stratified)",
    stratified_params,
    PLANT_REPORT,
)
HEAT_PUMP = SCENARIO.on_plant(
    "daily-heat-pump",
    "the daily scenario on a heat pump water heater (jaxheat.plants.heatpump)",
    heat_pump_params,
    PLANT_REPORT,
)
# The learner's comfort weight on the three-action heat pump (PPOConfig.comfort_scale): about one
# over the compressor's COP (3.5 nominal, less at a hot tank). The metered reward pays a joule the
# compressor delivers at 1/COP of what the two-action reward (on delivered heat) pays, so at x1 the
# learner weighs comfort about 3x as much against energy, and keeps the tank hotter. 5 seeds, best
# checkpoints, 150 real days: x1 0.784 kWh a day, x0.5 0.752, x0.3 0.711, x0.15 0.712; 0 L cold on
# every seed of each (the two-action PPO: 0.776; docs/plants.md).
MODES_COMFORT_SCALE = 0.3

# The controller picks the device, and the reward weighs the kWh it meters (HeatPumpModes).
# No shaping: the draws' potential (the degrees the tank lacks for the draws ahead) pays a
# quick heat-up, which only the element gives, and PPO with it ran the element (docs/plants.md).
HEAT_PUMP_MODES = dataclasses.replace(
    SCENARIO.on_plant(
        "daily-heat-pump-modes",
        "the daily heat pump with three actions: off, compressor, element; reward on metered electricity "
        "(jaxheat.plants.heatpump.HeatPumpModeParams)",
        heat_pump_modes_params,
        PLANT_REPORT,
    ),
    shaping="none",
    ppo={**SCENARIO.ppo, "comfort_scale": MODES_COMFORT_SCALE},
)
