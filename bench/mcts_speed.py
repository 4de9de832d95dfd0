"""MCTS speed and quality: mctx planner vs the plain-Python UCB1 reference, side by side.

Replanning every step for T0 = 20, target 60, D = 60 (optimum: 17 on-steps), batch of 15.

    python bench/mcts_speed.py [--budgets 16,64,256,1024]
"""

import argparse
import time

import jax
import numpy as np

import jaxheat
from jaxheat.controllers.mcts import MctsConfig, MctsPlanner
from jaxheat.controllers.ucb_mcts import UcbMcts
from jaxheat.evaluate import evaluate


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--budgets", default="16,64,256,1024")
    parser.add_argument("--batch", type=int, default=15)
    parser.add_argument("--leaves", default="zero,rollout,random")
    args = parser.parse_args()
    params = jaxheat.HeaterParams()
    tasks = jaxheat.Task(20.0, 60.0, np.full(args.batch, 60))
    print(f"batch {args.batch}, D = 60 (60 decisions per episode)")
    print("| planner | leaf | simulations | ms per decision (batch) | simulations/s | on-steps | regret |")
    print("|---|---|---:|---:|---:|---:|---:|")
    ucb_sims = 2000
    ucb = UcbMcts(num_simulations=ucb_sims)
    start = time.perf_counter()
    ev = ucb.evaluate(params, jaxheat.Task(20.0, 60.0, 60))
    s = time.perf_counter() - start
    print(f"| UCB1, plain Python | random | {ucb_sims} | {s / 60 * 1000:.1f} (batch 1) | {ucb_sims * 60 / s:.3g} | "
          f"{int(ev['on_steps'])} | {float(ev['regret']):.4f} |")
    for leaf in args.leaves.split(","):
        for sims in (int(b) for b in args.budgets.split(",")):
            planner = MctsPlanner.create(MctsConfig(num_simulations=sims, leaf=leaf))
            evaluate(planner, params, tasks, with_optimum=False)  # compile
            start = time.perf_counter()
            ev = evaluate(planner, params, tasks, jax.random.key(1))
            s = time.perf_counter() - start
            print(f"| mctx gumbel | {leaf} | {sims} | {s / 60 * 1000:.1f} | {sims * 60 * args.batch / s:.3g} | "
                  f"{int(np.median(ev['on_steps']))} | {float(ev['regret'].mean()):.4f} |", flush=True)


if __name__ == "__main__":
    main()
