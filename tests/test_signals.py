"""Price and carbon signals in the task: reward, observation, validation, parity, data."""

from functools import partial

import gymnasium
import jax
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import jaxheat
import jaxheat.apps.gym  # noqa: F401  (jaxheat.apps.gym.HeaterVectorEnv below; gymnasium.make imports it only lazily)
from jaxheat import HeaterParams, ObservationSpec, Task, TaskDistribution
from jaxheat.controllers import BangBang, LatestStart, Optimal
from jaxheat.episode.reference import ReferenceHeaterEnv
from jaxheat.evaluation.evaluator import evaluate
from jaxheat.world.signals import SignalBank, daily_starts, load_de_2018, peak_window, two_rate_night, windows
from tests.budget import examples


def test_flat_signals_give_the_paper_results_bit_for_bit():
    tasks = TaskDistribution().sample(jax.random.key(0), (256,))
    for controller in (BangBang(), LatestStart(), Optimal()):
        plain = evaluate(controller, HeaterParams(), tasks)
        unweighted = evaluate(controller, HeaterParams(), tasks.replace(price=0.3, carbon=400.0))
        for name in ("episode_return", "on_steps", "regret", "final_temp_c"):
            np.testing.assert_array_equal(unweighted[name], plain[name])
        np.testing.assert_allclose(unweighted["cost"], plain["on_steps"] * 0.2 * 0.3, rtol=1e-6)
        # A priced flat signal is a dearer on-step: the same as a larger alpha.
        weighted = evaluate(controller, HeaterParams(w_cost=1.0), tasks.replace(price=0.3))
        alpha = HeaterParams().alpha_per_j + 0.3 * 0.2 / (0.95 * 6000 * 120)
        dearer = evaluate(controller, HeaterParams(alpha_per_j=alpha), tasks)
        np.testing.assert_array_equal(weighted["on_steps"], dearer["on_steps"])
        np.testing.assert_allclose(weighted["episode_return"], dearer["episode_return"], rtol=2e-6)
        assert float(np.mean(weighted["regret"])) == pytest.approx(float(np.mean(dearer["regret"])), abs=1e-6)


@pytest.mark.slow  # test budget
def test_signal_arrays_of_one_value_plan_as_the_flat_signal():
    tasks = TaskDistribution().sample(jax.random.key(1), (128,))
    flat = evaluate(Optimal(), HeaterParams(w_cost=1.0), tasks.replace(price=0.3), with_optimum=False)
    arrays = evaluate(
        Optimal(), HeaterParams(w_cost=1.0), tasks.replace(price=np.full(90, 0.3, np.float32)), with_optimum=False
    )
    np.testing.assert_allclose(arrays["episode_return"], flat["episode_return"], atol=2e-5)


def test_step_reward_weights_energy_cost_and_carbon():
    params = HeaterParams(w_energy=0.5, w_cost=2.0, w_carbon=1e-3)
    price = np.linspace(0.1, 0.5, 5).astype(np.float32)
    carbon = np.linspace(100, 500, 5).astype(np.float32)
    state, _ = jaxheat.reset(jax.random.key(0), params, Task(20.0, 60.0, 5, price=price, carbon=carbon))
    state = state.replace(time_step=np.int32(2))
    _, _, reward, _, info = jaxheat.step(params, state, 1)
    kwh = 6000 * 120 / 3.6e6
    expected = -(0.5 * 1.86e-8 * 0.95 * 6000 * 120 + (2.0 * price[2] + 1e-3 * carbon[2]) * kwh)
    assert float(reward) == pytest.approx(expected, rel=1e-6)
    assert float(info["cost"]) == pytest.approx(price[2] * kwh, rel=1e-6)
    assert float(info["carbon_g"]) == pytest.approx(carbon[2] * kwh, rel=1e-6)


def test_forecast_appends_the_next_k_steps_of_price_and_carbon_repeating_the_last():
    params, observation = HeaterParams(), ObservationSpec(forecast_steps=3)
    price = np.arange(4, dtype=np.float32)
    task = Task(20.0, 60.0, 4, price=price, carbon=10 * price)
    state, obs = jaxheat.reset(jax.random.key(0), params, task, observation=observation)
    assert obs.shape == (10,)
    np.testing.assert_array_equal(obs[4:], [0, 1, 2, 0, 10, 20])
    for _ in range(2):
        state, obs, *_ = jaxheat.step(params, state, 0, observation=observation)
    np.testing.assert_array_equal(obs[4:], [2, 3, 3, 20, 30, 30])
    assert jaxheat.observe(HeaterParams(), state).shape == (4,)  # k = 0: the paper's observation


@pytest.mark.parametrize(
    "bad, match",
    [
        (dict(price=np.array([0.1, np.nan, 0.2, 0.3])), "Task.price must be finite"),
        (dict(carbon=np.array([1.0, np.inf, 2.0, 3.0])), "Task.carbon must be finite"),
        (dict(price=np.ones(3)), "Task.price must be a scalar or have a last"),
        (dict(price=np.ones((3, 10)), t0_c=np.ones(4) * 20), "broadcast"),
    ],
)
def test_bad_signals_raise_value_errors_naming_the_field(bad, match):
    with pytest.raises(ValueError, match=match):
        evaluate(BangBang(), HeaterParams(), Task(**{**dict(t0_c=20.0, target_c=60.0, deadline_steps=4), **bad}))


def test_negative_prices_are_allowed_and_paid_for():
    price = -np.ones(10, np.float32)
    ev = evaluate(Optimal(), HeaterParams(w_cost=1.0), Task(55.0, 60.0, 10, price=price))
    assert float(ev["cost"]) < 0
    assert float(ev["regret"]) == pytest.approx(0.0, abs=1e-6)


@pytest.mark.parametrize(
    "field, value, match",
    [
        ("w_cost", -1.0, "w_cost must be >= 0"),
        ("w_carbon", float("nan"), "w_carbon must be finite"),
    ],
)
def test_bad_weights_raise_naming_the_field(field, value, match):
    with pytest.raises(ValueError, match=match):
        jaxheat.validate_params(HeaterParams(**{field: value}))


@pytest.mark.parametrize("value", [-1, 2.5])
def test_a_bad_forecast_length_raises_naming_the_field(value):
    with pytest.raises(ValueError, match="ObservationSpec.forecast_steps must be an integer in"):
        ObservationSpec(forecast_steps=value)


signal_params = st.fixed_dictionaries(
    dict(
        mass_kg=st.floats(30.0, 300.0),
        h_w_per_m2_k=st.floats(0.5, 60.0),
        power_on_w=st.floats(1000.0, 6000.0),
        w_energy=st.floats(0.0, 2.0),
        w_cost=st.floats(0.0, 3.0),
        w_carbon=st.floats(0.0, 1e-3),
    )
)


@settings(max_examples=examples(30), deadline=None)
@given(signal_params, st.integers(1, 40), st.integers(0, 4), st.integers(0, 2**31 - 1))
def test_core_gym_and_reference_agree_with_signals_and_forecast(phys, deadline, k, seed):
    rng = np.random.default_rng(seed)
    price = rng.normal(0.2, 0.3, deadline + 2).astype(np.float32)
    carbon = rng.uniform(0, 800, deadline + 2).astype(np.float32)
    params, observation = HeaterParams(**phys), ObservationSpec(forecast_steps=k)
    ref = ReferenceHeaterEnv(
        t0_c=20.0, target_c=55.0, deadline_steps=deadline, price=price, carbon=carbon, forecast_steps=k, **phys
    )
    adapter = gymnasium.make(
        "jaxheat/ImmersionHeater-v0",
        t0_c=20.0,
        target_c=55.0,
        deadline_steps=deadline,
        price=price,
        carbon=carbon,
        observation=observation,
        **phys,
    )
    r_obs, _ = ref.reset(seed=0)
    a_obs, _ = adapter.reset(seed=0)
    task = Task(20.0, 55.0, deadline, price=price, carbon=carbon)
    state, c_obs = jaxheat.reset(jax.random.key(0), params, task, observation=observation)
    step = jax.jit(partial(jaxheat.step, observation=observation))
    for a in rng.integers(0, 2, deadline):
        for obs in (a_obs, np.asarray(c_obs)):
            np.testing.assert_allclose(obs, r_obs, rtol=1e-5, atol=2e-4)
        r_obs, r_rew, r_term, _, r_info = ref.step(int(a))
        a_obs, a_rew, a_term, _, a_info = adapter.step(int(a))
        state, c_obs, c_rew, c_term, c_info = step(params, state, int(a))
        np.testing.assert_allclose([a_rew, float(c_rew)], r_rew, rtol=1e-5, atol=1e-5)
        for info in (a_info, c_info):
            np.testing.assert_allclose(
                [float(info["cost"]), float(info["carbon_g"])],
                [r_info["cost"], r_info["carbon_g"]],
                rtol=1e-5,
                atol=1e-6,
            )
        assert r_term == a_term == bool(c_term)


def test_gym_draws_signals_from_a_bank_and_takes_them_as_reset_options():
    bank = SignalBank(np.arange(3 * 40, dtype=np.float32).reshape(3, 40))
    env = gymnasium.make(
        "jaxheat/ImmersionHeater-v0",
        distribution=TaskDistribution(deadline_steps=(10, 40), signals=bank),
        observation=ObservationSpec(forecast_steps=2),
    )
    obs, _ = env.reset(seed=1)
    assert obs.shape == (8,) and env.observation_space.contains(obs)
    assert obs[4] in bank.price[:, 0] and obs[5] == obs[4] + 1
    obs, _ = env.reset(options={"price": np.full(40, 7.0, np.float32)})
    np.testing.assert_array_equal(obs[4:6], [7.0, 7.0])
    with pytest.raises(ValueError, match="price"):
        env.reset(options={"price": np.ones((2, 2, 40))})


def test_vector_env_with_signals_matches_single_envs():
    price = np.random.default_rng(0).uniform(0, 1, 30).astype(np.float32)
    vec = jaxheat.apps.gym.HeaterVectorEnv(
        num_envs=3,
        t0_c=20.0,
        target_c=50.0,
        deadline_steps=30,
        price=price,
        w_cost=1.0,
        observation=ObservationSpec(forecast_steps=1),
    )
    obs, _ = vec.reset(seed=0)
    np.testing.assert_allclose(obs[:, 4], price[0])
    obs, reward, *_ = vec.step(np.array([1, 0, 1]))
    np.testing.assert_allclose(obs[:, 4], price[1])
    kwh = 6000 * 120 / 3.6e6
    np.testing.assert_allclose(reward[[0, 2]], -(0.0127224 + price[0] * kwh), rtol=1e-4)


def test_the_built_in_german_2018_data_load_offline():
    data = load_de_2018()
    assert len(data) == 8760 and data.hours[0].startswith("2018-01-01T00:00")
    assert -0.2 < data.price.min() < 0 < data.price.mean() < 0.1  # EUR/kWh, with negative hours
    assert 100 < data.carbon.min() < data.carbon.mean() < 900  # gCO2/kWh
    nights = windows(data.price, daily_starts(19, 360), 360)
    assert nights.shape == (364, 360)
    np.testing.assert_array_equal(nights[0, :30], np.float32(data.price[19]))  # 30 steps of 120 s per hour
    assert nights[0, 30] == np.float32(data.price[20])


def test_tariff_presets_have_their_cheap_and_peak_hours():
    night = two_rate_night(720, start_hour=0)  # a day from midnight
    assert np.count_nonzero(night == 0.22) == 7 * 30 and night[0] == 0.22 and night[6 * 30] == 0.34
    peak = peak_window(720, start_hour=0)
    assert np.count_nonzero(peak == 0.45) == 4 * 30 and peak[17 * 30] == 0.45 and peak[21 * 30] == 0.28
    with pytest.raises(ValueError, match="hour"):
        two_rate_night(10, night_hours=(23, 25))


def test_cheapest_steps_heats_in_the_cheap_hours_and_matches_latest_start_on_flat_prices():
    from jaxheat.controllers import CheapestSteps

    params = jaxheat.home_tank(w_energy=0.0, w_cost=1.0, beta_per_c=0.1)
    price = two_rate_night(360)  # 19:00 to 07:00, cheap from 23:00 to 06:00
    tasks = Task(t0_c=np.array([40.0, 45.0]), target_c=60.0, deadline_steps=360, price=price)
    ev = evaluate(CheapestSteps(), params, tasks, trajectory=True)
    on = ev.trajectory["action"].astype(bool)
    assert np.all(price[np.nonzero(on[0])[0]] == 0.22) and np.all(ev["on_target"])
    assert np.all(ev["regret"] < 0.01 * np.abs(ev["optimal_return"]))
    flat = TaskDistribution().sample(jax.random.key(2), (64,))
    np.testing.assert_array_equal(
        evaluate(CheapestSteps(), HeaterParams(), flat, with_optimum=False)["on_steps"],
        evaluate(LatestStart(), HeaterParams(), flat, with_optimum=False)["on_steps"],
    )
