"""Checkpoints: one msgpack file (no pickle, cannot run code when loaded), written atomically.

Layout of a run folder ``runs/<name>/``: ``checkpoint.msgpack`` (the whole runner state
plus metadata: config, heater params, versions, update count, a SHA-256 of the state),
``config.json``, ``metrics.csv``, ``final_eval.json`` when the run has finished.
"""

from __future__ import annotations

import hashlib
import json
import platform
from pathlib import Path
from typing import Any

import flax
import jax
import msgpack
import numpy as np
import optax
from flax import serialization

import jaxheat
from jaxheat.controllers.ppo import PPOPolicy
from jaxheat.io import atomic_write_bytes
from jaxheat.params import HeaterParams, validate_params
from train.config import PPOConfig

FORMAT = "jaxheat-ppo-checkpoint/1"
CHECKPOINT_NAME = "checkpoint.msgpack"


class CheckpointError(ValueError):
    """A checkpoint path that is missing, truncated, corrupted or of another format."""


def versions() -> dict[str, str]:
    return {"jaxheat": jaxheat.__version__, "jax": jax.__version__, "flax": flax.__version__,
            "optax": optax.__version__, "numpy": np.__version__, "python": platform.python_version()}


def checkpoint_file(path: str | Path) -> Path:
    """Accept a run folder or the checkpoint file itself."""
    path = Path(path)
    if path.is_dir():
        path = path / CHECKPOINT_NAME
    if not path.exists():
        raise CheckpointError(f"no checkpoint at {path} (expected a run folder from `jaxheat train` "
                              f"or its {CHECKPOINT_NAME})")
    return path


def save(path: str | Path, state: Any, meta: dict) -> None:
    """Serialise ``state`` (a pytree of arrays) with ``meta`` into one file, atomically."""
    state_bytes = serialization.msgpack_serialize(serialization.to_state_dict(jax.device_get(state)))
    meta = dict(meta, format=FORMAT, sha256=hashlib.sha256(state_bytes).hexdigest(), versions=versions())
    payload = msgpack.packb({"meta": json.dumps(meta), "state": state_bytes}, use_bin_type=True)
    atomic_write_bytes(Path(path), payload)


def read(path: str | Path) -> tuple[dict, dict]:
    """Return ``(meta, state_dict)``; raises CheckpointError with the reason."""
    file = checkpoint_file(path)
    try:
        payload = msgpack.unpackb(file.read_bytes(), raw=False)
        meta = json.loads(payload["meta"])
        state_bytes = payload["state"]
    except Exception as err:  # msgpack raises several types on truncated input
        raise CheckpointError(f"checkpoint {file} is truncated or corrupted ({type(err).__name__}: {err})") from None
    if meta.get("format") != FORMAT:
        raise CheckpointError(f"checkpoint {file} has format {meta.get('format')!r}, expected {FORMAT!r}")
    if hashlib.sha256(state_bytes).hexdigest() != meta.get("sha256"):
        raise CheckpointError(f"checkpoint {file} is corrupted: its state does not match its SHA-256")
    try:
        state_dict = serialization.msgpack_restore(state_bytes)
    except Exception as err:
        raise CheckpointError(f"checkpoint {file} is corrupted ({type(err).__name__}: {err})") from None
    return meta, state_dict


def restore(template: Any, state_dict: dict, file: str | Path = "checkpoint") -> Any:
    """Fill ``template`` (same structure) with the saved arrays, checking shapes."""
    try:
        restored = serialization.from_state_dict(template, state_dict)
    except Exception as err:
        raise CheckpointError(f"checkpoint {file} does not match this config ({type(err).__name__}: {err})") from None
    for saved, want in zip(jax.tree.leaves(restored), jax.tree.leaves(template)):
        if np.shape(saved) != np.shape(want):
            raise CheckpointError(f"checkpoint {file} does not match this config: array of shape "
                                  f"{np.shape(saved)} where {np.shape(want)} was expected")
    return restored


def config_of(meta: dict, file: str | Path = "checkpoint"):
    """The PPOConfig a checkpoint was trained with (checkpoints from before the physics
    input features were added trained on the raw observation)."""
    try:
        return PPOConfig.from_dict({"features": "raw", **meta["config"]})
    except (KeyError, TypeError, ValueError) as err:
        raise CheckpointError(f"checkpoint {file} has no usable config ({err})") from None


def params_of(meta: dict, file: str | Path = "checkpoint"):
    """The HeaterParams of the tank a checkpoint was trained on."""
    try:
        return validate_params(HeaterParams(**meta.get("params", {})))
    except (TypeError, ValueError) as err:
        raise CheckpointError(f"checkpoint {file} has unusable heater params ({err})") from None


def load_policy(path: str | Path, seed_index: int = 0):
    """A :class:`jaxheat.controllers.ppo.PPOPolicy` from a run folder or checkpoint file."""
    meta, state_dict = read(path)
    file = checkpoint_file(path)
    config, params = config_of(meta, file), params_of(meta, file)
    network = state_dict["network"]
    num_seeds = config.num_seeds
    if not 0 <= seed_index < num_seeds:
        raise CheckpointError(f"seed_index must be in [0, {num_seeds}), got {seed_index}")
    if num_seeds > 1:
        network = jax.tree.map(lambda x: np.asarray(x)[seed_index], network)
    network = jax.tree.map(lambda x: jax.numpy.asarray(x, jax.numpy.float32), network)
    return PPOPolicy.from_config(network, config, params)
