"""Why PPO's inputs include physics features: the same default config trained on the raw
observation and on the physics inputs (jaxheat.policy.features), 5 seeds of each trained
together (vmapped), scored on the 1,000 held-out tasks (the mean over seeds, its 95% interval
and the worst seed), beside the best policies of the "heat as late as possible" kind, chosen
per task by brute force with the task known in advance.

    python bench/ppo_features.py [--seed 0] [--num-seeds 5]
"""

import argparse
import dataclasses

import numpy as np
from common import train_seeds_timed

import jaxheat
from jaxheat.controllers import Optimal
from jaxheat.controllers.base import LatestStart
from jaxheat.evaluation.evaluator import evaluate
from jaxheat.evaluation.seeds import summarize_seeds
from jaxheat.plants.physics import heat_needed_c
from train import PPOConfig
from train.loop import held_out_tasks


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


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--seed", type=int, default=0, help="the first seed")
    parser.add_argument("--num-seeds", type=int, default=5, help="seeds trained together per input kind")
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
        config = dataclasses.replace(PPOConfig(seed=args.seed, num_seeds=args.num_seeds), features=features)
        policies, wall = train_seeds_timed(config, params)
        results = [evaluate(p, params, tasks, optimum=optimum).summary() for p in policies]
        regret = summarize_seeds([r["regret_mean"] for r in results], higher_is_better=False)
        on_target = summarize_seeds([r["on_target_rate"] for r in results])
        print(
            f"| PPO default config, features={features} (seeds {args.seed}-{args.seed + args.num_seeds - 1}, "
            f"{config.env_steps / 1e6:.1f}M steps each, {wall:.0f} s together) | {regret.text('', 4)} | "
            f"{on_target.text('', 3)} |"
        )
        per_regret = ", ".join(f"{r['regret_mean']:.4f}" for r in results)
        per_on_target = ", ".join(f"{r['on_target_rate']:.3f}" for r in results)
        print(f"| per seed, features={features} | {per_regret} | {per_on_target} |")


if __name__ == "__main__":
    main()
