"""What the scenario benchmarks share: PPO trained the way the reproduction trains it, timed,
and a scenario's report run from the command line."""

import time
from pathlib import Path

import jax

from jaxheat.controllers.ppo import PPOPolicy
from train import PPOConfig
from train.loop import Trainer


def train_seeds_timed(config: PPOConfig, params) -> tuple[list[PPOPolicy], float]:
    """``(each seed's greedy policy, training seconds)``: ``config`` run through
    train.loop.Trainer, chunk by chunk, its ``num_seeds`` seeds together (vmapped); the last networks."""
    trainer = Trainer(config, params)
    runner = trainer.init()
    start = time.time()
    for _ in range(config.num_chunks):
        runner, _ = trainer.chunk(runner)
    jax.block_until_ready(runner.network)
    seconds = time.time() - start
    return [PPOPolicy.from_config(net, config, params) for net in trainer.networks(runner)], seconds


def train_timed(config: PPOConfig, params) -> tuple[PPOPolicy, float]:
    """``(greedy policy, training seconds)`` of a one-seed ``config`` (:func:`train_seeds_timed`)."""
    if config.num_seeds != 1:
        raise ValueError(f"train_timed trains one seed, got num_seeds={config.num_seeds}; use train_seeds_timed")
    policies, seconds = train_seeds_timed(config, params)
    return policies[0], seconds


def report(scenario: str, runs_dir: str, out: str) -> int:
    """``jaxheat reproduce --scenario SCENARIO`` into ``out`` (its PPO trained in, or reused from,
    ``runs_dir``), then its README printed; the command's exit code."""
    from jaxheat.apps.cli import main

    code = main(["reproduce", "--scenario", scenario, "--runs-dir", runs_dir, "--out", out])
    if code == 0:
        print(Path(out, "README.md").read_text())
    return code


def peak_rss_of_command(argv: list[str]) -> tuple[float, float]:
    """``(peak RSS in bytes, seconds)`` of ``jaxheat ARGV`` in a fresh process, JAX included, as a
    user runs it. The peak is the process's own VmHWM (Linux): ``ru_maxrss`` would carry the
    parent's over fork and exec."""
    import subprocess
    import sys

    code = (
        "import sys; from jaxheat.apps.cli import main; "
        f"code = main({list(argv)!r}); "
        "hwm = [l for l in open('/proc/self/status') if l.startswith('VmHWM')][0]; "
        "print('peak', hwm.split()[1]); sys.exit(code)"
    )
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    if done.returncode:
        raise SystemExit(f"jaxheat {' '.join(argv)} failed:\n{done.stdout}{done.stderr}")
    return int(done.stdout.split("peak")[-1].split()[0]) * 1024.0, time.perf_counter() - start
