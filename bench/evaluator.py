"""Evaluator throughput: episodes/s for bang-bang and the exact optimum at 10k and 100k
random tasks, and a 2,500-point T0 x D sweep for the fast controllers.

    python bench/evaluator.py
"""

import time

import jax
import numpy as np

import jaxheat
from jaxheat.controllers import BangBang, LatestStart, Optimal
from jaxheat.evaluation.evaluator import evaluate
from jaxheat.evaluation.sweeps import grid


def timed(fn):
    fn()
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


def main():
    params = jaxheat.HeaterParams()
    print(f"{jax.device_count()} x {jax.devices()[0].platform}, jax {jax.__version__}")
    print("| controller | tasks | seconds | episodes/s |\n|---|---:|---:|---:|")
    for n in (10_000, 100_000):
        tasks = jaxheat.TaskDistribution().sample(jax.random.key(0), (n,))
        for name, c in (("bang-bang", BangBang()), ("optimum", Optimal())):
            s = timed(lambda: evaluate(c, params, tasks, with_optimum=False))
            print(f"| {name} | {n:,} | {s:.3f} | {n / s:.3g} |")
    tasks, params_grid, _ = grid(t0_c="10:30:0.4081632653", deadline_steps=np.linspace(30, 90, 50).round())
    n = tasks.t0_c.size
    for name, c in (("bang-bang", BangBang()), ("latest-start", LatestStart()), ("optimum", Optimal())):
        s = timed(lambda: evaluate(c, params_grid, tasks))
        print(f"| {name}, T0 x D sweep with regret | {n:,} | {s:.3f} | {n / s:.3g} |")


if __name__ == "__main__":
    main()
