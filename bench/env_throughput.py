"""Tank-steps per second of every way to run the env, on the same work, in one run.

Work: 90-step episodes (T0 = 20, target 60, D = 90) driven by (a) the bang-bang rule
computed from the state every step, (b) the same precomputed action sequence. Prints
each path's rate and its ratio to the reference loop and to vectorised NumPy.

    python bench/env_throughput.py [--quick]
"""

from __future__ import annotations

import argparse
import platform
import time

import jax
import jax.numpy as jnp
import numpy as np

import jaxheat
from jaxheat.controllers import ActionSequence, BangBang
from jaxheat.evaluate import _run
from jaxheat.gym import HeaterEnv, HeaterVectorEnv
from jaxheat.reference import ReferenceHeaterEnv

STEPS, T0, TARGET, BAND = 90, 20.0, 60.0, 1.0
PARAMS = jaxheat.HeaterParams()
ACTIONS = (np.arange(STEPS) >= STEPS - 17).astype(np.int32)


def bang_bang_np(temp, target, last, t):
    hysteresis = np.where(temp < target, np.where(temp < target - BAND, 1, last), 0)
    return np.where(t == 0, (temp < target).astype(np.int32), hysteresis)


def timed(fn, min_time=0.3):
    fn()  # warm up / compile
    n, start = 0, time.perf_counter()
    while True:
        fn()
        n += 1
        elapsed = time.perf_counter() - start
        if elapsed >= min_time:
            return elapsed / n


def bench_gym_loop(make_env, episodes, rule):
    env = make_env()

    def run():
        for _ in range(episodes):
            obs, _ = env.reset(seed=0)
            last = 0
            for t in range(STEPS):
                a = int(bang_bang_np(obs[0], TARGET, last, t)) if rule else int(ACTIONS[t])
                obs, _, terminated, _, _ = env.step(a)
                last = a
    return episodes * STEPS / timed(run)


def bench_vector_env(n, rule):
    env = HeaterVectorEnv(num_envs=n, t0_c=T0, target_c=TARGET, deadline_steps=STEPS)

    def run():
        obs, _ = env.reset(seed=0)
        last = np.zeros(n, np.int32)
        for t in range(STEPS):
            a = bang_bang_np(obs[:, 0], TARGET, last, t) if rule else np.full(n, ACTIONS[t])
            obs, *_ = env.step(a)
            last = a
    return n * STEPS / timed(run)


def bench_numpy(n, rule):
    k, q = float(PARAMS.loss_factor), float(PARAMS.heat_rise_c)
    cost, beta, ambient = float(PARAMS.step_energy_cost), float(PARAMS.beta_per_c), float(PARAMS.ambient_c)

    def run():
        temp = np.full(n, T0, np.float32)
        target = np.full(n, TARGET, np.float32)
        last = np.zeros(n, np.int32)
        ret = np.zeros(n, np.float32)
        for t in range(STEPS):
            a = bang_bang_np(temp, target, last, t) if rule else np.full(n, ACTIONS[t], np.int32)
            temp = temp + q * a - k * (temp - ambient)
            obs = np.stack([temp, target, np.full(n, ambient, np.float32), np.full(n, STEPS - t - 1, np.float32)], -1)
            ret += -cost * a - (beta * np.abs(target - temp) if t == STEPS - 1 else 0.0)
            last = a
        return obs, ret
    return n * STEPS / timed(run)


def bench_jax(n, rule):
    controller = BangBang() if rule else ActionSequence(actions=jnp.asarray(ACTIONS))
    tasks = jaxheat.Task(jnp.full(n, T0), jnp.full(n, TARGET), jnp.full(n, STEPS, jnp.int32))
    keys = jax.random.key_data(jax.random.split(jax.random.key(0), n))

    def run():
        jax.block_until_ready(_run(controller, PARAMS, tasks, keys, STEPS, False, False))
    return n * STEPS / timed(run)


def bench_bare_scan(n):
    k, q, ambient = PARAMS.loss_factor, PARAMS.heat_rise_c, PARAMS.ambient_c

    @jax.jit
    def run(temp):
        def body(carry, t):
            temp, last = carry
            a = jnp.where(temp < TARGET, jnp.where(temp < TARGET - BAND, 1, last), 0)
            a = jnp.where(t == 0, (temp < TARGET).astype(jnp.int32), a)
            return (temp + q * a - k * (temp - ambient), a), None
        return jax.lax.scan(body, (temp, jnp.zeros(n, jnp.int32)), jnp.arange(STEPS))[0]

    temp = jnp.full(n, T0)
    return n * STEPS / timed(lambda: jax.block_until_ready(run(temp)))


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="smaller N (a smoke run)")
    args = parser.parse_args()
    sizes = (1_000, 16_000) if args.quick else (1_000, 16_000, 128_000)
    print(f"machine: {platform.machine()}, {jax.device_count()} x {jax.devices()[0].platform}, jax {jax.__version__}, "
          f"{__import__('os').cpu_count()} cpus; episodes of {STEPS} steps")
    for rule in (True, False):
        work = "bang-bang rule in the loop" if rule else "precomputed actions"
        ref = bench_gym_loop(lambda: ReferenceHeaterEnv(t0_c=T0, target_c=TARGET, deadline_steps=STEPS), 20, rule)
        vec_np = bench_numpy(16_000, rule)
        results = [("reference env, Python loop", 1, ref),
                   ("Gymnasium adapter, Python loop", 1, bench_gym_loop(lambda: HeaterEnv(t0_c=T0, target_c=TARGET, deadline_steps=STEPS), 3, rule)),
                   ("vector env (jitted), Python loop", 1024, bench_vector_env(1024, rule)),
                   ("vectorised NumPy", 16_000, vec_np)]
        results += [("JAX step, jit+vmap+scan", n, bench_jax(n, rule)) for n in sizes]
        if rule:
            results += [("bare lax.scan, temperature only (ceiling)", 16_000, bench_bare_scan(16_000))]
        print(f"\n## {work}\n")
        print("| path | tanks | tank-steps/s | x reference | x vectorised NumPy |")
        print("|---|---:|---:|---:|---:|")
        for name, n, rate in results:
            print(f"| {name} | {n:,} | {rate:.3g} | {rate / ref:,.0f} | {rate / vec_np:.2f} |")
        if rule:
            best = max(rate for name, n, rate in results if name.startswith("JAX") and n >= 16_000)
            print(f"\nissue 2 targets (full step, N >= 16k, bang-bang in the loop): >= 2e9 tank-steps/s: "
                  f"{best:.3g} ({'met' if best >= 2e9 else 'not met'}); >= 4x vectorised NumPy: {best / vec_np:.1f}x "
                  f"({'met' if best >= 4 * vec_np else 'not met'}); >= 10,000x the reference loop: {best / ref:,.0f}x "
                  f"({'met' if best >= 1e4 * ref else 'not met'})")


if __name__ == "__main__":
    main()
