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

import numpy as np

from jaxheat.params import HeaterParams, Task, validate_params, validate_task


@dataclass
class _Node:
    untried: list[int]
    children: dict[int, "_Node"] = field(default_factory=dict)
    visits: int = 0
    value_sum: float = 0.0


class UcbMcts:
    """Plain-Python UCB1 MCTS; ``evaluate`` runs episodes and reports like the JAX evaluator."""

    def __init__(self, num_simulations: int = 25_000, c: float = math.sqrt(2.0), seed: int = 0):
        if int(num_simulations) < 1:
            raise ValueError(f"num_simulations must be >= 1, got {num_simulations}")
        self.num_simulations, self.c, self.seed = int(num_simulations), float(c), int(seed)

    @staticmethod
    def _physics(params: HeaterParams) -> tuple[float, ...]:
        p = {k: float(np.asarray(getattr(params, k))) for k in params.__dataclass_fields__}
        k = p["h_w_per_m2_k"] * p["area_m2"] * p["dt_s"] / (p["mass_kg"] * p["cp_j_per_kg_k"])
        q = p["eta"] * p["power_on_w"] * p["dt_s"] / (p["mass_kg"] * p["cp_j_per_kg_k"])
        cost = p["alpha_per_j"] * p["eta"] * p["power_on_w"] * p["dt_s"]
        return k, q, cost, p["ambient_c"], p["beta_per_c"]

    def plan(self, params: HeaterParams, temp_c: float, target_c: float, steps_left: int, rng: random.Random) -> int:
        """Most-visited root action after ``num_simulations`` simulations."""
        k, q, cost, ambient, beta = self._physics(params)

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
                action = max(node.children, key=lambda a: node.children[a].value_sum / node.children[a].visits
                             + self.c * math.sqrt(log_n / node.children[a].visits))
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

    def actions_for(self, params: HeaterParams, t0_c: float, target_c: float, deadline: int) -> list[int]:
        """Closed-loop episode: replan every step on the exact (deterministic) dynamics."""
        k, q, _, ambient, _ = self._physics(params)
        rng = random.Random(self.seed)
        temp, actions = float(t0_c), []
        for t in range(int(deadline)):
            a = self.plan(params, temp, float(target_c), int(deadline) - t, rng)
            actions.append(a)
            temp = temp + q * a - k * (temp - ambient)
        return actions

    def evaluate(self, params: HeaterParams, tasks: Task, trajectory: bool = False, progress=None):
        """Plan every task (Python loop), then score the action sequences with the JAX evaluator."""
        from jaxheat.controllers.base import ActionSequence
        from jaxheat.evaluate import Evaluation, _flatten_batch, evaluate

        validate_params(params)
        validate_task(tasks)
        _, flat, shape, params_batched = _flatten_batch(params, tasks)
        if params_batched:
            raise ValueError("UcbMcts.evaluate takes scalar HeaterParams fields (one tank); sweep params in a Python loop")
        t0, target, deadline = flat.t0_c, flat.target_c, flat.deadline_steps.astype(int)
        horizon = int(deadline.max())
        parts = []
        for i in range(t0.size):
            seq = np.zeros(horizon, np.int32)
            seq[: deadline[i]] = self.actions_for(params, t0[i], target[i], deadline[i])
            task = Task(float(t0[i]), float(target[i]), int(deadline[i]))
            parts.append(evaluate(ActionSequence(actions=seq), params, task, trajectory=trajectory))
            if progress is not None:
                progress(i + 1, t0.size)
        metrics = {k: np.stack([p.metrics[k] for p in parts]).reshape(shape) for k in parts[0].metrics}
        traj = None
        if trajectory:
            traj = {}
            for k in parts[0].trajectory:
                width = max(p.trajectory[k].shape[-1] for p in parts)
                padded = [np.pad(p.trajectory[k], (0, width - p.trajectory[k].shape[-1]), mode="edge" if k == "temp_c" else "constant")
                          for p in parts]
                traj[k] = np.stack(padded).reshape(shape + (width,))
        return Evaluation(metrics=metrics, trajectory=traj)
