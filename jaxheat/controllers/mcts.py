"""MCTS planner on mctx over the exact simulator, batched over episodes, replanning every step.

The embedding is the env state (five scalars per node); terminal transitions have
discount 0. Leaf evaluators: ``zero``; ``random`` (mean return of K uniform-random
rollouts to the deadline, the paper's choice); ``rollout`` (return of a controller's
rollout, by default :class:`LatestStart`); ``value`` (a learned critic, e.g. the PPO one).
The prior is uniform.
"""

from __future__ import annotations

import contextlib
import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import mctx
import mctx._src.search as mctx_search
from flax import struct
from mctx._src.tree import Tree

from jaxheat.controllers.base import LatestStart, batched_act
from jaxheat.env import step
from jaxheat.params import batch_axes

POLICIES = ("gumbel", "muzero")


def batched_backward(tree: Tree, leaf_index: jax.Array) -> Tree:
    """mctx's ``backward`` for the whole batch at once, without ``vmap``.

    mctx vmaps a ``while_loop`` that carries the whole tree; with a batched predicate
    JAX then selects between old and new tree *arrays* on every iteration, i.e. copies
    O(batch x num_simulations) per backup step, and search time grows quadratically
    with the budget. Here the loop runs while any episode is still climbing and
    finished episodes write back their current values, so each step touches O(batch).
    """
    rows = jnp.arange(leaf_index.shape[0])
    root = Tree.ROOT_INDEX

    def cond(state):
        return jnp.any(state[-1] != root)

    def body(state):
        tree, leaf_value, child_value, index = state
        active = index != root
        parent = jnp.where(active, tree.parents[rows, index], root)
        action = jnp.where(active, tree.action_from_parent[rows, index], 0)
        count = tree.node_visits[rows, parent]
        old_parent_value = tree.node_values[rows, parent]
        value = tree.children_rewards[rows, parent, action] + tree.children_discounts[rows, parent, action] * leaf_value
        parent_value = jnp.where(active, (old_parent_value * count + value) / (count + 1.0), old_parent_value)
        old_child_value = tree.children_values[rows, parent, action]
        child_visits = tree.children_visits[rows, parent, action]
        tree = tree.replace(
            node_values=tree.node_values.at[rows, parent].set(parent_value),
            node_visits=tree.node_visits.at[rows, parent].set(count + active.astype(count.dtype)),
            children_values=tree.children_values.at[rows, parent, action].set(
                jnp.where(active, child_value, old_child_value)),
            children_visits=tree.children_visits.at[rows, parent, action].set(child_visits + active.astype(child_visits.dtype)),
        )
        # The node we climb to is the parent just updated: its value is parent_value, so
        # the next step needs no read of node_values at the child (which made XLA copy it).
        return tree, jnp.where(active, value, leaf_value), parent_value, jnp.where(active, parent, index)

    leaf_index = jnp.asarray(leaf_index, jnp.int32)
    leaf_value = tree.node_values[rows, leaf_index]
    tree, _, _, _ = jax.lax.while_loop(cond, body, (tree, leaf_value, leaf_value, leaf_index))
    return tree


@contextlib.contextmanager
def _linear_time_backward():
    """Use :func:`batched_backward` inside mctx while tracing a search."""
    original = mctx_search.backward
    mctx_search.backward = batched_backward
    try:
        yield
    finally:
        mctx_search.backward = original
LEAVES = ("zero", "random", "rollout", "value")


@dataclasses.dataclass(frozen=True)
class MctsConfig:
    num_simulations: int = 64
    policy: str = "gumbel"
    leaf: str = "rollout"
    num_rollouts: int = 4  # for leaf="random"
    max_depth: int | None = None
    gumbel_scale: float = 0.0  # 0: deterministic sequential halving

    def __post_init__(self):
        if int(self.num_simulations) < 1:
            raise ValueError(f"MctsConfig.num_simulations must be >= 1, got {self.num_simulations}")
        if self.policy not in POLICIES:
            raise ValueError(f"MctsConfig.policy must be one of {POLICIES}, got {self.policy!r}")
        if self.leaf not in LEAVES:
            raise ValueError(f"MctsConfig.leaf must be one of {LEAVES}, got {self.leaf!r}")
        if int(self.num_rollouts) < 1:
            raise ValueError(f"MctsConfig.num_rollouts must be >= 1, got {self.num_rollouts}")
        if self.max_depth is not None and int(self.max_depth) < 1:
            raise ValueError(f"MctsConfig.max_depth must be >= 1 or None, got {self.max_depth}")


@struct.dataclass
class MctsPlanner:
    """mctx search from every state of the batch at once (``act_batch``)."""

    config: MctsConfig = struct.field(pytree_node=False, default=MctsConfig())
    rollout_controller: Any = LatestStart()
    critic: Any = None  # an object with value(params, state), e.g. PPOPolicy
    horizon: int = struct.field(pytree_node=False, default=90)
    stochastic = True

    @classmethod
    def create(cls, config: MctsConfig = MctsConfig(), rollout_controller=None, value_fn=None):
        if config.leaf == "value" and value_fn is None:
            raise ValueError("MCTS leaf='value' needs a critic: pass value_fn (e.g. a trained PPOPolicy)")
        critic = getattr(value_fn, "__self__", value_fn)
        return cls(config=config, rollout_controller=rollout_controller or LatestStart(), critic=critic)

    def prepare(self, params, num_steps: int):
        return self.replace(horizon=int(num_steps))

    # -- leaf evaluation -------------------------------------------------------------
    def _rollout_return(self, params, states, key, controller):
        """Return of rolling every state out to its deadline (``controller`` None: uniform random).

        Runs only as many steps as the longest remaining episode needs (a while loop), not
        the full horizon: deep in the tree most leaves are a few steps from the deadline.
        """
        batch_step = jax.vmap(step, in_axes=(batch_axes(params), 0, 0))
        n = states.temp_c.shape[0]
        keys = jax.random.split(key, n)
        fold = jax.vmap(jax.random.fold_in, in_axes=(0, None))

        def active(states):
            return states.time_step < states.deadline_steps

        def body(carry):
            states, ret, t = carry
            if controller is None:
                actions = jax.random.bernoulli(jax.random.fold_in(key, t), 0.5, (n,)).astype(jnp.int32)
            else:
                step_keys = fold(keys, t) if getattr(controller, "stochastic", True) else keys
                actions = batched_act(controller, params, states, step_keys)
            states, _, reward, _, _ = batch_step(params, states, actions)
            return states, ret + reward, t + 1

        carry = (states, jnp.zeros(n), jnp.zeros((), jnp.int32))
        _, ret, _ = jax.lax.while_loop(lambda c: jnp.any(active(c[0])) & (c[2] < self.horizon), body, carry)
        return ret

    def leaf_value(self, params, states, key):
        leaf = self.config.leaf
        if leaf == "zero":
            return jnp.zeros(states.temp_c.shape)
        if leaf == "rollout":
            return self._rollout_return(params, states, key, self.rollout_controller)
        if leaf == "value":
            value = jax.vmap(self.critic.value, in_axes=(batch_axes(params), 0))(params, states)
            return jnp.where(states.time_step < states.deadline_steps, value, 0.0)
        k = self.config.num_rollouts
        tiled = jax.tree.map(lambda x: jnp.repeat(x, k, axis=0), states)
        tiled_params = jax.tree.map(lambda x: jnp.repeat(x, k, axis=0) if jnp.ndim(x) else x, params)
        returns = self._rollout_return(tiled_params, tiled, key, None)
        return returns.reshape(-1, k).mean(axis=1)

    # -- search ----------------------------------------------------------------------
    def search(self, params, states, key):
        """The mctx policy output for a batch of states."""
        batch = states.temp_c.shape[0]
        batch_step = jax.vmap(step, in_axes=(batch_axes(params), 0, 0))
        uniform = jnp.zeros((batch, 2))

        def recurrent_fn(params, rng, action, embedding):
            new_states, _, reward, terminated, _ = batch_step(params, embedding, action)
            value = jnp.where(terminated, 0.0, self.leaf_value(params, new_states, rng))
            out = mctx.RecurrentFnOutput(reward=reward, discount=jnp.where(terminated, 0.0, 1.0),
                                         prior_logits=uniform, value=value)
            return out, new_states

        k_root, k_search = jax.random.split(key)
        root = mctx.RootFnOutput(prior_logits=uniform, value=self.leaf_value(params, states, k_root), embedding=states)
        cfg = self.config
        with _linear_time_backward():
            if cfg.policy == "gumbel":
                return mctx.gumbel_muzero_policy(params, k_search, root, recurrent_fn, cfg.num_simulations,
                                                 max_depth=cfg.max_depth, gumbel_scale=cfg.gumbel_scale)
            return mctx.muzero_policy(params, k_search, root, recurrent_fn, cfg.num_simulations,
                                      max_depth=cfg.max_depth, temperature=0.0, dirichlet_fraction=0.0)

    def act_batch(self, params, states, keys):
        actions = self.search(params, states, keys[0]).action.astype(jnp.int32)
        return jnp.where(states.time_step < states.deadline_steps, actions, 0)

    def act(self, params, state, key):
        one = jax.tree.map(lambda x: x[None], state)
        return self.act_batch(params, one, key[None])[0]
