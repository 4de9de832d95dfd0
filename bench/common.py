"""What the scenario benchmarks share: PPO trained the way the reproduction trains it, timed."""

import time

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
