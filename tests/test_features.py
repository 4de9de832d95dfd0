import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import jaxheat
import jaxheat.plants.base
from jaxheat.policy.deploy import OLD_FORMAT, NumpyPolicy
from jaxheat.policy.features import num_inputs, policy_inputs, steps_needed
from train import PPOConfig, checkpoint

PARAMS = jaxheat.HeaterParams()
LF, Q = float(PARAMS.loss_factor), float(PARAMS.heat_rise_c)
SCALES = dict(obs_center=(45.0, 60.0, 20.0, 45.0), obs_scale=(15.0, 15.0, 10.0, 30.0))


def final_temp_after_full_power(temp, target, ambient, steps_left, on_steps):
    """Simulate: off until ``on_steps`` before the deadline, then full power (the env's Euler step)."""
    params = PARAMS.replace(ambient_c=ambient)
    t = jnp.float32(temp)
    for k in range(steps_left):
        t = jaxheat.plants.base.transition_temp(params, t, jnp.int32(k >= steps_left - on_steps))
    return float(t)


@settings(max_examples=40, deadline=None)
@given(temp=st.floats(10, 40), target=st.floats(40, 80), steps_left=st.integers(20, 90))
def test_steps_needed_is_the_full_power_time_that_lands_on_the_target(temp, target, steps_left):
    n = float(steps_needed(np.array([temp, target, 20.0, steps_left], np.float32), LF, Q))
    k = int(np.floor(n))
    assume(0 <= k < steps_left)
    low = final_temp_after_full_power(temp, target, 20.0, steps_left, k)
    high = final_temp_after_full_power(temp, target, 20.0, steps_left, k + 1)
    assert low <= target + 1e-3 and high >= target - 1e-3


def test_without_losses_steps_needed_is_the_heat_needed_in_on_steps():
    obs = np.array([[20.0, 60.0, 20.0, 50.0], [70.0, 60.0, 20.0, 10.0]], np.float32)
    np.testing.assert_allclose(steps_needed(obs, 0.0, 4.0), [10.0, -2.5])


def test_unreachable_targets_give_finite_inputs():
    obs = np.array([[10.0, 900.0, 20.0, 5.0], [900.0, 10.0, 20.0, 1e5], [20.0, 60.0, 20.0, 0.0]], np.float32)
    x = policy_inputs(obs, features="physics", loss_factor=LF, heat_rise_c=Q, **SCALES)
    assert x.shape == (3, num_inputs("physics")) and np.all(np.isfinite(x))


@settings(max_examples=25, deadline=None)
@given(
    temp=st.floats(-20, 120),
    target=st.floats(0, 100),
    ambient=st.floats(-10, 40),
    steps_left=st.integers(0, 500),
    loss_factor=st.sampled_from([0.0, 1e-7, LF, 0.5]),
)
def test_numpy_and_jax_inputs_agree(temp, target, ambient, steps_left, loss_factor):
    obs = np.array([temp, target, ambient, steps_left], np.float32)
    kw = dict(features="physics", loss_factor=loss_factor, heat_rise_c=Q, **SCALES)
    np.testing.assert_allclose(
        np.asarray(policy_inputs(jnp.asarray(obs), xp=jnp, **kw)), policy_inputs(obs, **kw), rtol=2e-5, atol=2e-5
    )


def test_raw_inputs_are_the_normalised_observation():
    obs = np.array([45.0, 75.0, 10.0, 15.0], np.float32)
    np.testing.assert_allclose(
        policy_inputs(obs, features="raw", loss_factor=LF, heat_rise_c=Q, **SCALES), [0.0, 1.0, -1.0, -1.0]
    )


def test_unknown_feature_set_is_rejected_by_name():
    with pytest.raises(ValueError, match="PPOConfig.features"):
        PPOConfig(features="fourier")
    with pytest.raises(ValueError, match="features must be one of"):
        policy_inputs(np.zeros(4), features="fourier", loss_factor=LF, heat_rise_c=Q, **SCALES)


def test_checkpoints_from_before_the_features_load_as_raw_observation_policies():
    config = PPOConfig().to_dict()
    del config["features"]
    assert checkpoint.config_of({"config": config}).features == "raw"
    assert checkpoint.config_of({"config": PPOConfig().to_dict()}).features == "physics"


def test_old_policy_exports_still_load_and_act_on_the_raw_observation(tmp_path):
    rng = np.random.default_rng(0)
    kernels = [rng.normal(size=(4, 8)).astype(np.float32), rng.normal(size=(8, 2)).astype(np.float32)]
    biases = [np.zeros(8, np.float32), np.zeros(2, np.float32)]
    np.savez(
        tmp_path / "old.npz",
        format=np.array(OLD_FORMAT),
        obs_center=np.zeros(4, np.float32),
        obs_scale=np.ones(4, np.float32),
        kernel_0=kernels[0],
        bias_0=biases[0],
        kernel_1=kernels[1],
        bias_1=biases[1],
    )
    policy = NumpyPolicy.load(tmp_path / "old.npz")
    obs = rng.normal(size=(16, 4)).astype(np.float32)
    np.testing.assert_array_equal(policy.act(obs), np.argmax(np.tanh(obs @ kernels[0]) @ kernels[1], -1))


def test_a_physics_policy_needs_its_tank_constants():
    kernels, biases = [np.zeros((8, 2), np.float32)], [np.zeros(2, np.float32)]
    with pytest.raises(ValueError, match="loss_factor and heat_rise_c"):
        NumpyPolicy(kernels, biases, np.zeros(4), np.ones(4), features="physics")
    with pytest.raises(ValueError, match="features must be one of"):
        NumpyPolicy(kernels, biases, np.zeros(4), np.ones(4), features="fourier")


def test_a_tariff_policys_step_cost_is_the_envs_and_saved_folded_costs_are_read_as_stored():
    """The tariff inputs price each forecast step with jaxheat.core.reward.on_step_cost of the
    training params' terms (cost_terms), exactly as the env's step does; four costs saved
    before 0.2.0 hold the kWh folded into the weights, and are read as stored (a kWh of 1)."""
    from jaxheat.core.reward import params_step_cost
    from jaxheat.policy.features import cost_terms, forecast_costs, tariff_inputs
    from jaxheat.scenarios import tariff

    params = tariff.scenario_params()
    price = np.linspace(0.05, 0.4, 8, dtype=np.float32)
    carbon = np.linspace(100.0, 400.0, 8, dtype=np.float32)
    terms = cost_terms(params)
    np.testing.assert_array_equal(
        forecast_costs(terms, price, carbon), np.asarray(params_step_cost(params, price, carbon))
    )
    energy, w_cost, w_carbon, beta, kwh = terms
    folded = (energy, w_cost * kwh, w_carbon * kwh, beta)
    as_trained = energy + (folded[1] * price + folded[2] * carbon) * 1.0
    np.testing.assert_array_equal(forecast_costs(folded, price, carbon), as_trained)
    obs = np.concatenate([[40.0, 60.0, 20.0, 8.0], price, carbon]).astype(np.float32)[None]
    constants = (float(params.loss_factor), float(params.heat_rise_c))
    np.testing.assert_allclose(
        tariff_inputs(obs, 8, *constants, terms), tariff_inputs(obs, 8, *constants, folded), rtol=1e-5
    )
