"""Tank-steps per second of every way to run the env, on the same work, in one run.

Work: 90-step episodes (T0 = 20, target 60, D = 90), the bang-bang rule with its 1 degC
band computed every step. Every path does the whole step: the on-mask, the temperature,
the time step and termination, the reward with its terminal penalty, the relay state,
and the return. The quick-start pattern (copied below verbatim, as docs/paper.md shows it) and
``jaxheat.rollout`` run beside vectorised NumPy doing the same work, which also builds
the 4-wide observation and the info values every step. In JAX an observation is built
where it is read (XLA skips the fields nobody reads); that is the point of the pattern.

    python bench/env_throughput.py [--quick]
"""

from __future__ import annotations

import argparse
import os
import platform
import re
import time

import jax
import jax.numpy as jnp
import numpy as np

import jaxheat
from jaxheat.apps.gym import HeaterEnv, HeaterVectorEnv
from jaxheat.episode.reference import ReferenceHeaterEnv
from jaxheat.episode.wrappers import tally, tally_step

STEPS, T0, TARGET, BAND = 90, 20.0, 60.0, 1.0
PARAMS = jaxheat.HeaterParams()


def timed(fn, min_time=0.5):
    fn()  # warm up / compile
    n, start = 0, time.perf_counter()
    while True:
        fn()
        n += 1
        elapsed = time.perf_counter() - start
        if elapsed >= min_time:
            return elapsed / n


def bang_bang_np(temp, target, last, t):
    hysteresis = np.where(temp < target, np.where(temp < target - BAND, 1, last), 0)
    return np.where(t == 0, (temp < target).astype(np.int32), hysteresis)


def readme_pattern(n: int):
    """The README's quick-start loop, verbatim but for the batch size."""
    params = jaxheat.HeaterParams()
    keys = jax.random.split(jax.random.key(1), n)
    states, obs = jax.vmap(lambda k: jaxheat.reset(k, params, jaxheat.Task(20.0, 60.0, 90)))(keys)

    def body(carry, _):
        states, ret = carry
        obs = jaxheat.observe(params, states)  # [T, target, Ta, D - t], built where it is read
        temp, target = obs[:, 0], obs[:, 1]
        on = jnp.where(temp < target - 1.0, 1, jnp.where(temp < target, states.last_action, 0))  # bang-bang
        states, obs, reward, terminated, info = jaxheat.step(params, states, on)
        return (states, ret + reward), None

    run = jax.jit(lambda s: jax.lax.scan(body, (s, jnp.zeros(n)), None, length=90)[0])
    return lambda: jax.block_until_ready(run(states))


def totals_loop(n: int):
    """The README's loop with every running total ``jaxheat.rollout`` keeps: ``tally_step``
    in a hand-written ``lax.scan``, the bang-bang rule computed from the carried state (the
    loop ``rollout`` was before it carried each step's actions)."""
    states = jaxheat.init_state(jaxheat.Task(jnp.full(n, T0), TARGET, STEPS))
    step = tally_step()

    def body(state, _):
        s = state.env_state
        on = jnp.where(s.temp_c < s.target_c - BAND, 1, jnp.where(s.temp_c < s.target_c, s.last_action, 0))
        return step(PARAMS, state, on)[0], None

    run = jax.jit(lambda s: jax.lax.scan(body, tally(s), None, length=STEPS)[0])
    return lambda: jax.block_until_ready(run(states)), run, states


def loop_fusions(run, *args) -> tuple[int, int]:
    """``(fusions, operations)`` XLA compiled into the body of ``run``'s loop: the ``fusion`` ops
    in the while body of ``jit(...).lower(...).compile().as_text()`` (one per array the body
    writes) and the operations inside them (what each fusion recomputes counts every time)."""
    text = run.lower(*args).compile().as_text()
    computations, current = {}, None
    for line in text.splitlines():
        head = re.match(r"^(?:ENTRY )?%?([\w.\-]+) .*\{$", line)
        if head:
            current = computations.setdefault(head.group(1), [])
        elif current is not None and line.strip() and line.strip() != "}":
            current.append(line)
    fusions = operations = 0
    for body in set(re.findall(r"body=%?([\w.\-]+)", text)):
        for line in computations.get(body, []):
            called = re.search(r"= \S+ fusion\(.*calls=%?([\w.\-]+)", line)
            if called:
                fusions += 1
                operations += sum(" parameter(" not in op for op in computations.get(called.group(1), []))
    return fusions, operations


def rollout_path(n: int, unroll: int = 1, block_size="auto"):
    """``jaxheat.rollout`` with running totals (the loop ``evaluate`` runs); ``block_size``
    "auto" (the default: blocks that stay in cache at large N), None (one pass over the
    whole batch at every step: the plain scan) or a number of episodes."""
    states = jaxheat.init_state(jaxheat.Task(jnp.full(n, T0), TARGET, STEPS))

    def bang_bang(state, key):
        s = state.env_state
        return jnp.where(s.temp_c < s.target_c - BAND, 1, jnp.where(s.temp_c < s.target_c, s.last_action, 0))

    run = jax.jit(
        lambda s: jaxheat.rollout(
            PARAMS, tally(s), bang_bang, STEPS, step_fn=tally_step(), unroll=unroll, block_size=block_size
        )[0]
    )
    return lambda: jax.block_until_ready(run(states)), run, states


def numpy_path(n: int):
    k, q = float(PARAMS.loss_factor), float(PARAMS.heat_rise_c)
    cost, beta, ambient = float(PARAMS.step_energy_cost), float(PARAMS.beta_per_c), float(PARAMS.ambient_c)
    heat_wh, elec_wh = float(PARAMS.step_heat_wh), float(PARAMS.step_elec_wh)

    def run():
        temp = np.full(n, T0, np.float32)
        target = np.full(n, TARGET, np.float32)
        deadline = np.full(n, STEPS, np.int32)
        t = np.zeros(n, np.int32)
        last = np.zeros(n, np.int32)
        ret = np.zeros(n, np.float32)
        for _ in range(STEPS):
            action = np.where(temp < target - BAND, 1, np.where(temp < target, last, 0))
            active = t < deadline
            on = ((action != 0) & active).astype(np.float32)
            temp = np.where(active, temp + q * on - k * (temp - ambient), temp).astype(np.float32)
            t = t + active
            terminal = active & (t >= deadline)
            reward = -cost * on - np.where(terminal, beta * np.abs(target - temp), 0.0)
            last = np.where(active, action, last)
            obs = np.stack([temp, target, np.full(n, ambient, np.float32), (deadline - t).astype(np.float32)], -1)
            info = {"heat_wh": on * heat_wh, "elec_wh": on * elec_wh}
            ret += reward.astype(np.float32)
        return obs, info, ret

    return run


def bare_scan(n: int):
    k, q, ambient = PARAMS.loss_factor, PARAMS.heat_rise_c, PARAMS.ambient_c

    @jax.jit
    def run(temp):
        def body(carry, _):
            temp, last = carry
            a = jnp.where(temp < TARGET - BAND, 1, jnp.where(temp < TARGET, last, 0))
            return (temp + q * a - k * (temp - ambient), a), None

        return jax.lax.scan(body, (temp, jnp.zeros(n, jnp.int32)), None, length=STEPS)[0]

    temp = jnp.full(n, T0)
    return lambda: jax.block_until_ready(run(temp))


def python_loop(make_env, episodes):
    env = make_env()

    def run():
        for _ in range(episodes):
            obs, _ = env.reset(seed=0)
            last = 0
            for t in range(STEPS):
                a = int(bang_bang_np(obs[0], TARGET, last, t))
                obs, *_ = env.step(a)
                last = a

    return run


def vector_env_loop(n):
    env = HeaterVectorEnv(num_envs=n, t0_c=T0, target_c=TARGET, deadline_steps=STEPS)

    def run():
        obs, _ = env.reset(seed=0)
        last = np.zeros(n, np.int32)
        for t in range(STEPS):
            a = bang_bang_np(obs[:, 0], TARGET, last, t)
            obs, *_ = env.step(a)
            last = a

    return run


def rate(n, fn):
    return n * STEPS / timed(fn)


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="only N = 16k (a smoke run)")
    args = parser.parse_args()
    sizes = (16_384,) if args.quick else (16_384, 1_048_576)
    print(
        f"machine: {platform.machine()}, {jax.device_count()} x {jax.devices()[0].platform}, jax {jax.__version__}, "
        f"{os.cpu_count()} cpus; episodes of {STEPS} steps, bang-bang rule in the loop"
    )
    ref = rate(1, python_loop(lambda: ReferenceHeaterEnv(t0_c=T0, target_c=TARGET, deadline_steps=STEPS), 20))
    print("\n| path | tanks | tank-steps/s | x reference loop | x vectorised NumPy (same N) |")
    print("|---|---:|---:|---:|---:|")
    print(f"| reference env, Python loop | 1 | {ref:.3g} | 1 | |")
    print(
        f"| Gymnasium adapter, Python loop | 1 | {rate(1, python_loop(lambda: HeaterEnv(t0_c=T0, target_c=TARGET, deadline_steps=STEPS), 3)):.3g} | | |"
    )
    print(f"| vector env (jitted), Python loop | 1,024 | {rate(1024, vector_env_loop(1024)):.3g} | | |")
    found = {}
    for n in sizes:
        vec_np = rate(n, numpy_path(n))
        rows = [
            ("vectorised NumPy, same work", vec_np),
            ("README pattern (jaxheat.step in lax.scan)", rate(n, readme_pattern(n))),
        ]
        rows += [("the same loop with rollout's totals (tally_step in lax.scan)", rate(n, totals_loop(n)[0]))]
        rows += [(f"jaxheat.rollout, unroll {u}", rate(n, rollout_path(n, u)[0])) for u in (1, 4)]
        rows += [
            ("jaxheat.rollout, block_size=None (plain scan)", rate(n, rollout_path(n, 1, None)[0])),
            ("jaxheat.rollout, blocks of 4,096", rate(n, rollout_path(n, 1, 4096)[0])),
        ]
        rows += [("bare lax.scan, temperature only (ceiling)", rate(n, bare_scan(n)))]
        for name, r in rows:
            print(f"| {name} | {n:,} | {r:.3g} | {r / ref:,.0f} | {r / vec_np:.2f} |", flush=True)
            found[name, n] = (r, r / vec_np)
    n = 16_384
    _, hand, states = totals_loop(n)
    _, default, _ = rollout_path(n, 1, None)
    (hand_fusions, hand_ops), (fusions, ops) = loop_fusions(hand, states), loop_fusions(default, states)
    print(
        f"\nper step at N = {n:,}, in the loop body XLA compiled: the hand-written loop with rollout's totals "
        f"{hand_fusions} fusions of {hand_ops} operations in all, jaxheat.rollout {fusions} fusions of {ops} "
        "operations (one fusion per array the step writes; the rollout carries its actions from the step "
        "before, so the rule is computed once a step, not again in every fusion)"
    )
    print("\nissue 10 targets:")
    for n, want in ((16_384, 4), (1_048_576, 2)):
        if ("README pattern (jaxheat.step in lax.scan)", n) in found:
            r, x = found["README pattern (jaxheat.step in lax.scan)", n]
            print(
                f"- README pattern >= {want}x vectorised NumPy at N = {n:,}: {x:.1f}x ({'met' if x >= want else 'not met'})"
            )
    print("\nissue 24 and 40 targets (the default blocked rollout against the plain scan, block_size=None):")
    for n, want in ((16_384, 1.2), (1_048_576, 2.0)):
        if ("jaxheat.rollout, unroll 1", n) in found:
            blocked, plain = (
                found["jaxheat.rollout, unroll 1", n][0],
                found["jaxheat.rollout, block_size=None (plain scan)", n][0],
            )
            bare = found["bare lax.scan, temperature only (ceiling)", n][0]
            print(
                f"- default rollout >= {want}x the plain scan at N = {n:,}: {blocked / plain:.2f}x "
                f"({'met' if blocked / plain >= want else 'not met'}); blocks of 4,096: "
                f"{found['jaxheat.rollout, blocks of 4,096', n][0] / plain:.2f}x; the bare scan is "
                f"{bare / blocked:.1f}x the default"
            )
    print("\nissue 40 targets (the default rollout, unroll 1; against bc56f37: bench/versus_commit.py --case rollout):")
    default, readme, hand = (
        found[name, 16_384][0]
        for name in (
            "jaxheat.rollout, unroll 1",
            "README pattern (jaxheat.step in lax.scan)",
            "the same loop with rollout's totals (tally_step in lax.scan)",
        )
    )
    for what, other in (
        ("the README pattern (its return only)", readme),
        ("the same loop with rollout's totals", hand),
    ):
        x = default / other
        print(f"- default rollout >= 1.2x {what} at N = 16,384: {x:.2f}x ({'met' if x >= 1.2 else 'not met'})")
    best = max(found[f"jaxheat.rollout, unroll {u}", 16_384][0] for u in (1, 4))
    print(
        f"- rollout >= 2e9 tank-steps/s at N = 16,384: {best:.3g} ({'met' if best >= 2e9 else 'not met'}); "
        f"ceiling on this machine {found['bare lax.scan, temperature only (ceiling)', 16_384][0]:.3g}"
    )


if __name__ == "__main__":
    main()
