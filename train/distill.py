"""Distilling the causal optimum into the policy network: DAgger (Ross, Gordon and Bagnell 2011).

    for i in 0 .. iterations - 1:
        roll the learner out on `episodes` training tasks, whole episodes; at each step it acts
            as the teacher with probability beta_i = beta_decay ** i, else greedily;
        label every state it reached with the teacher's action there;
        fit the actor to the labels: minimise -log pi(label | obs) over `epochs` passes.

The teacher is the causal optimum (:class:`jaxheat.controllers.CausalOptimum`). It knows only
the past draws, as the learner does, and its plan heats at step t iff the tank is below
``heat_below_c[t]`` (:meth:`CausalOptimum.heat_below_c`) whatever happened before: so the label
of any state the learner reaches is a comparison. The thresholds are computed once, for a
pool of training tasks that every seed and iteration draws its episodes from. Where the run's
tank set draws a tank per episode (the home scenario's), each pool task has its own tank, drawn
as training draws them: the teacher plans it on that tank's true constants (as the reports'
causal optimum does), and the learner runs it there, reading the constants it is told (with
the set's identification error).

The result is a run folder as ``jaxheat train`` writes it (the same network, config and
files): ``checkpoint.msgpack`` holds each seed's network after the last iteration, and
``best.msgpack`` each seed's at the iteration with the best mean validation return (on
``validation`` tasks of :func:`train.loop.validation_tasks`) under the teacher's comfort weights,
which the run's config records as its ``comfort_scale`` (its ``hidden``: the spec's). ``metrics.csv`` has one row per seed
and iteration. The critic is not trained: the policy acts on its actor alone, and the
checkpoint says ``distilled``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import shutil
import time
from functools import partial
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import optax

from jaxheat import scenarios
from jaxheat.controllers.causal import CausalOptimum
from jaxheat.controllers.ppo import PPOPolicy
from jaxheat.core.io import atomic_write_text, folder_lock, remove_stale_temp_files, write_table
from jaxheat.core.params import HeaterParams
from jaxheat.core.reward import comfort_scaled
from jaxheat.episode.env import init_state, observe
from jaxheat.episode.env import step as env_step
from jaxheat.episode.loop import rollout
from jaxheat.evaluation.evaluator import evaluate
from jaxheat.policy.features import feature_set
from jaxheat.policy.networks import init_network, make_network, network_observation
from train import checkpoint
from train.config import PPOConfig
from train.loop import validation_tanks, validation_tasks

METRICS = ("iteration", "seed_index", "beta", "loss", "agreement", "teacher_heat_share", "val_return", "wall_s")


@dataclasses.dataclass(frozen=True)
class DistillSpec:
    """How the learner is distilled (module docstring); every field is checked."""

    iterations: int = 12
    episodes: int = 64  # training tasks rolled out per iteration, whole episodes
    pool: int = 256  # training tasks the teacher's thresholds are computed for, once
    epochs: int = 8  # passes over an iteration's labelled states
    minibatch: int = 1024
    learning_rate: float = 1e-3
    beta_decay: float = 0.5  # the teacher acts with probability beta_decay ** iteration
    keep_every: int = 2  # every k-th step's state is a sample
    validation: int = 32  # validation tasks each iteration is scored on (the best iteration is kept)
    hidden: tuple[int, ...] | None = (128, 128)  # the network's layers (None: the config's)

    def __post_init__(self):
        for name, low in (
            ("iterations", 1),
            ("episodes", 1),
            ("pool", 1),
            ("epochs", 1),
            ("minibatch", 1),
            ("keep_every", 1),
            ("validation", 1),
        ):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not low <= value <= 2**20:
                raise ValueError(f"DistillSpec.{name} must be an integer in [{low}, {2**20}], got {value!r}")
        if self.episodes > self.pool:
            raise ValueError(f"DistillSpec.episodes ({self.episodes}) must be at most its pool ({self.pool})")
        if self.hidden is not None:
            object.__setattr__(self, "hidden", tuple(self.hidden))
            if not self.hidden or not all(
                isinstance(h, (int, np.integer)) and not isinstance(h, bool) and 1 <= h <= 65_536 for h in self.hidden
            ):
                raise ValueError(f"DistillSpec.hidden must be layer widths in [1, 65536] or None, got {self.hidden!r}")
        for name, lo, hi, open_lo in (("learning_rate", 0.0, 1.0, True), ("beta_decay", 0.0, 1.0, False)):
            value = getattr(self, name)
            ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
            if not ok or not (lo < value if open_lo else lo <= value) or value > hi:
                bracket = "(" if open_lo else "["
                raise ValueError(f"DistillSpec.{name} must be in {bracket}{lo:g}, {hi:g}], got {value!r}")


def scenario_teacher(scenario: str) -> CausalOptimum:
    """The causal optimum with the scenario's chosen settings (``Scenario.causal``: its draw
    model and comfort weight; the defaults where it chose none)."""
    return CausalOptimum(**dict(scenarios.make(scenario).causal))


def distilled_config(config: PPOConfig, teacher: CausalOptimum, spec: DistillSpec) -> PPOConfig:
    """The run's config: ``config`` with the teacher's ``comfort_scale`` and the spec's ``hidden``."""
    hidden = config.hidden if spec.hidden is None else spec.hidden
    return PPOConfig.from_dict({**config.to_dict(), "comfort_scale": float(teacher.comfort_scale), "hidden": hidden})


def teacher_thresholds(teacher: CausalOptimum, params: HeaterParams, tasks, episode, observation, num_steps: int):
    """``[N, num_steps]`` degC: the teacher heats iff the tank is below it (its ``heat_below_c``);
    ``params``: the one tank, or batched params of each task's own."""
    prepared = teacher.prepare(params, num_steps, episode=episode, observation=observation)
    states = init_state(tasks, params, observation=observation)
    return np.asarray(_heat_below_c(prepared, params, states, int(num_steps)))


@partial(jax.jit, static_argnames="num_steps")
def _heat_below_c(prepared: CausalOptimum, params, states, num_steps: int):
    """One compiled threshold plan per teacher's settings and shapes (a jit of a new closure
    per call would compile again each time)."""
    return prepared.heat_below_c(params, states, num_steps)


def make_iteration(config: PPOConfig, params: HeaterParams, episode, observation, spec: DistillSpec, num_steps: int):
    """``iteration(net, opt_state, tasks, tanks, below_c, beta, key) -> (net, opt_state, metrics)``:
    one DAgger round on a batch of tasks, their tanks (``params`` itself, or batched params of
    one tank per task) and their teacher thresholds, and the optimiser."""
    network = make_network(config, params, observation, episode)
    optimizer = optax.chain(optax.clip_by_global_norm(config.max_grad_norm), optax.adam(spec.learning_rate, eps=1e-5))
    step_fn = partial(env_step, episode=episode, observation=observation)

    def iteration(net, opt_state, tasks, tanks, below_c, beta, key):
        k_roll, k_perm = jax.random.split(key)
        states = init_state(tasks, tanks, observation=observation)

        def policy(state, k):
            x = network_observation(network.features, tanks, observe(tanks, state, observation))
            student = jnp.argmax(network.apply(net, x)[0], axis=-1).astype(jnp.int32)
            t = jnp.clip(state.time_step, 0, num_steps - 1)
            teacher = (state.temp_c < jnp.take_along_axis(below_c, t[:, None], axis=1)[:, 0]).astype(jnp.int32)
            acts_as_teacher = jax.random.uniform(k, student.shape) < beta
            return jnp.where(acts_as_teacher, teacher, student), (x, teacher, student)

        _, (x, label, student) = rollout(
            tanks, states, policy, num_steps, k_roll, step_fn=step_fn, record=lambda s: s.extras, block_size=None
        )
        agreement = jnp.mean(label == student)
        x, label = x[:: spec.keep_every], label[:: spec.keep_every]
        x, label = x.reshape(-1, x.shape[-1]), label.reshape(-1)
        size = min(spec.minibatch, label.shape[0])
        batches = label.shape[0] // size

        def epoch(carry, k):
            order = jax.random.permutation(k, label.shape[0])[: batches * size].reshape(batches, size)

            def minibatch(carry, idx):
                net, opt_state = carry

                def loss_fn(net):
                    logits = network.apply(net, x[idx])[0]
                    return -jnp.mean(jnp.take_along_axis(jax.nn.log_softmax(logits), label[idx, None], axis=1))

                loss, grads = jax.value_and_grad(loss_fn)(net)
                updates, opt_state = optimizer.update(grads, opt_state, net)
                return (optax.apply_updates(net, updates), opt_state), loss

            return jax.lax.scan(minibatch, carry, order)

        (net, opt_state), losses = jax.lax.scan(epoch, (net, opt_state), jax.random.split(k_perm, spec.epochs))
        metrics = dict(loss=losses.mean(), agreement=agreement, teacher_heat_share=label.mean())
        return net, opt_state, metrics

    return network, optimizer, jax.jit(iteration)


def distill_run(
    config: PPOConfig,
    run_dir: str | Path,
    teacher: CausalOptimum | None = None,
    spec: DistillSpec = DistillSpec(),
    params: HeaterParams | None = None,
    progress: bool = True,
) -> dict:
    """Distil ``teacher`` (default: the scenario's, :func:`scenario_teacher`) into ``config``'s
    network for each of its seeds, into the new folder ``run_dir`` (module docstring). The
    run's ``comfort_scale`` is set to the teacher's. Returns each seed's best iteration and
    validation return."""
    if not isinstance(config, PPOConfig):
        raise TypeError(f"distill_run takes a train.PPOConfig, got {type(config).__name__}")
    if not isinstance(spec, DistillSpec):
        raise TypeError(f"distill_run's spec must be a train.distill.DistillSpec, got {type(spec).__name__}")
    scenario = scenarios.make(config.scenario)
    params = scenario.params() if params is None else params
    teacher = scenario_teacher(config.scenario) if teacher is None else teacher
    if not isinstance(teacher, CausalOptimum):
        raise TypeError(
            f"distill_run's teacher must be a jaxheat.controllers.CausalOptimum, got {type(teacher).__name__}"
        )
    config = distilled_config(config, teacher, spec)
    run_dir = Path(run_dir)
    if (run_dir / checkpoint.CHECKPOINT_NAME).exists():
        raise FileExistsError(f"{run_dir} already holds a run; choose another folder")
    new_folder = not run_dir.exists()
    try:
        with folder_lock(run_dir, "run folder"):
            remove_stale_temp_files(run_dir)
            return _distill_locked(config, run_dir, teacher, spec, params, scenario, progress)
    except BaseException:
        if new_folder and run_dir.is_dir() and not (run_dir / checkpoint.CHECKPOINT_NAME).exists():
            shutil.rmtree(run_dir, ignore_errors=True)
        raise


def _distill_locked(config, run_dir, teacher, spec, params, scenario, progress) -> dict:
    episode = scenario.episode
    observation = feature_set(config.features).with_information(scenario.observation)
    learner_params = comfort_scaled(params, config.comfort_scale)
    distribution = scenario.training_tasks()
    key = jax.random.key(config.seed)
    k_pool, k_seeds = jax.random.split(key)
    k_tanks = jax.random.fold_in(k_pool, 1)  # a key of their own, so a one-tank run's tasks are unchanged
    pool = jax.tree.map(np.asarray, distribution.sample(k_pool, (spec.pool,)))
    # the pool's tanks: the one tank, or one per task of the run's tank set (as training draws them)
    pool_tanks = jax.tree.map(np.asarray, scenarios.tank_set(config.tanks).sample(k_tanks, spec.pool, params))
    num_steps = int(np.max(pool.deadline_steps))
    say = print if progress else (lambda *a, **k: None)
    started = time.time()
    say(f"the teacher's thresholds on {spec.pool} training tasks of {num_steps} steps ...", flush=True)
    below_c = teacher_thresholds(teacher, pool_tanks, pool, episode, observation, num_steps)
    say(f"      done ({time.time() - started:.1f} s)", flush=True)
    network, optimizer, iteration = make_iteration(config, params, episode, observation, spec, num_steps)
    val_tasks = validation_tasks(spec.validation, config)
    val_params = validation_tanks(config, learner_params, spec.validation)

    def val_return(net) -> float:
        policy = PPOPolicy.from_config(net, config, learner_params, observation, episode)
        ev = evaluate(
            policy, val_params, val_tasks, with_optimum=False, episode=episode, observation=scenario.observation
        )
        return float(ev.summary()["episode_return_mean"])

    rows, lasts, bests, best_at, best_returns = [], [], [], [], []
    for seed_index, k_seed in enumerate(jax.random.split(k_seeds, config.num_seeds)):
        k_net, k_run = jax.random.split(k_seed)
        net = init_network(network, k_net)
        opt_state = optimizer.init(net)
        best, best_return, best_iteration = net, -np.inf, 0
        for i in range(spec.iterations):
            k_run, k_pick, k_it = jax.random.split(k_run, 3)
            pick = np.asarray(jax.random.choice(k_pick, spec.pool, (spec.episodes,), replace=False))
            tasks, tanks = jax.tree.map(lambda x: x[pick] if np.ndim(x) else x, (pool, pool_tanks))
            beta = spec.beta_decay**i
            net, opt_state, m = iteration(net, opt_state, tasks, tanks, jnp.asarray(below_c[pick]), beta, k_it)
            score = val_return(net)
            if score > best_return:
                best, best_return, best_iteration = net, score, i + 1
            row = dict(
                iteration=i + 1,
                seed_index=seed_index,
                beta=beta,
                **{k: float(v) for k, v in m.items()},
                val_return=score,
                wall_s=round(time.time() - started, 1),
            )
            rows.append(row)
            say(
                f"seed {seed_index} iteration {i + 1}/{spec.iterations}: beta {beta:.3g}, loss {row['loss']:.4f}, "
                f"agreement with the teacher {row['agreement']:.4f}, validation return {score:.3f}",
                flush=True,
            )
        lasts.append(net)
        bests.append(best)
        best_at.append(best_iteration)
        best_returns.append(best_return)
    write_table(run_dir / "metrics.csv", rows, METRICS)
    stack = (
        (lambda nets: nets[0]) if config.num_seeds == 1 else (lambda nets: jax.tree.map(lambda *x: jnp.stack(x), *nets))
    )
    meta = checkpoint.run_meta(
        config,
        params,
        episode,
        observation,
        update=spec.iterations,
        finished=True,
        distilled=dict(spec=dataclasses.asdict(spec), teacher=repr(teacher)),
    )
    atomic_write_text(run_dir / "config.json", json.dumps(config.to_dict(), indent=1))
    checkpoint.save(
        run_dir / checkpoint.BEST_NAME,
        dict(network=stack(bests)),
        dict(meta, best_updates=best_at, best_returns=best_returns),
    )
    checkpoint.save(run_dir / checkpoint.CHECKPOINT_NAME, dict(network=stack(lasts)), meta)
    summary = dict(best_iterations=best_at, best_val_returns=best_returns, wall_s=round(time.time() - started, 1))
    atomic_write_text(run_dir / "final_eval.json", json.dumps(summary, indent=1))
    say(f"distilled {config.num_seeds} seed(s) into {run_dir} ({summary['wall_s']} s); best iterations {best_at}")
    return summary
