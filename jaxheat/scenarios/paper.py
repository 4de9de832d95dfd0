"""The paper's scenario: the paper's tank, T0 10-30 degC, target 40-80 degC, deadline 30-90 steps."""

from __future__ import annotations

import jax
import numpy as np

from jaxheat.core.params import HeaterParams
from jaxheat.core.tasks import Task, TaskDistribution
from jaxheat.scenarios.base import ReproduceSpec, Scenario

EVAL_SEED = 10_007  # held-out tasks: a key the training never uses
CANONICAL = Task(t0_c=20.0, target_c=60.0, deadline_steps=np.array([30, 45, 60, 75, 90]))


def held_out_tasks(n: int | None = None) -> Task:
    """``n`` (default 1,000) tasks drawn with a key the training never uses."""
    return TaskDistribution().sample(jax.random.key(EVAL_SEED), (1000 if n is None else int(n),))


def evaluation_tasks(n: int, seed: int) -> Task:
    """``n`` tasks of the training distribution, drawn with ``seed`` (what ``jaxheat evaluate`` scores)."""
    return TaskDistribution().sample(jax.random.key(seed), (int(n),))


SCENARIO = Scenario(
    name="paper",
    summary="the paper's tasks: heat the paper's tank from T0 10-30 C to a target of 40-80 C by a deadline of "
    "30-90 steps",
    params=HeaterParams,
    training_tasks=TaskDistribution,
    held_out_tasks=held_out_tasks,
    evaluation_tasks=evaluation_tasks,
    tasks_help="{n} tasks (seed {seed}) drawn from T0 10-30 C, target 40-80 C, D 30-90",
    tank_sets=("paper", "wide"),
    features="physics",
    # PPOConfig's own defaults are the paper's recipe (5M steps, lr 1e-3); with --tanks wide, the
    # any-tank recipe behind the README's numbers (bench/any_tank.py)
    ppo_by_tanks={"wide": dict(features="tank", total_timesteps=15_000_000, learning_rate=3e-3)},
    horizon_steps=90,
    canonical_tasks=lambda: CANONICAL,
    # make demo: 40% of the recipe's PPO and 400 UCB1 simulations (the full ones: make demo-all), so the demo
    # stays under 5 minutes
    reproduce=ReproduceSpec(
        report="paper",
        out_dir="results",
        mcts_simulations=256,
        trains_on="the paper's tasks",
        demo_args=dict(ppo_steps=2_000_000, ucb_simulations=400),
    ),
)
