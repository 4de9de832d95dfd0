"""What the scenario benchmarks share: PPO trained the way the reproduction trains it, timed,
and a scenario's report run from the command line."""

import time
from pathlib import Path

import jax

from jaxheat.controllers.ppo import PPOPolicy
from train import PPOConfig
from train.loop import Trainer


def train_timed(config: PPOConfig, params) -> tuple[PPOPolicy, float]:
    """``(greedy policy, training seconds)``: ``config`` run through train.loop.Trainer, chunk by chunk."""
    trainer = Trainer(config, params)
    runner = trainer.init()
    start = time.time()
    for _ in range(config.num_chunks):
        runner, _ = trainer.chunk(runner)
    jax.block_until_ready(runner.network)
    return PPOPolicy.from_config(runner.network, config, params), time.time() - start


def report(scenario: str, runs_dir: str, out: str) -> int:
    """``jaxheat reproduce --scenario SCENARIO`` into ``out`` (its PPO trained in, or reused from,
    ``runs_dir``), then its README printed; the command's exit code."""
    from jaxheat.apps.cli import main

    code = main(["reproduce", "--scenario", scenario, "--runs-dir", runs_dir, "--out", out])
    if code == 0:
        print(Path(out, "README.md").read_text())
    return code
