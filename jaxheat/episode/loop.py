"""The one rollout loop: a batch of episodes stepped under a policy.

    final_state, steps = rollout(params, state, policy, num_steps, key)

At step ``t`` the policy sees the carried state and the step key ``fold_in(key, t)``
(``key`` may be one key, or one per episode, shape ``(N,)``; ``None`` passes ``None``):

    policy(state, key) -> actions [N]   or   (actions [N], extras)

``step_fn(params, state, actions) -> (state, obs, reward, terminated, info)`` moves the
batch on. The default is :func:`jaxheat.step`, which takes a batch of states as it is
(every operation is elementwise) and freezes finished episodes. Wrap it for running
totals (:func:`jaxheat.episode.wrappers.tally_step`) or for new episodes where one ends
(:func:`jaxheat.episode.wrappers.auto_reset`).

``record(step) -> pytree`` picks what to keep of each :class:`Step`; ``steps`` stacks it
along a leading ``num_steps`` axis (``None`` without ``record``). With ``stop(state) ->
bool`` the loop ends as soon as it is true (a ``while_loop``; no records then).

This is the loop behind ``evaluate``, the sweeps, the MCTS rollout leaf and the PPO
trainer. It carries the state only: leaves that never change (target, deadline) are
hoisted out of the loop by JAX, and an observation nobody reads is never built. An
elementwise policy (a rule) is asked for step t's actions at the end of step t - 1 and
its answer carried (:func:`pipelined`): XLA:CPU would otherwise compute it again in the
loop fusion of every array the step writes. The results are the same bit for bit
(``tests/test_loop.py``); the policy is asked once more after the last step, unread.
``unroll`` unrolls the scan, which helps large batches (``bench/env_throughput.py``).

Blocks. With ``block_size = B`` the batch runs as consecutive blocks of B episodes, each
block taking all its steps before the next starts (``lax.map`` over blocks): a block's
state stays in cache over its steps, where the whole batch's state would stream through
memory at every step. The default ``"auto"`` picks :func:`block_size_for` the batch (one
block, i.e. no blocking, for batches under ``4 * BLOCK_EPISODES``) and blocks only where
every state leaf is per episode; ``None`` never blocks. Blocks are padded with copies of
the last episode (dropped from the results), and every episode computes exactly what it
computes unblocked: the results are the same bit for bit (``tests/test_loop.py``). Only
episodes that are independent of each other may be blocked: a policy that reads the
whole batch (a fleet's coordinator) or closes over per-episode arrays needs
``block_size=None``.
"""

from __future__ import annotations

import operator
from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
from jax.extend.core import jaxprs_in_params

from jaxheat.episode.env import step as env_step


class Step(NamedTuple):
    """One transition of the batch, as ``record`` sees it."""

    state: Any  # before the step
    action: jax.Array
    next_state: Any
    reward: jax.Array
    terminated: jax.Array
    info: dict
    extras: Any  # what the policy returned besides the actions (None if nothing)


def step_keys(key, t):
    """The policy's key at step ``t``: ``fold_in(key, t)``, per episode when ``key`` is a batch."""
    if key is None:
        return None
    if jnp.ndim(key) == 0:
        return jax.random.fold_in(key, t)
    return jax.vmap(jax.random.fold_in, in_axes=(0, None))(key, t)


BLOCK_EPISODES = 8192  # episodes per block by default: ~1 MB of state, which stays in a core's L2 cache
VECTOR_EPISODES = 16  # blocks are whole multiples of this (XLA's CPU vector code; see evaluate.BLOCK)


def block_size_for(num_episodes: int) -> int | None:
    """The default block for a batch of ``num_episodes``: ``None`` (one pass) for fewer than
    ``4 * BLOCK_EPISODES``, else the multiple of 16 nearest above ``num_episodes / k`` for
    the ``k`` blocks of about ``BLOCK_EPISODES`` each (so padding is at most 15 per block).
    Measured on 2 cores (``bench/env_throughput.py``): at 1M tanks blocks of 8k-16k ran 1.4-1.9x
    the unblocked scan across runs (1.55x in the last benchmark); at 16k the batch's state
    sits in cache anyway, and blocks only add loop overhead."""
    if num_episodes < 4 * BLOCK_EPISODES:
        return None
    blocks = -(-num_episodes // BLOCK_EPISODES)
    return -(-(-(-num_episodes // blocks)) // VECTOR_EPISODES) * VECTOR_EPISODES


def split_per_episode(params):
    """``(per-episode leaves, rebuild)``: the leaves of ``params`` with ``ndim > 0`` (one per
    episode), and ``rebuild(leaves) -> params`` with the scalar leaves closed over."""
    leaves, tree = jax.tree.flatten(params)
    per_episode = [jnp.ndim(x) > 0 for x in leaves]

    def rebuild(episode_leaves):
        it = iter(episode_leaves)
        return tree.unflatten([next(it) if p else x for x, p in zip(leaves, per_episode)])

    return [x for x, p in zip(leaves, per_episode) if p], rebuild


def map_blocks(fn: Callable, params, batched, block_size: int, *, sum_steps: bool = False):
    """``fn(params_block, batched_block) -> (final, steps)`` over consecutive blocks of
    ``block_size`` episodes, one after another, with the episode axis put back.

    ``batched``: a pytree whose every leaf has the episode axis first (N); ``params``: its
    leaves with ``ndim > 0`` are per episode (blocked too), scalars are shared. The last
    block is padded with copies of the last episode. ``final`` leaves come back as
    ``(N, ...)``, ``steps`` leaves (time-major, ``(S, B, ...)``) as ``(S, N, ...)``; with
    ``sum_steps`` the steps are per-block totals, summed over the blocks in block order (N
    must then be a whole number of blocks: padding would be counted)."""
    leaves = jax.tree.leaves(batched)
    n = int(jnp.shape(leaves[0])[0])
    blocks = -(-n // block_size)
    pad = blocks * block_size - n
    if sum_steps and pad:
        raise ValueError(f"map_blocks: {n} episodes are not a whole number of blocks of {block_size} (needed to sum)")

    def split(x):
        x = jnp.asarray(x) if not isinstance(x, jax.Array) else x
        if pad:
            x = jnp.concatenate([x, jnp.repeat(x[-1:], pad, axis=0)])
        return x.reshape((blocks, block_size) + x.shape[1:])

    episode_leaves, rebuild = split_per_episode(params)

    def run_block(block):
        blocked_params, blocked = block
        return fn(rebuild(blocked_params), blocked)

    mapped = ([split(x) for x in episode_leaves], jax.tree.map(split, batched))
    final, steps = jax.lax.map(run_block, mapped)
    final = jax.tree.map(lambda x: x.reshape((blocks * block_size,) + x.shape[2:])[:n], final)
    if sum_steps:
        return final, jax.tree.map(lambda x: jnp.sum(x, axis=0), steps)
    steps = jax.tree.map(
        lambda x: jnp.moveaxis(x, 0, 1).reshape((x.shape[1], blocks * block_size) + x.shape[3:])[:, :n], steps
    )
    return final, steps


def resolve_block_size(block_size, batched) -> int | None:
    """``block_size`` for a batch: ``"auto"`` is :func:`block_size_for` its episodes (or
    ``None`` where a leaf is not per episode); an integer must be >= 1 and every leaf of
    ``batched`` must then have the episode axis first."""
    leaves = jax.tree.leaves(batched)
    shapes = [jnp.shape(x) for x in leaves]
    n = shapes[0][0] if shapes and shapes[0] else None
    uniform = n is not None and all(len(s) >= 1 and s[0] == n for s in shapes)
    if block_size is None:
        return None
    if isinstance(block_size, str):
        if block_size != "auto":
            raise ValueError(f"rollout: block_size must be 'auto', None or an integer >= 1, got {block_size!r}")
        return block_size_for(n) if uniform else None
    block_size = _count("block_size", block_size, 1)
    if not uniform:
        raise ValueError(
            "rollout: block_size needs a batch of independent episodes, every state leaf (and key) "
            f"with the episode axis first; got leaves of shapes {shapes[:6]}"
        )
    return None if block_size >= n else block_size


# What XLA computes once anyway, or what must run exactly once a step (a callback to the host)
_OPAQUE = ("dot_general", "conv_general_dilated", "while", "scan", "cond", "sort", "custom_call")
_OPAQUE += ("io_callback", "pure_callback", "debug_callback")


def _elementwise(jaxpr) -> bool:
    """True when ``jaxpr`` holds no loop, branch, sort, matrix product or host callback
    (nested jits and custom derivatives are looked into)."""
    for eqn in jaxpr.eqns:
        if eqn.primitive.name in _OPAQUE:
            return False
        for sub in jaxprs_in_params(eqn.params):
            if not _elementwise(sub):
                return False
    return True


def pipelined(policy: Callable, state, key) -> bool:
    """Whether :func:`rollout` carries each step's actions from the step before.

    XLA:CPU gives every array a step writes (the temperature, the relay, the time step, each
    running total) its own loop fusion, and copies cheap producers into each: an elementwise
    policy (a rule) is then computed once per output, a dozen times a step. Computed at the
    end of the step before and carried, the actions are one array read from memory (1.4x at
    16,384 episodes, ``bench/env_throughput.py``), with the same results bit for bit. A policy
    with a loop, a branch, a sort or a matrix product (a search, a network) is computed once
    by XLA anyway, and carrying it would only compile it twice: it runs step by step, as does
    one that calls back to the host (it is then asked exactly once a step)."""
    return _elementwise(jax.make_jaxpr(policy)(state, key).jaxpr)


def _count(name: str, value, low: int) -> int:
    try:
        value = operator.index(value)
    except TypeError:
        raise TypeError(f"rollout: {name} must be an integer >= {low}, got {value!r}") from None
    if value < low:
        raise ValueError(f"rollout: {name} must be an integer >= {low}, got {value}")
    return value


def rollout(
    params,
    state,
    policy: Callable,
    num_steps: int,
    key: jax.Array | None = None,
    *,
    step_fn: Callable = env_step,
    record: Callable[[Step], Any] | None = None,
    stop: Callable[[Any], jax.Array] | None = None,
    unroll: int = 1,
    block_size: int | str | None = "auto",
) -> tuple[Any, Any]:
    """Step the batch ``num_steps`` times; return ``(final_state, steps)``. ``block_size``:
    see the module docstring (blocks of independent episodes, bit for bit the same)."""
    num_steps, unroll = _count("num_steps", num_steps, 0), _count("unroll", unroll, 1)
    if stop is not None and record is not None:
        raise ValueError("rollout: record and stop do not go together (a stopped loop has no fixed length)")
    batched = (state,) if key is None or jnp.ndim(key) == 0 else (state, key)
    block = resolve_block_size(block_size, batched) if stop is None else None
    if block is not None:

        def run_block(params_block, inputs):
            key_block = key if len(inputs) == 1 else inputs[1]
            return rollout(
                params_block,
                inputs[0],
                policy,
                num_steps,
                key_block,
                step_fn=step_fn,
                record=record,
                unroll=unroll,
                block_size=None,
            )

        return map_blocks(run_block, params, batched, block)

    def act(state, t):
        out = policy(state, step_keys(key, t))
        return out if isinstance(out, tuple) else (out, None)

    def advance(state, t, acted):
        actions, extras = acted
        new_state, _, reward, terminated, info = step_fn(params, state, actions)
        return new_state, Step(state, actions, new_state, reward, terminated, info, extras)

    # Pipelined (see ``pipelined``): step t's actions are computed at the end of step t - 1
    # and carried, so every output of the step reads them from memory. The loop then asks the
    # policy once more after its last step, and drops that answer.
    carried = num_steps > 0 and pipelined(policy, state, step_keys(key, 0))
    first = act(state, 0) if carried else None

    def next_step(state, t, acted):
        new_state, transition = advance(state, t, acted if carried else act(state, t))
        return new_state, (act(new_state, t + 1) if carried else None), transition

    if stop is not None:

        def cond(carry):
            state, _, t = carry
            return (t < num_steps) & ~stop(state)

        def body(carry):
            state, acted, t = carry
            state, acted, _ = next_step(state, t, acted)
            return state, acted, t + 1

        state, _, _ = jax.lax.while_loop(cond, body, (state, first, jnp.zeros((), jnp.int32)))
        return state, None

    def scan_body(carry, t):
        state, acted = carry
        state, acted, transition = next_step(state, t, acted)
        return (state, acted), (None if record is None else record(transition))

    (state, _), steps = jax.lax.scan(scan_body, (state, first), jnp.arange(num_steps), unroll=unroll)
    return state, steps
