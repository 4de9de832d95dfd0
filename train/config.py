"""Training configuration: one frozen dataclass, settable from flags or a JSON file."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path


@dataclasses.dataclass(frozen=True)
class PPOConfig:
    """PPO hyperparameters. ``total_timesteps`` is rounded up to whole chunks of updates."""

    total_timesteps: int = 5_000_000
    num_envs: int = 256
    num_steps: int = 32  # rollout length per env per update
    update_epochs: int = 4
    num_minibatches: int = 8
    learning_rate: float = 1e-3
    anneal_lr: bool = True
    max_grad_norm: float = 0.5
    gamma: float = 1.0  # the task is finite-horizon and the objective undiscounted
    gae_lambda: float = 0.99
    clip_eps: float = 0.2
    ent_coef: float = 0.001
    vf_coef: float = 0.5
    reward_scale: float = 10.0  # rewards are ~1e-2 per step; scaled for the critic's sake
    hidden: tuple[int, ...] = (64, 64)
    chunk_updates: int = 20  # updates per jitted chunk (progress, logs, checkpoints)
    eval_tasks: int = 1000  # held-out tasks for the periodic evaluation
    eval_every_chunks: int = 5
    seed: int = 0
    num_seeds: int = 1

    def __post_init__(self):
        positive = ("total_timesteps", "num_envs", "num_steps", "update_epochs", "num_minibatches",
                    "chunk_updates", "eval_tasks", "eval_every_chunks", "num_seeds")
        for name in positive:
            if int(getattr(self, name)) < 1:
                raise ValueError(f"PPOConfig.{name} must be >= 1, got {getattr(self, name)}")
        if (self.num_envs * self.num_steps) % self.num_minibatches:
            raise ValueError(f"PPOConfig.num_minibatches ({self.num_minibatches}) must divide num_envs*num_steps "
                             f"({self.num_envs * self.num_steps})")
        for name, lo, hi in (("learning_rate", 0, 1), ("gamma", 0, 1), ("gae_lambda", 0, 1), ("clip_eps", 0, 1)):
            v = getattr(self, name)
            if not lo < v <= hi:
                raise ValueError(f"PPOConfig.{name} must be in ({lo}, {hi}], got {v}")
        if not self.hidden or any(int(h) < 1 for h in self.hidden):
            raise ValueError(f"PPOConfig.hidden must be a non-empty list of layer widths >= 1, got {self.hidden}")

    @property
    def batch_size(self) -> int:
        return self.num_envs * self.num_steps

    @property
    def num_chunks(self) -> int:
        return -(-self.total_timesteps // (self.batch_size * self.chunk_updates))

    @property
    def num_updates(self) -> int:
        """Updates actually run: whole chunks, so the one-call ``train`` and the chunked loop agree."""
        return self.num_chunks * self.chunk_updates

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["hidden"] = list(self.hidden)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "PPOConfig":
        fields = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - fields
        if unknown:
            raise ValueError(f"unknown config key(s) {sorted(unknown)}; allowed: {sorted(fields)}")
        d = dict(d)
        if "hidden" in d:
            d["hidden"] = tuple(int(h) for h in d["hidden"])
        return cls(**d)

    @classmethod
    def from_file(cls, path: str | Path) -> "PPOConfig":
        try:
            return cls.from_dict(json.loads(Path(path).read_text()))
        except (OSError, json.JSONDecodeError) as err:
            raise ValueError(f"cannot read config file {path}: {err}") from None
