"""Hot-water draws, continuing days, comfort and legionella: the core against the reference,
the optimum against brute force, and the draw data."""

import itertools
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import jaxheat
from jaxheat import CONTINUING, DEADLINE, EpisodeSpec, HeaterParams, ObservationSpec, Task
from jaxheat.controllers import Optimal, Thermostat
from jaxheat.controllers.temperature_dp import end_value
from jaxheat.core.tasks import as_task
from jaxheat.episode.reference import ReferenceHeaterEnv
from jaxheat.episode.wrappers import auto_reset, start_auto_reset
from jaxheat.evaluation.evaluator import evaluate
from jaxheat.scenarios import daily
from jaxheat.world.draws import DrawBank, DrawGenerator, load_vdi_4655, vdi_week
from tests.budget import examples

step = jax.jit(jaxheat.step, static_argnames=("episode", "observation"))
FIELDS = (
    "mass_kg",
    "h_w_per_m2_k",
    "power_on_w",
    "mains_c",
    "t_min_c",
    "w_comfort",
    "w_legionella",
    "legionella_c",
    "legionella_hold_s",
    "legionella_period_s",
    "max_temp_c",
)


def _rollout(params, task, actions, episode=DEADLINE):
    state = jaxheat.init_state(as_task(task))
    out = []
    for a in actions:
        state, obs, reward, terminated, info = step(params, state, int(a), episode=episode)
        out.append((np.asarray(obs), float(reward), bool(terminated), jax.device_get(info)))
    return state, out


def test_a_zero_draw_day_steps_exactly_as_the_deadline_task():
    params = jaxheat.home_tank()
    actions = np.random.default_rng(3).uniform(size=720) < 0.1  # stays below the day's 85 degC cut-out
    deadline_state, deadline = _rollout(params, Task(50.0, 60.0, 720), actions)
    day_state, day = _rollout(
        daily.scenario_params(w_comfort=0.0), Task(50.0, 60.0, 720, draw_l=np.zeros(720)), actions, CONTINUING
    )
    assert np.array_equal([o[0][0] for o in deadline], [o[0][0] for o in day])  # temperature, bit for bit
    assert [o[3]["heat_wh"] for o in deadline] == [o[3]["heat_wh"] for o in day]
    assert [o[1] for o in deadline[:-1]] == [o[1] for o in day[:-1]]  # the same energy reward but the deadline's
    assert deadline[-1][2] and not day[-1][2] and bool(day[-1][3]["truncated"])
    assert max(o[0][0] for o in day) < 85.0 and sum(actions) > 50


physics = st.fixed_dictionaries(
    dict(
        mass_kg=st.floats(30.0, 300.0),
        h_w_per_m2_k=st.floats(0.5, 40.0),
        power_on_w=st.floats(1000.0, 6000.0),
        mains_c=st.floats(2.0, 20.0),
        t_min_c=st.floats(35.0, 55.0),
        w_comfort=st.floats(0.0, 0.1),
        w_cold_l=st.floats(0.0, 0.01),
        tap_c=st.sampled_from([0.0, 40.0]),
        w_legionella=st.floats(0.0, 1.0),
        legionella_c=st.floats(50.0, 65.0),
        legionella_hold_s=st.floats(120.0, 1200.0),
        legionella_period_s=st.floats(600.0, 6000.0),
        max_temp_c=st.floats(55.0, 90.0),
    )
)


@settings(max_examples=examples(25), deadline=None)
@given(physics, st.floats(20.0, 70.0), st.integers(1, 60), st.booleans(), st.integers(0, 3), st.integers(0, 2**31 - 1))
def test_draws_continuing_days_and_their_metrics_agree_with_the_reference(phys, t0, horizon, continuing, bins, seed):
    rng = np.random.default_rng(seed)
    draws = (rng.uniform(0, 25, horizon) * (rng.uniform(size=horizon) < 0.4)).astype(np.float32)
    age = float(rng.uniform(0, 3000))
    params = HeaterParams(**phys)
    specs = dict(
        episode=EpisodeSpec(continuing=continuing),
        observation=ObservationSpec(draw_forecast_bins=bins, draw_bin_steps=4),
    )
    ref = ReferenceHeaterEnv(
        t0_c=t0,
        target_c=45.0,
        deadline_steps=horizon,
        draw_l=draws,
        legionella_age_s=age,
        continuing=continuing,
        draw_forecast_bins=bins,
        draw_bin_steps=4,
        **phys,
    )
    r_obs, _ = ref.reset(seed=0)
    state, obs = jaxheat.reset(
        jax.random.key(0), params, Task(t0, 45.0, horizon, draw_l=draws, legionella_age_s=age), **specs
    )
    np.testing.assert_allclose(obs, r_obs, atol=1e-4)
    for a in rng.integers(0, 2, horizon):
        served = ref.temp  # a draw's temperature: float32 and float64 may fall either side of t_min there
        near_t_min = abs(served - params.t_min_c) < 1e-3
        r_obs, r_rew, r_term, r_trunc, r_info = ref.step(int(a))
        state, obs, reward, terminated, info = step(params, state, int(a), **specs)
        np.testing.assert_allclose(obs[0], ref.temp, atol=2e-3)
        np.testing.assert_allclose(obs[1:], r_obs[1:], atol=2e-3)
        if not near_t_min:
            np.testing.assert_allclose(float(reward), r_rew, atol=1e-4, rtol=1e-4)
        assert (bool(terminated), bool(info["truncated"])) == (r_term, r_trunc)
        for name in ("draw_l", "deficit_cl", "overdue_s", "heat_wh"):
            np.testing.assert_allclose(float(info[name]), r_info[name], atol=2e-3, rtol=1e-4)
        if not near_t_min:
            assert float(info["cold_l"]) == pytest.approx(r_info["cold_l"], abs=1e-4)
    assert r_term or r_trunc


def test_the_evaluator_reports_comfort_and_legionella_for_every_controller():
    params = daily.scenario_params(mass_kg=100.0)
    draws = np.zeros(60, np.float32)
    draws[10] = 20.0  # served at the start temperature, 40 degC: 5 K below t_min
    task = Task(
        np.float32([40.0]),
        np.float32([45.0]),
        np.int32([60]),
        draw_l=draws[None],
        legionella_age_s=np.float32([params.legionella_period_s - 1800.0]),
    )
    ev = evaluate(jaxheat.controllers.Constant(0), params, task, with_optimum=False, episode=daily.EPISODE)
    assert ev["draw_l"][0] == pytest.approx(20.0)
    assert ev["cold_l"][0] == pytest.approx(20.0)
    assert ev["deficit_cl"][0] == pytest.approx(20.0 * (45.0 - float(jnp.asarray(40.0))), rel=0.05)
    assert ev["served_hot_share"][0] == 0.0
    assert ev["legionella_overdue_h"][0] == pytest.approx(1.5)  # 3 h past 30 min before due
    assert not ev["legionella_ok"][0]
    assert ev["episode_return"][0] < 0  # the comfort term
    stored = (ev["final_temp_c"][0] - 40.0) * 100.0 * 4184.0 / 3600.0
    assert ev["net_heat_wh"][0] == pytest.approx(ev["heat_wh"][0] - stored, rel=1e-4)


def test_a_held_hot_tank_disinfects_and_resets_its_age():
    params = HeaterParams(legionella_hold_s=600.0)
    state = jaxheat.init_state(as_task(Task(70.0, 45.0, 20, legionella_age_s=5000.0)))
    ages = []
    for _ in range(8):
        state, *_ = step(params, state, 1, episode=CONTINUING)
        ages.append(float(state.legionella_age_s))
    assert ages[:4] == [5120.0, 5240.0, 5360.0, 5480.0] and ages[4] == 0.0  # 5 steps of 120 s at >= 60 degC


@pytest.mark.parametrize("bad, match", [(-1.0, ">= 0 litres"), (np.nan, "finite"), (60.0, "mass_kg")])
def test_bad_draws_are_refused_naming_the_field(bad, match):
    draws = np.zeros(10)
    draws[3] = bad
    with pytest.raises(ValueError, match="Task.draw_l") as err:
        jaxheat.reset(jax.random.key(0), HeaterParams(), Task(20.0, 60.0, 10, draw_l=draws))
    assert match in str(err.value)
    with pytest.raises(ValueError, match="Task.draw_l"):
        evaluate(Thermostat(), HeaterParams(), Task(np.float32([20.0]), 60.0, 10, draw_l=draws[None]))


def test_bad_daily_params_are_refused_naming_the_field():
    for field, value in (("legionella_hold_s", 0.0), ("w_comfort", -1.0), ("mains_c", np.nan)):
        with pytest.raises(ValueError, match=f"HeaterParams.{field}"):
            jaxheat.validate_params(HeaterParams(**{field: value}))


def test_auto_reset_starts_a_new_day_where_one_was_truncated():
    params = daily.scenario_params()
    distribution = daily.training_distribution(DrawBank(load_vdi_4655()[0][:5]))

    def reset_fn(key, p):
        state = jaxheat.init_state(distribution.sample(key, (3,)))
        return state, jaxheat.observe(p, state)

    state, _ = start_auto_reset(reset_fn, jax.random.key(0), params)
    state = state.replace(env_state=state.env_state.replace(time_step=jnp.int32([719, 10, 719])))
    day_step = partial(jaxheat.step, episode=daily.EPISODE)
    new, obs, reward, terminated, info = auto_reset(reset_fn, day_step)(params, state, jnp.zeros(3, jnp.int32))
    assert not bool(terminated.any())
    assert np.asarray(info["truncated"]).tolist() == [True, False, True]
    assert np.asarray(new.env_state.time_step).tolist() == [0, 11, 0]


def _brute_force_best(params, task, horizon, episode):
    s0 = jaxheat.init_state(as_task(task))
    seqs = jnp.asarray(list(itertools.product([0, 1], repeat=horizon)), jnp.int32)

    def value(seq):
        def body(s, a):
            s, _, r, _, _ = jaxheat.step(params, s, a, episode=episode)
            return s, r

        s, r = jax.lax.scan(body, s0, seq)
        # a continuing plan also values the heat left in the tank (a deadline's is in the reward)
        return r.sum() + (end_value(params, s0, s.temp_c, horizon, episode) if episode.continuing else 0.0)

    return float(jnp.max(jax.vmap(value)(seqs))), s0


@settings(max_examples=examples(12), deadline=None)  # 4 in the fast tier, 12 in make test-all
@given(st.integers(0, 2**31 - 1), st.booleans(), st.integers(2, 10))
def test_the_optimum_with_draws_equals_brute_force_on_short_horizons(seed, continuing, horizon):
    rng = np.random.default_rng(seed)
    params = HeaterParams(
        mass_kg=float(rng.uniform(30, 100)),
        w_comfort=float(rng.uniform(0.001, 0.05)),
        max_temp_c=float(rng.uniform(50, 70)),
        w_cost=float(rng.uniform(0, 0.05)),
        w_cold_l=float(rng.uniform(0, 0.005)),
        tap_c=float(rng.choice([0.0, 40.0])),
    )
    draws = (rng.uniform(0, 10, horizon) * (rng.uniform(size=horizon) < 0.5)).astype(np.float32)
    task = Task(
        float(rng.uniform(40, 55)),
        float(rng.uniform(45, 60)),
        horizon,
        draw_l=draws,
        price=rng.uniform(-0.1, 0.5, horizon).astype(np.float32),
    )
    episode = EpisodeSpec(continuing=continuing)
    best, s0 = _brute_force_best(params, task, horizon, episode)
    ev = evaluate(
        Optimal(comfort_margin_c=0.0),
        params,
        jax.tree.map(lambda x: np.asarray(x)[None], task),
        with_optimum=False,
        episode=episode,
    )
    planned = float(ev["episode_return"][0])
    if continuing:
        planned += float(end_value(params, s0, ev["final_temp_c"][0], horizon, episode))
    assert planned >= best - 1e-5 * max(1.0, abs(best))


def test_the_thermostat_keeps_its_deadband():
    params = daily.scenario_params()
    ev = evaluate(
        Thermostat(setpoint_c=60.0, deadband_c=5.0),
        params,
        daily.held_out_tasks(4),
        trajectory=True,
        with_optimum=False,
        episode=daily.EPISODE,
    )
    temps, actions = ev.trajectory["temp_c"][:, :-1], ev.trajectory["action"]
    assert np.all(actions[temps < 55.0] == 1)
    assert np.all(actions[temps >= 60.0] == 0)
    assert ev["heat_wh"].min() > 0


def test_the_thermostat_boost_disinfects_before_it_is_overdue():
    params = daily.scenario_params(tap_c=0.0)  # untempered: the hotter tank costs heat the draws take
    week = daily.week_task()
    week = week.replace(legionella_age_s=np.float32([3 * 86400.0]))
    plain = evaluate(Thermostat(), params, week, with_optimum=False, episode=daily.EPISODE)
    boosted = evaluate(Thermostat(legionella_boost=True), params, week, with_optimum=False, episode=daily.EPISODE)
    assert not plain["legionella_ok"][0] and boosted["legionella_ok"][0]
    assert boosted["heat_wh"][0] > plain["heat_wh"][0]


def test_the_generator_gives_its_mean_volume_with_morning_and_evening_peaks():
    generator = DrawGenerator(days=7)
    weeks = np.asarray(generator.sample(jax.random.key(0), (24,)))  # each day drawn on its own
    assert weeks.shape == (24, 5040) and weeks.min() >= 0
    days = weeks.reshape(168, 720)
    assert days.sum(1).mean() == pytest.approx(generator.mean_daily_l, rel=0.05)
    hourly = days.reshape(168, 24, 30).sum(2).mean(0)
    assert hourly[7] > 3 * hourly[2] and hourly[19] > 3 * hourly[2]
    assert not np.array_equal(days[0], days[1])
    with pytest.raises(ValueError, match="DrawGenerator.days"):
        DrawGenerator(days=0)


def test_the_real_vdi_days_are_whole_days_of_litres():
    draws, labels = load_vdi_4655()
    assert draws.shape == (150, 720) and len(set(labels)) == 150 and draws.min() >= 0
    daily_l = draws.sum(1)
    assert 50 < daily_l.min() < daily_l.mean() < daily_l.max() < 300  # 4 persons, 500 kWh each a year, 45 K
    annual_mean_l = 4 * 500 / 365 * 3.6e6 / (4184 * 45)  # the day types weigh equally here, not by their days a year
    assert 0.8 * annual_mean_l < daily_l.mean() < 1.4 * annual_mean_l
    assert load_vdi_4655(persons=2)[0].sum() < draws.sum()
    assert vdi_week().shape == (5040,)
    assert DrawBank(draws).sample(jax.random.key(0), (5,)).shape == (5, 720)
    with pytest.raises(ValueError, match="persons"):
        load_vdi_4655(persons=0)


@pytest.mark.slow  # test budget: compiling the household generator takes about 5 s
def test_a_household_keeps_its_habits_from_week_to_week():
    from jaxheat.world.draws import HouseholdGenerator

    weeks = np.asarray(HouseholdGenerator(weeks=2).sample(jax.random.key(0), (24,)))
    assert weeks.shape == (24, 2 * 5040) and weeks.min() >= 0
    hourly = weeks.reshape(24, 14, 24, 30).sum(3)
    first, second = hourly[:, :7].mean(1), hourly[:, 7:].mean(1)
    within = np.mean([np.corrcoef(first[h], second[h])[0, 1] for h in range(24)])
    across = np.mean([np.corrcoef(first[h], second[(h + 1) % 24])[0, 1] for h in range(24)])
    assert within > across + 0.1  # its own second week looks more like its first than another home's does
    daily_l = weeks.reshape(24, 14, 720).sum(2)
    assert 60 < daily_l.mean() < 250 and not np.array_equal(daily_l[0, 0], daily_l[0, 1])
    with pytest.raises(ValueError, match="HouseholdGenerator.weeks must be an integer in \\[1, 52\\]"):
        HouseholdGenerator(weeks=0)


@pytest.mark.slow  # test budget: two compiles of the household generator, about 5 s each
def test_a_household_on_a_routine_repeats_its_first_week_and_the_others_are_unchanged():
    from jaxheat.world.draws import HouseholdGenerator

    key = jax.random.key(3)
    plain = np.asarray(HouseholdGenerator(weeks=3).sample(key, (64,))).reshape(64, 3, -1)
    mixed = np.asarray(HouseholdGenerator(weeks=3, routine_share=0.5).sample(key, (64,))).reshape(64, 3, -1)
    routine = np.all(mixed[:, 1:] == mixed[:, :1], axis=(1, 2))
    assert 16 <= routine.sum() <= 48  # about half of them
    np.testing.assert_array_equal(mixed[~routine], plain[~routine])  # the others: bit for bit as at share 0
    np.testing.assert_array_equal(mixed[routine][:, 0], plain[routine][:, 0])  # the same households, week 1
    assert not np.any(np.all(plain[:, 1:] == plain[:, :1], axis=(1, 2)))  # at share 0 no week repeats


@pytest.mark.parametrize("share", [-0.1, 1.5, float("nan"), True, "half"])
def test_a_routine_share_outside_0_to_1_is_refused_by_name(share):
    from jaxheat.world.draws import HouseholdGenerator

    with pytest.raises(ValueError, match="HouseholdGenerator.routine_share must be a number in \\[0, 1\\]"):
        HouseholdGenerator(weeks=2, routine_share=share)


@settings(max_examples=examples(8), deadline=None)
@given(st.integers(0, 2**31 - 1), st.sampled_from([0.0, 40.0]))
def test_the_history_a_controller_sees_agrees_with_the_reference(seed, tap_c):
    """The "history" observation (the last 24 h and a week ago, in half hours) equals the
    NumPy reference's, computed there from the past draws directly, over 8 days of 10-minute steps."""
    rng = np.random.default_rng(seed)
    day = 144
    horizon = day * 8
    draws = (rng.uniform(0, 30, horizon) * (rng.uniform(size=horizon) < 0.2)).astype(np.float32)
    params = daily.scenario_params(tap_c=tap_c, dt_s=600.0)
    observation = daily.WEEKS_OBSERVATION.replace(draw_bin_steps=3)  # 10-minute steps: 3 to the half hour
    phys = {
        name: float(getattr(params, name))
        for name in ("mass_kg", "h_w_per_m2_k", "area_m2", "power_on_w", "tap_c", "w_comfort", "w_cold_l", "dt_s")
    }
    ref = ReferenceHeaterEnv(
        t0_c=55.0,
        target_c=45.0,
        deadline_steps=horizon,
        draw_l=draws,
        continuing=True,
        draw_forecast_bins=observation.draw_forecast_bins,
        draw_bin_steps=observation.draw_bin_steps,
        draw_information="history",
        **phys,
    )
    r_obs, _ = ref.reset(seed=0)
    specs = dict(episode=CONTINUING, observation=observation)
    state, obs = jaxheat.reset(jax.random.key(0), params, Task(55.0, 45.0, horizon, draw_l=draws), **specs)
    assert obs.shape == r_obs.shape == (7 + 3 + 48 + 12,)
    actions = rng.uniform(size=horizon) < 0.3
    week = 7 * day
    checked = set(rng.integers(0, horizon, 40)) | {0, 1, 2, 3, day - 1, day, week - 1, week, week + 1, horizon - 1}
    for t, a in enumerate(actions):
        if t in checked:
            np.testing.assert_allclose(np.asarray(obs)[7:], r_obs[7:], atol=2e-3)
            np.testing.assert_allclose(obs[0], ref.temp, atol=2e-3)
        r_obs, *_ = ref.step(int(a))
        state, obs, *_ = step(params, state, int(a), **specs)
