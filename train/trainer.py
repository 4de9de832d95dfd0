"""PPO in pure JAX: ``make_train(config)`` returns pure, jittable functions.

``train(key)`` is the whole run as one jitted function (``vmap`` it over keys for many
seeds). The command line instead calls ``init(key)`` once and ``run_chunk(state)``
repeatedly (``config.chunk_updates`` updates each) for progress, logs and checkpoints;
both paths run the same update and give identical parameters.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import optax
from flax import struct

from jaxheat.env import EnvState, init_state, observe, step
from jaxheat.params import HeaterParams, TaskDistribution
from train.config import PPOConfig
from train.losses import gae, ppo_loss
from train.networks import make_network


@struct.dataclass
class RunnerState:
    """Everything a run needs to continue: saved whole in a checkpoint."""

    network: Any  # flax params of ActorCritic
    opt_state: Any
    env_state: EnvState
    episode_return: jax.Array  # running return of each env's current episode
    episode_heat_wh: jax.Array
    key: jax.Array  # raw uint32 key data (serialisable)
    update: jax.Array  # int32 number of updates done


class Transition(NamedTuple):
    obs: jax.Array
    action: jax.Array
    log_prob: jax.Array
    value: jax.Array
    reward: jax.Array
    done: jax.Array


METRIC_NAMES = ("episode_return", "episode_heat_wh", "episodes", "policy_loss", "value_loss", "entropy", "learning_rate")


def make_train(config: PPOConfig, params: HeaterParams = HeaterParams(), distribution: TaskDistribution = TaskDistribution()):
    """Return ``(init, run_chunk, train, network)`` for this config."""
    network = make_network(config, params)
    num_updates = config.num_updates
    minibatch_size = config.batch_size // config.num_minibatches

    def schedule(count):
        steps_per_update = config.update_epochs * config.num_minibatches
        frac = jnp.maximum(1.0 - (count // steps_per_update) / num_updates, 0.0)
        return config.learning_rate * (frac if config.anneal_lr else 1.0)

    optimizer = optax.chain(optax.clip_by_global_norm(config.max_grad_norm), optax.adam(schedule, eps=1e-5))

    def reset_envs(key, n):
        return init_state(distribution.sample(key, (n,)))

    def init(key: jax.Array) -> RunnerState:
        key = jax.random.wrap_key_data(key) if key.dtype == jnp.uint32 else key
        k_net, k_env, k_run = jax.random.split(key, 3)
        net_params = network.init(k_net, jnp.zeros((1, 4), jnp.float32))
        n = config.num_envs
        return RunnerState(
            network=net_params,
            opt_state=optimizer.init(net_params),
            env_state=reset_envs(k_env, n),
            episode_return=jnp.zeros(n, jnp.float32),
            episode_heat_wh=jnp.zeros(n, jnp.float32),
            key=jax.random.key_data(k_run),
            update=jnp.zeros((), jnp.int32),
        )

    def env_step(carry, _):
        runner, key = carry
        key, k_act, k_reset = jax.random.split(key, 3)
        obs = observe(params, runner.env_state)
        logits, value = network.apply(runner.network, obs)
        action = jax.random.categorical(k_act, logits)
        log_prob = jnp.take_along_axis(jax.nn.log_softmax(logits), action[:, None], axis=-1)[:, 0]
        env_state, _, reward, done, info = step(params, runner.env_state, action)
        fresh = reset_envs(k_reset, config.num_envs)
        env_state = jax.tree.map(lambda a, b: jnp.where(done, a, b), fresh, env_state)
        ep_return = runner.episode_return + reward
        ep_heat = runner.episode_heat_wh + info["heat_wh"]
        stats = (jnp.sum(ep_return * done), jnp.sum(ep_heat * done), jnp.sum(done))
        runner = runner.replace(env_state=env_state, episode_return=jnp.where(done, 0.0, ep_return),
                                episode_heat_wh=jnp.where(done, 0.0, ep_heat))
        transition = Transition(obs, action, log_prob, value, reward * config.reward_scale, done.astype(jnp.float32))
        return (runner, key), (transition, stats)

    def update(runner: RunnerState, _):
        key = jax.random.wrap_key_data(runner.key)
        key, k_roll, k_perm = jax.random.split(key, 3)
        (runner, _), (traj, stats) = jax.lax.scan(env_step, (runner, k_roll), None, config.num_steps)
        last_value = network.apply(runner.network, observe(params, runner.env_state))[1]
        advantages, returns = gae(traj.reward, traj.value, traj.done, last_value, config.gamma, config.gae_lambda)

        def epoch(carry, k):
            net, opt_state = carry
            batch = (traj.obs, traj.action, traj.log_prob, traj.value, advantages, returns)
            batch = jax.tree.map(lambda x: x.reshape((config.batch_size,) + x.shape[2:]), batch)
            perm = jax.random.permutation(k, config.batch_size)
            batch = jax.tree.map(lambda x: x[perm].reshape((config.num_minibatches, minibatch_size) + x.shape[1:]), batch)

            def minibatch(carry, mb):
                net, opt_state = carry
                obs, action, old_logp, old_value, adv, ret = mb

                def loss_fn(net):
                    logits, value = network.apply(net, obs)
                    return ppo_loss(logits, value, action, old_logp, old_value, adv, ret,
                                    config.clip_eps, config.vf_coef, config.ent_coef)

                (_, parts), grads = jax.value_and_grad(loss_fn, has_aux=True)(net)
                updates, opt_state = optimizer.update(grads, opt_state, net)
                return (optax.apply_updates(net, updates), opt_state), parts

            (net, opt_state), parts = jax.lax.scan(minibatch, (net, opt_state), batch)
            return (net, opt_state), parts

        (net, opt_state), parts = jax.lax.scan(epoch, (runner.network, runner.opt_state),
                                               jax.random.split(k_perm, config.update_epochs))
        ret_sum, heat_sum, count = (s.sum() for s in stats)
        safe = jnp.maximum(count, 1.0)
        metrics = dict(
            episode_return=jnp.where(count > 0, ret_sum / safe, jnp.nan),
            episode_heat_wh=jnp.where(count > 0, heat_sum / safe, jnp.nan),
            episodes=count,
            policy_loss=parts["policy_loss"].mean(),
            value_loss=parts["value_loss"].mean(),
            entropy=parts["entropy"].mean(),
            learning_rate=schedule(runner.update * config.update_epochs * config.num_minibatches),
        )
        runner = runner.replace(network=net, opt_state=opt_state, key=jax.random.key_data(key), update=runner.update + 1)
        return runner, metrics

    def run_chunk(runner: RunnerState, num_updates_in_chunk: int = config.chunk_updates):
        """``num_updates_in_chunk`` updates; metrics are one scalar per update."""
        return jax.lax.scan(update, runner, None, num_updates_in_chunk)

    def train(key: jax.Array):
        """The whole run, pure: key -> (final runner state, per-update metrics)."""
        return jax.lax.scan(update, init(key), None, num_updates)

    return init, run_chunk, train, network
