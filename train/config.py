"""Training configuration: one frozen dataclass, settable from flags or a JSON file."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

from jaxheat.features import FEATURE_SETS
from jaxheat.networks import OBS_CENTER, OBS_SCALE


TUPLE_FIELDS = {"hidden": int, "obs_center": float, "obs_scale": float}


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
    obs_center: tuple[float, ...] = OBS_CENTER  # observation normalisation:
    obs_scale: tuple[float, ...] = OBS_SCALE  # (obs - center) / scale
    features: str = "physics"  # network inputs: "raw" observation, or plus physics features (jaxheat.features)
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
        for name in ("obs_center", "obs_scale"):
            v = getattr(self, name)
            if len(v) != 4 or not all(np.isfinite(x) for x in v):
                raise ValueError(f"PPOConfig.{name} must be 4 finite numbers (T, target, Ta, steps left), got {v}")
        if any(x <= 0 for x in self.obs_scale):
            raise ValueError(f"PPOConfig.obs_scale must be > 0, got {self.obs_scale}")
        if self.features not in FEATURE_SETS:
            raise ValueError(f"PPOConfig.features must be one of {FEATURE_SETS}, got {self.features!r}")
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
        for name in TUPLE_FIELDS:
            d[name] = list(d[name])
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "PPOConfig":
        fields = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - fields
        if unknown:
            raise ValueError(f"unknown config key(s) {sorted(unknown)}; allowed: {sorted(fields)}")
        d = dict(d)
        for name, kind in TUPLE_FIELDS.items():
            if name in d:
                d[name] = tuple(kind(x) for x in d[name])
        return cls(**d)

    @classmethod
    def from_file(cls, path: str | Path) -> "PPOConfig":
        try:
            return cls.from_dict(json.loads(Path(path).read_text()))
        except (OSError, json.JSONDecodeError) as err:
            raise ValueError(f"cannot read config file {path}: {err}") from None
