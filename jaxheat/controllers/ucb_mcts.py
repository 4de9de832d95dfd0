"""The paper's planner, faithfully, in plain Python: vanilla UCB1 MCTS.

UCB1 selection with c = sqrt(2), expansion of one untried action, a uniform-random
rollout to the deadline, backup of the simulation's return, and the most-visited root
action; replanned every step (25,000 simulations per decision in the paper). It is the
reference for the paper's MCTS column and a speed anchor for the mctx planner.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from jaxheat.controllers.base import ControllerBase, act_one
from jaxheat.core.params import HeaterParams
from jaxheat.episode.env import observe
from jaxheat.episode.specs import DEADLINE


@dataclass
class _Node:
    untried: list[int]
    children: dict[int, "_Node"] = field(default_factory=dict)
    visits: int = 0
    value_sum: float = 0.0


@struct.dataclass
class UcbMcts(ControllerBase):
    """Plain-Python UCB1 MCTS as a controller: ``evaluate`` runs it like any other.

    Each step, the whole batch is handed to the host (``jax.pure_callback``) and every
    unfinished episode is planned in Python. Its random numbers come from the episode's
    step key (and ``seed``), so results are reproducible and independent of the batch.
    """

    num_simulations: int = struct.field(pytree_node=False, default=25_000)
    c: float = struct.field(pytree_node=False, default=math.sqrt(2.0))
    seed: int = struct.field(pytree_node=False, default=0)
    stochastic = True
    blockable = False  # its host-side search sees whole steps of the batch
    requires = ("closed_form",)  # its Python model is the lumped tank's

    def __post_init__(self):
        if int(self.num_simulations) != self.num_simulations or not 1 <= self.num_simulations <= 10_000_000:
            raise ValueError(
                f"UcbMcts.num_simulations must be an integer in [1, 10,000,000], got {self.num_simulations}"
            )

    def prepare(self, params: HeaterParams, num_steps: int, *, episode=DEADLINE, observation=None) -> "UcbMcts":
        if episode.continuing:
            raise ValueError(
                "UcbMcts plans the paper's deadline tasks (its Python model has no continuing day's cut-out or "
                "comfort terms): run the mctx planner (controllers.mcts.MctsPlanner) on continuing days"
            )
        return self

    @staticmethod
    def physics(params: HeaterParams) -> tuple:
        """(loss factor, heat rise, energy cost per on-step, ambient, beta) of the tank."""
        return (
            params.loss_factor,
            params.heat_rise_c,
            params.w_energy * params.step_energy_cost,
            params.ambient_c,
            params.beta_per_c,
        )

    def plan(self, physics: tuple, temp_c: float, target_c: float, steps_left: int, rng: random.Random) -> int:
        """Most-visited root action after ``num_simulations`` simulations."""
        k, q, cost, ambient, beta = physics

        def transition(temp, action, steps):
            temp = temp + q * action - k * (temp - ambient)
            reward = -cost * action - (beta * abs(target_c - temp) if steps == 1 else 0.0)
            return temp, reward

        root = _Node(untried=[0, 1])
        rng.shuffle(root.untried)
        for _ in range(self.num_simulations):
            node, path, temp, steps, ret = root, [root], temp_c, steps_left, 0.0
            while not node.untried and node.children and steps > 0:  # selection
                log_n = math.log(node.visits)
                action = max(
                    node.children,
                    key=lambda a: (
                        node.children[a].value_sum / node.children[a].visits
                        + self.c * math.sqrt(log_n / node.children[a].visits)
                    ),
                )
                temp, r = transition(temp, action, steps)
                ret, steps, node = ret + r, steps - 1, node.children[action]
                path.append(node)
            if steps > 0 and node.untried:  # expansion
                action = node.untried.pop()
                temp, r = transition(temp, action, steps)
                ret, steps = ret + r, steps - 1
                child = _Node(untried=[0, 1] if steps > 0 else [])
                rng.shuffle(child.untried)
                node.children[action] = child
                path.append(child)
            while steps > 0:  # random rollout to the deadline
                temp, r = transition(temp, rng.randint(0, 1), steps)
                ret, steps = ret + r, steps - 1
            for n in path:  # backup
                n.visits += 1
                n.value_sum += ret
        return max(root.children, key=lambda a: root.children[a].visits)

    def plan_batch(self, physics: np.ndarray, obs: np.ndarray, key_data: np.ndarray) -> np.ndarray:
        """Host side: one plan per observation ``[T, target, Ta, steps_left]`` (0 where finished)."""
        physics = tuple(float(x) for x in physics)
        actions = np.zeros(obs.shape[0], np.int32)
        for i, (temp, target, _, steps_left) in enumerate(np.asarray(obs, np.float64)):
            if steps_left >= 1:
                rng = random.Random(int.from_bytes(np.asarray(key_data[i], np.uint32).tobytes(), "little") ^ self.seed)
                actions[i] = self.plan(physics, float(temp), float(target), int(steps_left), rng)
        return actions

    def act_batch(self, params, states, keys):
        """Plans every episode of the batch in plain Python (``jax.pure_callback``), one key each."""
        physics = jnp.stack([jnp.asarray(x, jnp.float32) for x in self.physics(params)])
        obs = observe(params, states)
        return jax.pure_callback(
            self.plan_batch,
            jax.ShapeDtypeStruct(states.temp_c.shape, jnp.int32),
            physics,
            obs,
            jax.random.key_data(keys),
        )

    def act(self, params, state, key):
        return act_one(self, params, state, key)
