"""PPO in pure JAX (PureJaxRL's shape): ``make_train(config)`` returns a pure ``train(key)``.

``train(key) -> (runner, metrics)`` is the whole run as one jittable function (``vmap``
it over keys for many seeds). Beside it, ``make_trainer(config)`` gives the pieces it is
made of, :class:`TrainerFns` (``init(key)``, ``run_chunk(runner)``, ``network``): the
command line calls ``init`` once and ``run_chunk`` repeatedly (``config.chunk_updates``
updates each) for progress, logs and checkpoints. Both paths run the same update and
give identical parameters. The envs are stepped by :func:`jaxheat.rollout` with the
library's auto-reset and tally wrappers: a new task is drawn wherever an episode ends.
With a tank set that draws a tank per episode (``config.tanks``, e.g. "wide", or
``tanks=``) a new tank is drawn with it, and each env steps with its own params
(``jaxheat.episode.wrappers.episode_params_step``). The scenario (``config.scenario``, from
:mod:`jaxheat.scenarios`) gives the params, the tasks and the tank set; the trainer knows
none by name.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import optax
from flax import struct

from jaxheat import scenarios
from jaxheat.core.params import HeaterParams, load_params
from jaxheat.core.reward import comfort_scaled
from jaxheat.core.tasks import TankDistribution, TaskDistribution
from jaxheat.episode.env import check_specs, init_state, observe
from jaxheat.episode.loop import Step, rollout
from jaxheat.episode.specs import EpisodeSpec, ObservationSpec
from jaxheat.episode.wrappers import (
    AutoResetState,
    EpisodeParamsState,
    auto_reset,
    episode_params_step,
    start_auto_reset,
    tally,
    tally_step,
)
from jaxheat.policy.features import feature_set
from jaxheat.policy.networks import ActorCritic, init_network, make_network, network_observation
from train.config import PPOConfig
from train.losses import gae, ppo_loss
from train.shaping import shaping


@struct.dataclass
class RunnerState:
    """Everything a run needs to continue: saved whole in a checkpoint."""

    network: Any  # flax params of ActorCritic
    opt_state: Any
    env_state: AutoResetState  # of a TallyState (each env's episode and its running totals), inside an
    # EpisodeParamsState (with each env's tank) when tanks are drawn
    key: jax.Array  # raw uint32 key data (serialisable)
    update: jax.Array  # int32 number of updates done


class Transition(NamedTuple):
    obs: jax.Array
    action: jax.Array
    log_prob: jax.Array
    value: jax.Array
    reward: jax.Array
    done: jax.Array


METRIC_NAMES = (
    "episode_return",
    "episode_heat_wh",
    "episodes",
    "policy_loss",
    "value_loss",
    "entropy",
    "learning_rate",
)


class TrainerFns(NamedTuple):
    """The pieces of a run: ``init(key) -> runner``, ``run_chunk(runner) -> (runner, metrics)``."""

    init: Any
    run_chunk: Any
    network: ActorCritic
    episode: EpisodeSpec  # how the envs' episodes run
    observation: ObservationSpec  # what the policy sees (the env's, with the information its features read)
    params: HeaterParams  # what the learner is rewarded on: the comfort weights times config.comfort_scale


def make_train(
    config: PPOConfig,
    params: HeaterParams = HeaterParams(),
    distribution: TaskDistribution = TaskDistribution(),
    tanks: TankDistribution | None = None,
    *,
    episode: EpisodeSpec | None = None,
    observation: ObservationSpec | None = None,
):
    """The whole run as a pure function: ``train(key) -> (final runner state, per-update metrics)``."""
    fns = make_trainer(config, params, distribution, tanks, episode=episode, observation=observation)

    def train(key: jax.Array):
        return fns.run_chunk(fns.init(key), config.num_updates)

    return train


def scenario_params(config: PPOConfig, param_file=None, overrides=None) -> HeaterParams:
    """The params a run trains with: its scenario's (:mod:`jaxheat.scenarios`), then a JSON
    ``param_file``, then ``NAME=VALUE`` overrides."""
    return load_params(param_file, overrides, base=scenarios.make(config.scenario).params())


def scenario_specs(config: PPOConfig) -> tuple[EpisodeSpec, ObservationSpec]:
    """``(episode, observation)`` of the run's scenario: how its episodes run and what its env shows."""
    scenario = scenarios.make(config.scenario)
    return scenario.episode, scenario.observation


def scenario_distribution(config: PPOConfig) -> TaskDistribution:
    """The training tasks of the run's scenario."""
    return scenarios.make(config.scenario).training_tasks()


def training_tanks(config: PPOConfig, params: HeaterParams) -> TankDistribution | None:
    """The tank distribution of a run: ``None`` for the one tank ``params``, else its tank
    set's training distribution (:class:`jaxheat.scenarios.TankSet`)."""
    return scenarios.tank_set(config.tanks).training_distribution(params)


def make_trainer(
    config: PPOConfig,
    params: HeaterParams = HeaterParams(),
    distribution: TaskDistribution = TaskDistribution(),
    tanks: TankDistribution | None = None,
    *,
    episode: EpisodeSpec | None = None,
    observation: ObservationSpec | None = None,
) -> TrainerFns:
    """``init`` and ``run_chunk`` for this config (what ``make_train``'s ``train`` is made of).

    ``params`` is the tank (``config.tanks == "paper"``), or with a tank distribution
    (``tanks``, default the config's preset) the base of the drawn tanks: dt, cp and the
    reward weights. ``episode`` and ``observation``: the env's specs (default: the config's
    scenario's); the policy sees the observation with the information its features read.
    The learner is rewarded with the comfort weights times ``config.comfort_scale``.
    """
    params = comfort_scaled(params, config.comfort_scale)
    default_episode, default_observation = scenario_specs(config)
    episode = default_episode if episode is None else episode
    observation = default_observation if observation is None else observation
    observation = feature_set(config.features).with_information(observation)  # what it shows of the draws
    check_specs(params, episode, observation)
    tanks = tanks if tanks is not None else training_tanks(config, params)
    if tanks is not None:
        tanks.check_base(params)
    network = make_network(config, params, observation, episode)
    num_updates = config.num_updates
    minibatch_size = config.batch_size // config.num_minibatches

    def schedule(count):
        steps_per_update = config.update_epochs * config.num_minibatches
        frac = jnp.maximum(1.0 - (count // steps_per_update) / num_updates, 0.0)
        return config.learning_rate * (frac if config.anneal_lr else 1.0)

    optimizer = optax.chain(optax.clip_by_global_norm(config.max_grad_norm), optax.adam(schedule, eps=1e-5))

    n = config.num_envs

    if tanks is None:

        def reset_envs(key, params):
            state = init_state(distribution.sample(key, (n,)), params, observation=observation)
            return tally(state), observe(params, state, observation)

        env_step = auto_reset(reset_envs, tally_step(episode=episode, observation=observation))
    else:

        def reset_envs(key, params):
            k_task, k_tank = jax.random.split(key)
            tank = tanks.sample(k_tank, (n,), base=params)
            state = init_state(distribution.sample(k_task, (n,)), tank, observation=observation)
            return EpisodeParamsState(tally(state), tank), observe(tank, state, observation)

        env_step = auto_reset(reset_envs, episode_params_step(tally_step(episode=episode, observation=observation)))

    def split_env(state):
        """``(TallyState, params)`` of the envs' episodes."""
        return (state, params) if tanks is None else (state.env_state, state.params)

    continuing = episode.continuing
    shaper = shaping(config.shaping)  # the reward shaping part (train.shaping)
    # "tariff" inputs read a 360-step forecast: computed once per env step and kept in the
    # batch (12 numbers, not the 724-wide observation), instead of again in every epoch.
    precompute = feature_set(config.features).precompute

    def network_obs(state):
        episodes, env_params = split_env(state)
        obs = network_observation(network.features, env_params, observe(env_params, episodes.env_state, observation))
        return network.normalize(obs) if precompute else obs

    def heads(net, x):
        """(logits, value) of what ``network_obs`` gave."""
        return network.apply(net, x, method=ActorCritic.from_inputs) if precompute else network.apply(net, x)

    def init(key: jax.Array) -> RunnerState:
        key = jax.random.wrap_key_data(key) if key.dtype == jnp.uint32 else key
        k_net, k_env, k_run = jax.random.split(key, 3)
        net_params = init_network(network, k_net)
        return RunnerState(
            network=net_params,
            opt_state=optimizer.init(net_params),
            env_state=start_auto_reset(reset_envs, k_env, params)[0],
            key=jax.random.key_data(k_run),
            update=jnp.zeros((), jnp.int32),
        )

    def update(runner: RunnerState, _):
        key = jax.random.wrap_key_data(runner.key)
        key, k_roll, k_perm = jax.random.split(key, 3)

        def policy(state, k):
            obs = network_obs(state.env_state)
            logits, value = heads(runner.network, obs)
            action = jax.random.categorical(k, logits)
            log_prob = jnp.take_along_axis(jax.nn.log_softmax(logits), action[:, None], axis=-1)[:, 0]
            return action, (obs, log_prob, value)

        def record(s: Step):
            obs, log_prob, value = s.extras
            truncated = s.info["truncated"]
            done = s.terminated | truncated
            ended, ended_params = split_env(s.info["final_state"])  # totals of the episodes that ended here
            stats = (
                jnp.sum(jnp.where(done, ended.episode_return, 0.0)),
                jnp.sum(jnp.where(done, ended.heat_wh, 0.0)),
                jnp.sum(done),
            )
            before, before_params = split_env(s.state.env_state)
            reward = shaper.shape(
                s.reward,
                gamma=config.gamma,
                params=before_params,
                state=before.env_state,
                next_state=split_env(s.next_state.env_state)[0].env_state,
                reached=split_env(s.info["final_state"])[0].env_state,
                done=done,
                observation=observation,
            )
            reward = reward * config.reward_scale
            if continuing:  # a day cut at its horizon goes on: bootstrap from its last state's value
                last_value = heads(runner.network, network_obs(s.info["final_state"]))[1]
                reward = reward + jnp.where(truncated, config.gamma * last_value, 0.0)
            transition = Transition(obs, s.action, log_prob, value, reward, done.astype(jnp.float32))
            return transition, stats

        env_state, (traj, stats) = rollout(
            params, runner.env_state, policy, config.num_steps, k_roll, step_fn=env_step, record=record, block_size=None
        )  # auto-reset draws and samples for the whole batch
        runner = runner.replace(env_state=env_state)
        last_value = heads(runner.network, network_obs(env_state.env_state))[1]
        advantages, returns = gae(traj.reward, traj.value, traj.done, last_value, config.gamma, config.gae_lambda)

        def epoch(carry, k):
            net, opt_state = carry
            batch = (traj.obs, traj.action, traj.log_prob, traj.value, advantages, returns)
            batch = jax.tree.map(lambda x: x.reshape((config.batch_size,) + x.shape[2:]), batch)
            perm = jax.random.permutation(k, config.batch_size)
            batch = jax.tree.map(
                lambda x: x[perm].reshape((config.num_minibatches, minibatch_size) + x.shape[1:]), batch
            )

            def minibatch(carry, mb):
                net, opt_state = carry
                obs, action, old_logp, old_value, adv, ret = mb

                def loss_fn(net):
                    logits, value = heads(net, obs)
                    return ppo_loss(
                        logits,
                        value,
                        action,
                        old_logp,
                        old_value,
                        adv,
                        ret,
                        config.clip_eps,
                        config.vf_coef,
                        config.ent_coef,
                    )

                (_, parts), grads = jax.value_and_grad(loss_fn, has_aux=True)(net)
                updates, opt_state = optimizer.update(grads, opt_state, net)
                return (optax.apply_updates(net, updates), opt_state), parts

            (net, opt_state), parts = jax.lax.scan(minibatch, (net, opt_state), batch)
            return (net, opt_state), parts

        (net, opt_state), parts = jax.lax.scan(
            epoch, (runner.network, runner.opt_state), jax.random.split(k_perm, config.update_epochs)
        )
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
        runner = runner.replace(
            network=net, opt_state=opt_state, key=jax.random.key_data(key), update=runner.update + 1
        )
        return runner, metrics

    def run_chunk(runner: RunnerState, num_updates_in_chunk: int = config.chunk_updates):
        """``num_updates_in_chunk`` updates; metrics are one scalar per update."""
        return jax.lax.scan(update, runner, None, num_updates_in_chunk)

    return TrainerFns(init, run_chunk, network, episode, observation, params)
