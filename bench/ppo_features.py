"""Why PPO's inputs include physics features: the same default config trained on the raw
observation and on the physics inputs (jaxheat.policy.features), scored on the 1,000 held-out
tasks, beside the best policies of the "heat as late as possible" kind, chosen per task
by brute force with the task known in advance.

    python bench/ppo_features.py [--seed 0]
"""

import argparse
import dataclasses
import time

import jax
import numpy as np

import jaxheat
from jaxheat.controllers import Optimal
from jaxheat.controllers.base import LatestStart
from jaxheat.evaluation.evaluator import evaluate
from jaxheat.plants.physics import heat_needed_c
from train import PPOConfig
from train.loop import Trainer, evaluate_policy, held_out_tasks


def best_blocks(params, tasks):
    """Per task, the best return of one contiguous block of full power: ending at the
    deadline ("heat as late as possible"), and anywhere."""
    g, q = 1.0 - float(params.loss_factor), float(params.heat_rise_c)
    c, beta, ambient = float(params.step_energy_cost), float(params.beta_per_c), float(params.ambient_c)
    t0, target, deadline = (np.asarray(x, np.float64) for x in (tasks.t0_c, tasks.target_c, tasks.deadline_steps))
    at_deadline, anywhere = [], []
    for T, tgt, d in zip(t0, target, deadline.astype(int)):
        y = heat_needed_c(T, tgt, ambient, d, float(params.loss_factor))
        n = np.arange(1, d + 1)[:, None]  # block length
        m = np.arange(0, d)[None, :]  # steps between the block's end and the deadline
        heat = q * g**m * (1 - g**n) / (1 - g)
        returns = np.where(n + m <= d, -c * n - beta * np.abs(y - heat), -np.inf)
        none = -beta * abs(y)
        at_deadline.append(max(none, returns[:, 0].max()))
        anywhere.append(max(none, returns.max()))
    return np.array(at_deadline), np.array(anywhere)


def train_one(config, params, tasks):
    trainer = Trainer(config, params)
    start = time.perf_counter()
    runner = trainer.init()
    for _ in range(config.num_chunks):
        runner, _ = trainer.chunk(runner)
    jax.block_until_ready(runner)
    wall = time.perf_counter() - start
    return evaluate_policy(runner.network, config, params, tasks), wall


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    params = jaxheat.HeaterParams()
    tasks = held_out_tasks(1000)
    optimum = evaluate(Optimal(), params, tasks, with_optimum=False)
    opt_return = np.asarray(optimum["episode_return"], np.float64)
    target = 0.02 * np.mean(np.abs(opt_return))
    print(
        f"held-out tasks: 1,000; optimum mean |return| {np.mean(np.abs(opt_return)):.4f}; "
        f"regret target (2%) <= {target:.4f}, on_target >= 0.98"
    )
    print()
    print("| policy | regret | on_target |")
    print("|---|---|---|")
    at_deadline, anywhere = best_blocks(params, tasks)
    print(f"| best block ending at the deadline, per task (oracle) | {np.mean(opt_return - at_deadline):.4f} | - |")
    print(f"| best contiguous block anywhere, per task (oracle) | {np.mean(opt_return - anywhere):.4f} | - |")
    latest = evaluate(LatestStart(), params, tasks).summary()
    print(f"| latest-start heuristic | {latest['regret_mean']:.4f} | {latest['on_target_rate']:.3f} |")
    for features in ("raw", "physics"):
        config = dataclasses.replace(PPOConfig(seed=args.seed), features=features)
        result, wall = train_one(config, params, tasks)
        steps = config.num_updates * config.batch_size
        print(
            f"| PPO default config, features={features} (seed {args.seed}, {steps / 1e6:.1f}M steps, {wall:.0f} s) | "
            f"{result['regret_mean']:.4f} | {result['on_target_rate']:.3f} |"
        )


if __name__ == "__main__":
    main()
