import jax.numpy as jnp
import numpy as np
import pytest

from train.losses import gae, ppo_loss


def test_gae_with_lambda_one_and_gamma_one_is_return_to_go_minus_value():
    rewards = jnp.array([[1.0], [2.0], [3.0]])
    values = jnp.array([[0.5], [0.5], [0.5]])
    dones = jnp.array([[0.0], [0.0], [1.0]])
    adv, ret = gae(rewards, values, dones, jnp.array([10.0]), gamma=1.0, lam=1.0)
    np.testing.assert_allclose(ret[:, 0], [6.0, 5.0, 3.0])  # the episode ends at t=2: bootstrap value unused
    np.testing.assert_allclose(adv[:, 0], [5.5, 4.5, 2.5])


def test_gae_bootstraps_from_last_value_when_not_done():
    rewards = jnp.zeros((2, 1))
    values = jnp.zeros((2, 1))
    adv, ret = gae(rewards, values, jnp.zeros((2, 1)), jnp.array([4.0]), gamma=0.5, lam=1.0)
    np.testing.assert_allclose(ret[:, 0], [1.0, 2.0])


def test_gae_td0_when_lambda_zero():
    rewards = jnp.array([[1.0], [1.0]])
    values = jnp.array([[2.0], [3.0]])
    adv, _ = gae(rewards, values, jnp.zeros((2, 1)), jnp.array([5.0]), gamma=0.9, lam=0.0)
    np.testing.assert_allclose(adv[:, 0], [1 + 0.9 * 3 - 2, 1 + 0.9 * 5 - 3], rtol=1e-6)


def test_ppo_loss_on_a_tiny_batch_matches_hand_computation():
    logits = jnp.log(jnp.array([[0.5, 0.5], [0.2, 0.8]]))
    actions = jnp.array([0, 1])
    old_logp = jnp.log(jnp.array([0.25, 0.8]))  # ratio 2.0 (clipped to 1.2) and 1.0
    adv = jnp.array([1.0, -1.0])  # normalised: [1, -1] (std 1)
    values, old_values, returns = jnp.array([1.0, 0.0]), jnp.array([0.0, 0.0]), jnp.array([1.0, 1.0])
    loss, parts = ppo_loss(
        logits, values, actions, old_logp, old_values, adv, returns, clip_eps=0.2, vf_coef=0.5, ent_coef=0.0
    )
    # surrogate: min(2*1, 1.2*1) = 1.2 ; min(1*-1, 1*-1) = -1 ; mean = 0.1 ; loss = -0.1
    assert float(parts["policy_loss"]) == pytest.approx(-0.1, abs=1e-5)
    # value: v0 clipped to 0.2 -> max(0, 0.64)=0.64 ; v1: max(1, 1)=1 ; 0.5*mean = 0.41
    assert float(parts["value_loss"]) == pytest.approx(0.41, abs=1e-5)
    entropy = -(0.5 * np.log(0.5) * 2 + 0.2 * np.log(0.2) + 0.8 * np.log(0.8)) / 2
    assert float(parts["entropy"]) == pytest.approx(entropy, abs=1e-5)
    assert float(loss) == pytest.approx(-0.1 + 0.5 * 0.41, abs=1e-5)
