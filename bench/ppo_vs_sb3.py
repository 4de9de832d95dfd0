"""Our pure-JAX PPO vs Stable-Baselines3 PPO (default MlpPolicy, CPU) on our Gymnasium adapter.

Both train in this one run; SB3 for --sb3-steps (it runs ~1k steps/s, so the paper's
2.5M steps would take ~40 min), ours for the default config. Prints steps/s, the ratio,
and our wall time to the quality target (held-out regret <= 2% of the optimum's mean
|return| with on_target >= 98%). Needs the `sb3` extra: pip install -e '.[sb3]'.

    python bench/ppo_vs_sb3.py [--sb3-steps 20000]
"""

import argparse
import time

import jax
import numpy as np

import jaxheat
from jaxheat.controllers import Optimal
from jaxheat.evaluation.evaluator import evaluate
from train import PPOConfig
from train.loop import Trainer, evaluate_policy, held_out_tasks


def sb3_rate(steps: int, n_envs: int):
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    torch.set_num_threads(2)
    env = make_vec_env("jaxheat/ImmersionHeater-v0", n_envs=n_envs, seed=0)
    model = PPO("MlpPolicy", env, seed=0, device="cpu", verbose=0)
    start = time.perf_counter()
    model.learn(total_timesteps=steps)
    return steps / (time.perf_counter() - start)


def ours(config: PPOConfig):
    params = jaxheat.HeaterParams()
    tasks = held_out_tasks(1000)
    optimum = float(np.mean(np.abs(evaluate(Optimal(), params, tasks)["episode_return"])))
    trainer = Trainer(config)
    start = time.perf_counter()
    runner = trainer.init()
    runner, _ = trainer.chunk(runner)
    jax.block_until_ready(runner)
    compile_s = time.perf_counter() - start
    start, train_s, reached = time.perf_counter(), 0.0, None
    for chunk in range(1, config.num_chunks):
        t = time.perf_counter()
        runner, _ = trainer.chunk(runner)
        jax.block_until_ready(runner)
        train_s += time.perf_counter() - t
        if reached is None and chunk % config.eval_every_chunks == 0:
            e = evaluate_policy(runner.network, config, params, tasks)
            if e["regret_mean"] <= 0.02 * optimum and e["on_target_rate"] >= 0.98:
                reached = compile_s + time.perf_counter() - start
    steps = (config.num_chunks - 1) * config.chunk_updates * config.batch_size
    final = evaluate_policy(runner.network, config, params, tasks)
    return steps / train_s, compile_s, reached, final, optimum


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--sb3-steps", type=int, default=20_000)
    args = parser.parse_args()
    config = PPOConfig()
    rate, compile_s, reached, final, optimum = ours(config)
    print(
        f"ours: {config.num_chunks * config.chunk_updates * config.batch_size:,} steps, {rate:,.0f} steps/s after "
        f"{compile_s:.1f} s compile+first chunk; 2.5M steps take {2.5e6 / rate:.1f} s"
    )
    print(
        f"ours: final held-out regret {final['regret_mean']:.4f} (target <= {0.02 * optimum:.4f}), "
        f"on_target {final['on_target_rate']:.3f}; quality target reached: "
        f"{'at %.1f s wall' % reached if reached else 'no'} (one seed, timed: a speed run; the same config "
        "over 5 seeds is in bench/ppo_features.py)"
    )
    try:
        sb3_1 = sb3_rate(args.sb3_steps, 1)
        sb3_8 = sb3_rate(args.sb3_steps, 8)
    except ImportError:
        print("SB3 not installed: pip install -e '.[sb3]' for the side-by-side numbers")
        return
    print(f"SB3 PPO, 1 env: {sb3_1:,.0f} steps/s; 8 envs: {sb3_8:,.0f} steps/s ({args.sb3_steps:,} steps each)")
    print(f"ratio ours / SB3 1 env: {rate / sb3_1:,.0f}x; ours / SB3 8 envs: {rate / sb3_8:,.0f}x")
    print(
        f"issue 5 targets: >= 100x SB3's one-env steps/s: {rate / sb3_1:,.0f}x ({'met' if rate >= 100 * sb3_1 else 'not met'}); "
        f"2.5M steps in < 30 s after compile: {2.5e6 / rate:.1f} s ({'met' if 2.5e6 / rate < 30 else 'not met'}); "
        f"quality target in < 60 s wall: {'met' if reached and reached < 60 else 'not met'}"
    )


if __name__ == "__main__":
    main()
