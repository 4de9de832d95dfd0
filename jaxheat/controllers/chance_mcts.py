"""Chance-node MCTS: mctx's Stochastic MuZero search on the true plant, its draws from the home's past.

The stratified tank and the heat pump have no one-node DP, so the causal optimum
(:class:`jaxheat.controllers.CausalOptimum`) cannot plan on them exactly. This planner
searches the plant itself, with the draws as chance (``mctx.stochastic_muzero_policy``):

* a **decision node** is the env state at step t; its edges are the plant's actions;
* its **afterstate** (the state and the action) is a chance node whose outcomes are the
  draw model's litres for step t, with their probabilities: the causal optimum's
  distributions (:func:`jaxheat.controllers.causal.step_distributions`, a half hour's
  litres at its first step), from the model learnt on the half hours before that day;
* expanding an outcome steps the **true plant** (:func:`jaxheat.episode.env.step`) with that
  draw, so the edge's reward is the env's own;
* a leaf's value comes from the causal optimum's one-node DP on ``leaf_params`` (the
  identified one-node tank; by default the plant's own :class:`HeaterParams` fields,
  :func:`jaxheat.plants.base.one_node_params`), at the sensor's temperature T (what the
  identified tank models: :mod:`jaxheat.plants.identify` fits the sensor's log): a state
  after step t is worth ``V_{t+1}(T)``, an afterstate
  ``Q_a(T) = E_d[-c_t a - comfort(T, d) + V_{t+1}(f(T, a, d))]``
  (:func:`jaxheat.controllers.expected_step.expected_q`). On 8 held-out households for a
  week this did better on the stratified tank than the nodes' mean temperature
  (``docs/plants.md``).

It searches from the measured state at every step (no Dirichlet noise; the most visited
action). It never reads the task's draws ahead: the env state it searches carries no draw
signal (each node's draw is its chance outcome), and the tables come from the model of
the past. So changing the draws after step t changes no action before t
(``tests/test_chance_mcts.py``).
"""

from __future__ import annotations

import dataclasses
from functools import partial

import jax
import jax.numpy as jnp
import mctx
from flax import struct

from jaxheat.controllers import expected_step
from jaxheat.controllers.base import ControllerBase, act_one
from jaxheat.controllers.causal import CausalOptimum
from jaxheat.core.params import HeaterParams, validate_params
from jaxheat.core.tasks import batch_axes
from jaxheat.episode.env import PAPER_OBSERVATION, EnvState, step
from jaxheat.episode.information import HISTORY, Information
from jaxheat.episode.specs import DEADLINE, EpisodeSpec
from jaxheat.plants.base import LumpedState, one_node_params, plant_for

MAX_SIMULATIONS = 4096  # per decision: the mctx tree and its vmapped backup grow with it

NOT_PREPARED = (
    "ChanceMcts searches on tables it makes at the start of each rollout: run it through "
    "jaxheat.evaluation.evaluator (it calls prepare_episodes before the first step)"
)


@dataclasses.dataclass(frozen=True)
class LeafTables:
    """Per episode, from the one-node plan of each day: the values after each step
    ``v_after [N, S, G]`` on the grid ``lo + i * spacing`` (``[N]`` each), the step's on-step
    ``cost [N, S]``, its draw ``outcomes [N, S, K]`` litres and their ``probs [N, S, K]``;
    step ``plan_start [N] + j`` is row j."""

    v_after: jax.Array
    lo: jax.Array
    spacing: jax.Array
    cost: jax.Array
    outcomes: jax.Array
    probs: jax.Array
    plan_start: jax.Array


jax.tree_util.register_dataclass(
    LeafTables, data_fields=[f.name for f in dataclasses.fields(LeafTables)], meta_fields=[]
)


@struct.dataclass
class ChanceMcts(ControllerBase):
    """Stochastic MuZero search on the true plant, with ``num_simulations`` per step (module
    docstring); ``planner`` makes the draw distributions and the one-node leaf values (its
    model, grid, horizon and replanning), on ``leaf_params`` (None: the plant's own fields)."""

    num_simulations: int = struct.field(pytree_node=False, default=32)
    planner: CausalOptimum = CausalOptimum(grid_size=128)
    leaf_params: HeaterParams | None = None
    tables: LeafTables | None = None  # prepare_episodes'
    episode: EpisodeSpec = struct.field(pytree_node=False, default=DEADLINE)  # prepare's
    stochastic = True
    per_params_prepare = False  # the tables are made per episode, on its own tank
    blockable = False  # one mctx search per step serves the whole batch

    def __post_init__(self):
        n = self.num_simulations
        if isinstance(n, bool) or int(n) != n or not 1 <= n <= MAX_SIMULATIONS:
            raise ValueError(f"ChanceMcts.num_simulations must be an integer in [1, {MAX_SIMULATIONS}], got {n!r}")
        if not isinstance(self.planner, CausalOptimum):
            raise ValueError(f"ChanceMcts.planner must be a jaxheat.controllers.CausalOptimum, got {self.planner!r}")
        if self.leaf_params is not None:
            if type(self.leaf_params) is not HeaterParams:
                raise ValueError(
                    "ChanceMcts.leaf_params must be a one-node jaxheat.HeaterParams (e.g. identified from the "
                    f"plant's log), got {type(self.leaf_params).__name__}"
                )
            if not isinstance(self.leaf_params.dt_s, jax.core.Tracer):
                validate_params(self.leaf_params)
                if any(jnp.ndim(leaf) for leaf in jax.tree.leaves(self.leaf_params)):
                    raise ValueError("ChanceMcts.leaf_params must be one tank (scalar fields), not a batch")

    def knows(self, observation) -> Information:
        return HISTORY

    def prepare(self, params, num_steps, *, episode=DEADLINE, observation=PAPER_OBSERVATION) -> "ChanceMcts":
        """Keeps the episode spec and prepares its planner (the half hour's steps)."""
        planner = self.planner.prepare(params, num_steps, episode=episode, observation=observation)
        return self.replace(planner=planner, episode=episode)

    def memory_bytes(self, num_steps: int, continuing: bool = False) -> tuple[int, int]:
        """(the planner's, per episode the tables' float32 and the search tree's ~400 B a node)."""
        shared, _ = self.planner.memory_bytes(num_steps, continuing)
        steps = -(-int(num_steps) // self.planner.replan_steps) * self.planner.replan_steps
        per_step = self.planner.grid_size + 2 * self.planner.model.outcomes + 1
        return shared, 4 * steps * per_step + 400 * (2 * self.num_simulations + 1)

    def prepare_episodes(self, params, states: EnvState, num_steps: int) -> "ChanceMcts":
        """The leaf tables of every episode: the one-node plan of each day, from the sensor's temperature."""
        if self.episode is not self.planner.episode or not self.planner.bin_steps:
            raise ValueError(NOT_PREPARED)
        leaf = self.leaf_params
        if leaf is None:
            leaf = one_node_params(params)
        start = states.replace(plant=LumpedState(temp_c=states.temp_c))

        def keep_day(p, grid, day, temp):
            return temp, (day["v_after"], day["cost"], day["outcomes"], day["probs"])

        grids, (v_after, cost, outcomes, probs) = self.planner.plan_days(leaf, start, num_steps, keep_day)
        flat = lambda x: x.reshape((x.shape[0], -1) + x.shape[3:])  # noqa: E731  [N, days, keep, ...] -> [N, S, ...]
        tables = LeafTables(
            v_after=flat(v_after),
            lo=grids.lo,
            spacing=grids.spacing,
            cost=flat(cost),
            outcomes=flat(outcomes),
            probs=flat(probs),
            plan_start=states.time_step,
        )
        return self.replace(leaf_params=leaf, tables=tables)

    # -- the search ------------------------------------------------------------------
    def _leaf_q(self, states: EnvState, rows_j, params):
        """``(Q_off, Q_on)`` ``[B]`` of the one-node DP at each state's sensor temperature, step ``rows_j``."""
        t, leaf, planner = self.tables, self.leaf_params, self.planner
        pieces = 1 if planner.spread else planner.draw_pieces
        temp = states.temp_c
        rows = jnp.arange(temp.shape[0])

        def one(v, lo, spacing, temp_c, cost, outcomes, probs):
            return expected_step.expected_q(
                leaf,
                lo,
                spacing,
                v,
                temp_c,
                cost,
                outcomes,
                probs,
                self.episode.may_heat(leaf, temp_c),
                jnp,
                planner.comfort_margin_c,
                self.episode.continuing,
                pieces,
            )

        return jax.vmap(one)(
            t.v_after[rows, rows_j],
            t.lo,
            t.spacing,
            temp,
            t.cost[rows, rows_j],
            t.outcomes[rows, rows_j],
            t.probs[rows, rows_j],
        )

    def _row(self, states: EnvState):
        return jnp.clip(states.time_step - self.tables.plan_start, 0, self.tables.cost.shape[1] - 1)

    def search(self, params, states: EnvState, key) -> mctx.PolicyOutput:
        """mctx's Stochastic MuZero search from every state of the batch."""
        if self.tables is None:
            raise ValueError(NOT_PREPARED)
        tables = self.tables
        batch = states.temp_c.shape[0]
        rows = jnp.arange(batch)
        num_actions = plant_for(params).num_actions
        batch_step = jax.vmap(partial(step, episode=self.episode), in_axes=(batch_axes(params), 0, 0))
        price, carbon, conditions = states.price, states.carbon, states.conditions
        tiny = jnp.finfo(jnp.float32).tiny

        def node(full: EnvState) -> EnvState:  # the signals are kept once per episode, the draws not at all
            return full.replace(
                price=full.price[:, :1],
                carbon=full.carbon[:, :1],
                draw_l=jnp.zeros((batch, 1), jnp.float32),
                conditions={name: c[:, :1] for name, c in full.conditions.items()},
            )

        def q_of(state, action):
            q_off, q_on = self._leaf_q(state, self._row(state), params)
            return jnp.where(action == 0, q_off, q_on)

        def decision_fn(params, rng, action, embedding):
            j = self._row(embedding)
            out = mctx.DecisionRecurrentFnOutput(
                chance_logits=jnp.log(jnp.maximum(tables.probs[rows, j], tiny)),
                afterstate_value=q_of(embedding, action),
            )
            return out, (embedding, action)

        def chance_fn(params, rng, outcome, afterstate):
            embedding, action = afterstate
            j = self._row(embedding)
            litres = tables.outcomes[rows, j, jnp.clip(outcome, 0, tables.outcomes.shape[-1] - 1)]
            full = embedding.replace(price=price, carbon=carbon, conditions=conditions, draw_l=litres[:, None])
            new, _, reward, _, _ = batch_step(params, full, action)
            value = jax.vmap(partial(expected_step.interp, xp=jnp))(
                tables.v_after[rows, j], tables.lo, tables.spacing, new.temp_c
            )
            out = mctx.ChanceRecurrentFnOutput(
                action_logits=jnp.zeros((batch, num_actions)),
                value=value,
                reward=reward,
                discount=jnp.ones((batch,)),
            )
            return out, node(new)

        q_off, q_on = self._leaf_q(states, self._row(states), params)
        root = mctx.RootFnOutput(
            prior_logits=jnp.zeros((batch, num_actions)), value=jnp.maximum(q_off, q_on), embedding=node(states)
        )
        return mctx.stochastic_muzero_policy(
            params,
            key,
            root,
            decision_fn,
            chance_fn,
            self.num_simulations,
            dirichlet_fraction=0.0,
            temperature=0.0,
        )

    def act_batch(self, params, states: EnvState, keys) -> jax.Array:
        actions = self.search(params, states, keys[0]).action.astype(jnp.int32)
        return jnp.where(states.time_step < states.deadline_steps, actions, 0)

    def act(self, params, state, key):
        return act_one(self, params, state, key)
