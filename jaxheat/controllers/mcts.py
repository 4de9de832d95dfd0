"""MCTS planner over the exact simulator, batched over episodes, replanning every step.

The search is written here on mctx's public API (``mctx.Tree``, its action-selection
functions and q-transforms, ``Tree.summary``); no mctx internals are touched. It builds
exactly the tree of ``mctx.gumbel_muzero_policy`` / ``mctx.muzero_policy`` (a test checks
this against the installed mctx), with one change: the backup runs for the whole batch at
once (:func:`batched_backward`) instead of mctx's ``vmap`` of a ``while_loop``, which
copies the whole tree on every backup step and makes search time quadratic in the budget.

The embedding is the env state (seven scalars per node; a task's price, carbon and draw
signals are kept once per episode, outside the tree); terminal transitions have
discount 0. Leaf evaluators: ``zero``; ``random`` (mean return of K uniform-random
rollouts to the deadline, the paper's choice); ``rollout`` (return of a controller's
rollout, by default :class:`LatestStart`); ``value`` (a learned critic, e.g. the PPO one).
The prior is uniform.
"""

from __future__ import annotations

import dataclasses
import functools
from functools import partial
from typing import Any

import jax
import jax.numpy as jnp
import mctx
from flax import struct
from mctx import Tree

from jaxheat.controllers.base import ControllerBase, LatestStart, act_one, as_controller, rollout_controller
from jaxheat.core.tasks import batch_axes
from jaxheat.episode.env import PAPER_OBSERVATION, step
from jaxheat.episode.loop import rollout
from jaxheat.episode.specs import DEADLINE, EpisodeSpec
from jaxheat.episode.wrappers import tally, tally_step
from jaxheat.plants.base import plant_for

POLICIES = ("gumbel", "muzero")


def batched_backward(tree: Tree, leaf_index: jax.Array) -> Tree:
    """The backup of mctx's search for the whole batch at once, without ``vmap``.

    mctx vmaps a ``while_loop`` that carries the whole tree; with a batched predicate
    JAX then selects between old and new tree *arrays* on every iteration, i.e. copies
    O(batch x num_simulations) per backup step. Here the loop runs while any episode is
    still climbing and finished episodes write back their current values, so each step
    touches O(batch).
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
                jnp.where(active, child_value, old_child_value)
            ),
            children_visits=tree.children_visits.at[rows, parent, action].set(
                child_visits + active.astype(child_visits.dtype)
            ),
        )
        # The node we climb to is the parent just updated: its value is parent_value, so
        # the next step needs no read of node_values at the child (which made XLA copy it).
        return tree, jnp.where(active, value, leaf_value), parent_value, jnp.where(active, parent, index)

    leaf_index = jnp.asarray(leaf_index, jnp.int32)
    leaf_value = tree.node_values[rows, leaf_index]
    tree, _, _, _ = jax.lax.while_loop(cond, body, (tree, leaf_value, leaf_value, leaf_index))
    return tree


# -- the search, on mctx's public API ----------------------------------------------------


def _set(x, values, *indices):
    return x.at[indices].set(values)


_batch_set = jax.vmap(_set)


def _write_node(tree: Tree, node, prior_logits, value, embedding) -> Tree:
    rows = jnp.arange(node.shape[0])
    return tree.replace(
        children_prior_logits=_batch_set(tree.children_prior_logits, prior_logits, node),
        raw_values=_batch_set(tree.raw_values, value, node),
        node_values=_batch_set(tree.node_values, value, node),
        node_visits=_batch_set(tree.node_visits, tree.node_visits[rows, node] + 1, node),
        embeddings=jax.tree.map(lambda t, s: _batch_set(t, s, node), tree.embeddings, embedding),
    )


def _new_tree(root: mctx.RootFnOutput, num_simulations: int, extra_data) -> Tree:
    batch = root.value.shape[0]
    nodes = (batch, num_simulations + 1)
    edges = nodes + root.prior_logits.shape[-1:]  # one edge per action of the plant (num_actions)
    dtype = root.value.dtype
    tree = Tree(
        node_visits=jnp.zeros(nodes, jnp.int32),
        raw_values=jnp.zeros(nodes, dtype),
        node_values=jnp.zeros(nodes, dtype),
        parents=jnp.full(nodes, Tree.NO_PARENT, jnp.int32),
        action_from_parent=jnp.full(nodes, Tree.NO_PARENT, jnp.int32),
        children_index=jnp.full(edges, Tree.UNVISITED, jnp.int32),
        children_prior_logits=jnp.zeros(edges, root.prior_logits.dtype),
        children_values=jnp.zeros(edges, dtype),
        children_visits=jnp.zeros(edges, jnp.int32),
        children_rewards=jnp.zeros(edges, dtype),
        children_discounts=jnp.zeros(edges, dtype),
        embeddings=jax.tree.map(lambda x: jnp.zeros(nodes + x.shape[1:], x.dtype), root.embedding),
        root_invalid_actions=jnp.zeros_like(root.prior_logits),
        extra_data=extra_data,
    )
    return _write_node(tree, jnp.full([batch], Tree.ROOT_INDEX), root.prior_logits, root.value, root.embedding)


def _simulate(key, tree: Tree, root_select, interior_select, max_depth: int):
    """Walk one episode's tree from the root to an unexpanded edge (or ``max_depth``).

    The root's choice is made once, before the loop: under ``vmap`` a ``cond`` on the depth
    runs both branches at every level, and the gumbel root selection is the costly one."""

    def body(state):
        key, _, _, node, depth, _ = state
        key, select_key = jax.random.split(key)
        action = interior_select(select_key, tree, node, depth)
        child = tree.children_index[node, action]
        depth = depth + 1
        return key, node, action, child, depth, (child != Tree.UNVISITED) & (depth < max_depth)

    root = jnp.int32(Tree.ROOT_INDEX)
    key, select_key = jax.random.split(key)
    action = root_select(select_key, tree, root)
    child = tree.children_index[root, action]
    depth = jnp.ones((), tree.children_prior_logits.dtype)
    start = (key, root, action, child, depth, (child != Tree.UNVISITED) & (depth < max_depth))
    _, node, action, _, _, _ = jax.lax.while_loop(lambda s: s[-1], body, start)
    return node, action


def run_search(
    params,
    key,
    root: mctx.RootFnOutput,
    recurrent_fn,
    num_simulations: int,
    root_select,
    interior_select,
    max_depth: int | None = None,
    extra_data=None,
) -> Tree:
    """mctx's search loop (simulate, expand, back up), with the batched backup."""
    batch = root.value.shape[0]
    rows = jnp.arange(batch)
    max_depth = num_simulations if max_depth is None else max_depth

    simulate = jax.vmap(_simulate, in_axes=(0, 0, None, None, None))

    def body(sim, carry):
        key, tree = carry
        key, simulate_key, expand_key = jax.random.split(key, 3)
        parent, action = simulate(jax.random.split(simulate_key, batch), tree, root_select, interior_select, max_depth)
        child = tree.children_index[rows, parent, action]
        child = jnp.where(child == Tree.UNVISITED, sim + 1, child)
        embedding = jax.tree.map(lambda x: x[rows, parent], tree.embeddings)
        out, embedding = recurrent_fn(params, expand_key, action, embedding)
        tree = _write_node(tree, child, out.prior_logits, out.value, embedding)
        tree = tree.replace(
            children_index=_batch_set(tree.children_index, child, parent, action),
            children_rewards=_batch_set(tree.children_rewards, out.reward, parent, action),
            children_discounts=_batch_set(tree.children_discounts, out.discount, parent, action),
            parents=_batch_set(tree.parents, parent, child),
            action_from_parent=_batch_set(tree.action_from_parent, action, child),
        )
        return key, batched_backward(tree, child)

    _, tree = jax.lax.fori_loop(0, num_simulations, body, (key, _new_tree(root, num_simulations, extra_data)))
    return tree


def gumbel_policy(
    params,
    key,
    root,
    recurrent_fn,
    num_simulations: int,
    max_depth=None,
    gumbel_scale=1.0,
    max_num_considered_actions: int = 16,
) -> mctx.PolicyOutput:
    """``mctx.gumbel_muzero_policy`` (no invalid actions) on :func:`run_search`."""
    qtransform = mctx.qtransform_completed_by_mix_value
    key, gumbel_key = jax.random.split(key)
    gumbel = gumbel_scale * jax.random.gumbel(gumbel_key, root.prior_logits.shape, root.prior_logits.dtype)
    tree = run_search(
        params,
        key,
        root,
        recurrent_fn,
        num_simulations,
        functools.partial(
            mctx.gumbel_muzero_root_action_selection,
            num_simulations=num_simulations,
            max_num_considered_actions=max_num_considered_actions,
            qtransform=qtransform,
        ),
        functools.partial(mctx.gumbel_muzero_interior_action_selection, qtransform=qtransform),
        max_depth,
        extra_data=mctx.GumbelMuZeroExtraData(root_gumbel=gumbel),
    )
    visits = tree.summary().visit_counts
    qvalues = jax.vmap(qtransform, in_axes=[0, None])(tree, Tree.ROOT_INDEX)
    # Sequential halving's final choice: the best gumbel + logits + q among the most visited.
    logits = root.prior_logits - jnp.max(root.prior_logits, axis=-1, keepdims=True)
    penalty = jnp.where(visits == jnp.max(visits, axis=-1, keepdims=True), 0, -jnp.inf)
    score = jnp.maximum(-1e9, gumbel + logits + qvalues) + penalty
    action = jnp.argmax(score, axis=-1).astype(jnp.int32)
    return mctx.PolicyOutput(
        action=action, action_weights=jax.nn.softmax(root.prior_logits + qvalues), search_tree=tree
    )


def muzero_policy(params, key, root, recurrent_fn, num_simulations: int, max_depth=None) -> mctx.PolicyOutput:
    """``mctx.muzero_policy`` with no Dirichlet noise and temperature 0, on :func:`run_search`."""
    key, noise_key, search_key = jax.random.split(key, 3)
    del noise_key  # mctx draws its Dirichlet noise here; with fraction 0 it has no effect
    tiny = jnp.finfo(root.prior_logits.dtype).tiny
    root = root.replace(prior_logits=jnp.log(jnp.maximum(jax.nn.softmax(root.prior_logits), tiny)))
    select = functools.partial(
        mctx.muzero_action_selection, pb_c_base=19652, pb_c_init=1.25, qtransform=mctx.qtransform_by_parent_and_siblings
    )
    tree = run_search(
        params, search_key, root, recurrent_fn, num_simulations, functools.partial(select, depth=0), select, max_depth
    )
    weights = tree.summary().visit_probs
    logits = jnp.log(jnp.maximum(weights, tiny))
    logits = (logits - jnp.max(logits, axis=-1, keepdims=True)) / tiny  # temperature 0
    return mctx.PolicyOutput(action=jax.random.categorical(key, logits), action_weights=weights, search_tree=tree)


LEAVES = ("zero", "random", "rollout", "value")


MAX_SIMULATIONS = 1_000_000  # per decision; the tree alone is ~400 MB per episode there


@dataclasses.dataclass(frozen=True)
class MctsConfig:
    num_simulations: int = 256  # the recommended budget (README: Planning with MCTS)
    policy: str = "gumbel"
    leaf: str = "rollout"
    num_rollouts: int = 4  # for leaf="random"
    max_depth: int | None = None
    gumbel_scale: float = 0.0  # 0: deterministic sequential halving

    def __post_init__(self):
        if int(self.num_simulations) != self.num_simulations or not 1 <= self.num_simulations <= MAX_SIMULATIONS:
            raise ValueError(
                f"MctsConfig.num_simulations must be an integer in [1, {MAX_SIMULATIONS:,}], got {self.num_simulations}"
            )
        if self.policy not in POLICIES:
            raise ValueError(f"MctsConfig.policy must be one of {POLICIES}, got {self.policy!r}")
        if self.leaf not in LEAVES:
            raise ValueError(f"MctsConfig.leaf must be one of {LEAVES}, got {self.leaf!r}")
        if int(self.num_rollouts) < 1:
            raise ValueError(f"MctsConfig.num_rollouts must be >= 1, got {self.num_rollouts}")
        if self.max_depth is not None and int(self.max_depth) < 1:
            raise ValueError(f"MctsConfig.max_depth must be >= 1 or None, got {self.max_depth}")


@struct.dataclass
class MctsPlanner(ControllerBase):
    """mctx search from every state of the batch at once (``act_batch``)."""

    config: MctsConfig = struct.field(pytree_node=False, default=MctsConfig())
    rollout_controller: Any = LatestStart()
    critic: Any = None  # an object with value(params, state), e.g. PPOPolicy
    horizon: int = struct.field(pytree_node=False, default=90)
    episode: EpisodeSpec = struct.field(pytree_node=False, default=DEADLINE)  # prepare's: how the episodes run
    stochastic = True
    per_params_prepare = False  # prepare sets the horizon only; the search takes per-episode params
    blockable = False  # one mctx search per step serves the whole batch

    @classmethod
    def create(cls, config: MctsConfig = MctsConfig(), rollout_controller=None, value_fn=None):
        if config.leaf == "value" and value_fn is None:
            raise ValueError("MCTS leaf='value' needs a critic: pass value_fn (e.g. a trained PPOPolicy)")
        critic = getattr(value_fn, "__self__", value_fn)
        return cls(config=config, rollout_controller=rollout_controller or LatestStart(), critic=critic)

    @property
    def requires(self) -> tuple:
        """The search steps the env itself; only the rollout controller may need more."""
        rollout = self.rollout_controller
        return () if self.config.leaf != "rollout" or rollout is None else as_controller(rollout).requires

    def requirement_note(self, need: str) -> str:
        """Only its rollout leaf needs anything: say which, and what runs on any plant."""
        return (
            f" (for its rollout leaf, {type(self.rollout_controller).__name__}); a 'random' or 'zero' leaf "
            "(jaxheat evaluate --leaf random), or a rollout controller that reads only the sensor such as "
            "Thermostat, runs on any plant"
        )

    def prepare(self, params, num_steps: int, *, episode=DEADLINE, observation=PAPER_OBSERVATION):
        """The horizon, the episode spec its simulations step and its rollout leaf, prepared
        for the env's specs too (a just-in-time leaf reads the observation's draw bins)."""
        rollout = self.rollout_controller
        if rollout is not None:
            rollout = as_controller(rollout).prepare(params, num_steps, episode=episode, observation=observation)
        return self.replace(horizon=int(num_steps), episode=episode, rollout_controller=rollout)

    def memory_bytes(self, num_steps: int, continuing: bool = False) -> tuple[int, int]:
        """(nothing shared, the search tree per episode): about 100 bytes per node (mctx's
        node and child arrays plus the embedded state), counted 4x for XLA's copies."""
        return 0, 400 * (self.config.num_simulations + 1)

    # -- leaf evaluation -------------------------------------------------------------
    def _rollout_return(self, params, states, key, controller):
        """Return of rolling every state out to its deadline (``controller`` None: uniform random).

        Runs only as many steps as the longest remaining episode needs (a while loop), not
        the full horizon: deep in the tree most leaves are a few steps from the deadline.
        """
        n = states.temp_c.shape[0]

        def done(state):
            return ~jnp.any(state.env_state.time_step < state.env_state.deadline_steps)

        if controller is None:
            actions = plant_for(params).num_actions

            def uniform(state, step_key):  # two actions: a fair coin (the paper's stream), else uniform
                if actions == 2:
                    return jax.random.bernoulli(step_key, 0.5, (n,)).astype(jnp.int32)
                return jax.random.randint(step_key, (n,), 0, actions, jnp.int32)

            final, _ = rollout(
                params,
                tally(states),
                uniform,
                self.horizon,
                key,
                step_fn=tally_step(episode=self.episode, count_on_steps=False),
                stop=done,
            )
        else:
            final, _ = rollout_controller(
                controller,
                params,
                states,
                jax.random.split(key, n),
                self.horizon,
                episode=self.episode,
                stop=done,
                count_on_steps=False,
            )
        return final.episode_return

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
    def problem(self, params, states, key):
        """``(root, recurrent_fn, search_key)``: the search problem, as mctx's policies take it."""
        batch = states.temp_c.shape[0]
        batch_step = jax.vmap(partial(step, episode=self.episode), in_axes=(batch_axes(params), 0, 0))
        uniform = jnp.zeros((batch, plant_for(params).num_actions))
        # The signals are the same at every node of an episode's tree: kept once per episode
        # here, not in each node's embedding (H floats per node and signal otherwise).
        price, carbon, draw_l, conditions = states.price, states.carbon, states.draw_l, states.conditions

        def node(full):
            return full.replace(
                price=full.price[:, :1],
                carbon=full.carbon[:, :1],
                draw_l=full.draw_l[:, :1],
                conditions={name: c[:, :1] for name, c in full.conditions.items()},
            )

        def recurrent_fn(params, rng, action, embedding):
            full = embedding.replace(price=price, carbon=carbon, draw_l=draw_l, conditions=conditions)
            new_states, _, reward, terminated, _ = batch_step(params, full, action)
            value = jnp.where(terminated, 0.0, self.leaf_value(params, new_states, rng))
            out = mctx.RecurrentFnOutput(
                reward=reward, discount=jnp.where(terminated, 0.0, 1.0), prior_logits=uniform, value=value
            )
            return out, node(new_states)

        k_root, k_search = jax.random.split(key)
        root = mctx.RootFnOutput(
            prior_logits=uniform, value=self.leaf_value(params, states, k_root), embedding=node(states)
        )
        return root, recurrent_fn, k_search

    def search(self, params, states, key) -> mctx.PolicyOutput:
        """The search's policy output for a batch of states."""
        root, recurrent_fn, k_search = self.problem(params, states, key)
        cfg = self.config
        if cfg.policy == "gumbel":
            return gumbel_policy(
                params,
                k_search,
                root,
                recurrent_fn,
                cfg.num_simulations,
                max_depth=cfg.max_depth,
                gumbel_scale=cfg.gumbel_scale,
            )
        return muzero_policy(params, k_search, root, recurrent_fn, cfg.num_simulations, max_depth=cfg.max_depth)

    def act_batch(self, params, states, keys):
        actions = self.search(params, states, keys[0]).action.astype(jnp.int32)
        return jnp.where(states.time_step < states.deadline_steps, actions, 0)

    def act(self, params, state, key):
        return act_one(self, params, state, key)
