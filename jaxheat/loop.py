"""The one rollout loop: a batch of episodes stepped under a policy.

    final_state, steps = rollout(params, state, policy, num_steps, key)

At step ``t`` the policy sees the carried state and the step key ``fold_in(key, t)``
(``key`` may be one key, or one per episode, shape ``(N,)``; ``None`` passes ``None``):

    policy(state, key) -> actions [N]   or   (actions [N], extras)

``step_fn(params, state, actions) -> (state, obs, reward, terminated, info)`` moves the
batch on. The default is :func:`jaxheat.step`, which takes a batch of states as it is
(every operation is elementwise) and freezes finished episodes. Wrap it for running
totals (:func:`jaxheat.wrappers.tally_step`) or for new episodes where one ends
(:func:`jaxheat.wrappers.auto_reset`).

``record(step) -> pytree`` picks what to keep of each :class:`Step`; ``steps`` stacks it
along a leading ``num_steps`` axis (``None`` without ``record``). With ``stop(state) ->
bool`` the loop ends as soon as it is true (a ``while_loop``; no records then).

This is the loop behind ``evaluate``, the sweeps, the MCTS rollout leaf and the PPO
trainer. It carries the state only: leaves that never change (target, deadline) are
hoisted out of the loop by JAX, and an observation nobody reads is never built.
``unroll`` unrolls the scan, which helps large batches (``bench/env_throughput.py``).
"""

from __future__ import annotations

import operator
from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp

from jaxheat.env import step as env_step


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


def _count(name: str, value, low: int) -> int:
    try:
        value = operator.index(value)
    except TypeError:
        raise TypeError(f"rollout: {name} must be an integer >= {low}, got {value!r}") from None
    if value < low:
        raise ValueError(f"rollout: {name} must be an integer >= {low}, got {value}")
    return value


def rollout(params, state, policy: Callable, num_steps: int, key: jax.Array | None = None, *,
            step_fn: Callable = env_step, record: Callable[[Step], Any] | None = None,
            stop: Callable[[Any], jax.Array] | None = None, unroll: int = 1) -> tuple[Any, Any]:
    """Step the batch ``num_steps`` times; return ``(final_state, steps)``."""
    num_steps, unroll = _count("num_steps", num_steps, 0), _count("unroll", unroll, 1)
    if stop is not None and record is not None:
        raise ValueError("rollout: record and stop do not go together (a stopped loop has no fixed length)")

    def advance(state, t):
        out = policy(state, step_keys(key, t))
        actions, extras = out if isinstance(out, tuple) else (out, None)
        new_state, _, reward, terminated, info = step_fn(params, state, actions)
        return new_state, Step(state, actions, new_state, reward, terminated, info, extras)

    if stop is not None:
        def cond(carry):
            state, t = carry
            return (t < num_steps) & ~stop(state)

        def body(carry):
            state, t = carry
            return advance(state, t)[0], t + 1

        state, _ = jax.lax.while_loop(cond, body, (state, jnp.zeros((), jnp.int32)))
        return state, None

    def scan_body(state, t):
        new_state, transition = advance(state, t)
        return new_state, (None if record is None else record(transition))

    return jax.lax.scan(scan_body, state, jnp.arange(num_steps), unroll=unroll)
