"""GAE and the clipped PPO loss (pure functions of arrays)."""

from __future__ import annotations

import jax
import jax.numpy as jnp


def gae(rewards, values, dones, last_value, gamma: float, lam: float):
    """Generalised advantage estimates over a [T, N] rollout; ``dones[t]`` ends step t's episode."""

    def backward(carry, x):
        next_adv, next_value = carry
        reward, value, done = x
        not_done = 1.0 - done
        delta = reward + gamma * next_value * not_done - value
        adv = delta + gamma * lam * not_done * next_adv
        return (adv, value), adv

    _, adv = jax.lax.scan(backward, (jnp.zeros_like(last_value), last_value), (rewards, values, dones), reverse=True)
    return adv, adv + values


def ppo_loss(
    logits,
    values,
    actions,
    old_log_probs,
    old_values,
    advantages,
    returns,
    clip_eps: float,
    vf_coef: float,
    ent_coef: float,
):
    """Clipped surrogate + clipped value loss - entropy bonus; returns (loss, parts)."""
    log_probs_all = jax.nn.log_softmax(logits)
    log_probs = jnp.take_along_axis(log_probs_all, actions[..., None], axis=-1)[..., 0]
    ratio = jnp.exp(log_probs - old_log_probs)
    adv = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
    policy_loss = -jnp.minimum(ratio * adv, jnp.clip(ratio, 1 - clip_eps, 1 + clip_eps) * adv).mean()
    v_clipped = old_values + jnp.clip(values - old_values, -clip_eps, clip_eps)
    value_loss = 0.5 * jnp.maximum((values - returns) ** 2, (v_clipped - returns) ** 2).mean()
    entropy = -(jnp.exp(log_probs_all) * log_probs_all).sum(-1).mean()
    loss = policy_loss + vf_coef * value_loss - ent_coef * entropy
    return loss, dict(policy_loss=policy_loss, value_loss=value_loss, entropy=entropy)
