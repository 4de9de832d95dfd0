"""Checkpoints: one msgpack file (no pickle, cannot run code when loaded), written atomically.

Layout of a run folder ``runs/<name>/``: ``checkpoint.msgpack`` (the whole runner state
plus metadata: config, heater params, versions, update count), ``best.msgpack`` (the same
with each seed's network at its best validation return, and those updates), ``config.json``,
``metrics.csv``, ``final_eval.json`` when the run has finished, and ``.lock`` (held while
a process trains in the folder).

The file is a msgpack map ``{"meta": JSON text, "state": bytes, "sha256": hex}``, where the
SHA-256 covers the metadata and the state together, so a changed bit anywhere is caught
(format 2; format 1 files, whose digest covered the state only, still load).
"""

from __future__ import annotations

import dataclasses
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

from jaxheat import scenarios
from jaxheat.controllers.ppo import PPOPolicy
from jaxheat.core.io import atomic_write_bytes
from jaxheat.core.params import HeaterParams, validate_params
from jaxheat.core.version import __version__
from jaxheat.episode.env import upgrade_state_dict
from jaxheat.episode.specs import EpisodeSpec, ObservationSpec, specs_from_legacy
from jaxheat.plants.base import params_class, params_class_name
from jaxheat.policy.features import feature_set
from train.config import PPOConfig

FORMAT = "jaxheat-ppo-checkpoint/2"
OLD_FORMATS = ("jaxheat-ppo-checkpoint/1",)  # digest of the state only, stored inside meta
CHECKPOINT_NAME = "checkpoint.msgpack"
BEST_NAME = "best.msgpack"  # beside it: each seed's network at its best mean validation return (train.loop)


class CheckpointError(ValueError):
    """A checkpoint path that is missing, truncated, corrupted or of another format."""


def versions() -> dict[str, str]:
    return {
        "jaxheat": __version__,
        "jax": jax.__version__,
        "flax": flax.__version__,
        "optax": optax.__version__,
        "numpy": np.__version__,
        "python": platform.python_version(),
    }


def checkpoint_file(path: str | Path) -> Path:
    """Accept a run folder or the checkpoint file itself."""
    path = Path(path)
    if path.is_dir():
        path = path / CHECKPOINT_NAME
    if not path.is_file():
        raise CheckpointError(
            f"no checkpoint at {path} (expected a run folder from `jaxheat train` or its {CHECKPOINT_NAME})"
        )
    return path


def run_folder(path: str | Path) -> Path:
    """The run folder of a run folder or of its ``checkpoint.msgpack`` (what ``--resume`` takes)."""
    file = checkpoint_file(path)
    if file.name != CHECKPOINT_NAME:
        raise CheckpointError(
            f"--resume takes a run folder or its {CHECKPOINT_NAME}, got {path}; "
            f"a run continues in the folder it was started in"
        )
    return file.parent


def save(path: str | Path, state: Any, meta: dict) -> None:
    """Serialise ``state`` (a pytree of arrays) with ``meta`` into one file, atomically."""
    state_bytes = serialization.msgpack_serialize(serialization.to_state_dict(jax.device_get(state)))
    meta_text = json.dumps(dict(meta, format=FORMAT, versions=versions()))
    payload = msgpack.packb(
        {"meta": meta_text, "state": state_bytes, "sha256": _digest(meta_text, state_bytes)}, use_bin_type=True
    )
    atomic_write_bytes(Path(path), payload)


def _digest(meta_text: str, state_bytes: bytes) -> str:
    return hashlib.sha256(meta_text.encode() + b"\0" + state_bytes).hexdigest()


def read(path: str | Path) -> tuple[dict, dict]:
    """Return ``(meta, state_dict)``; raises CheckpointError with the reason."""
    file = checkpoint_file(path)
    try:
        raw = file.read_bytes()
        if raw[:4] == b"PK\x03\x04":  # a zip archive: the .npz of `jaxheat export`
            raise CheckpointError(
                f"{file} is a policy export (the policy.npz of `jaxheat export`), not a training checkpoint: "
                f"evaluate it with --controller exported --policy {file}"
            )
        payload = msgpack.unpackb(raw, raw=False)
        meta_text, state_bytes = payload["meta"], payload["state"]
        meta = json.loads(meta_text)
        if not isinstance(meta, dict) or not isinstance(state_bytes, bytes):
            raise TypeError("unexpected layout")
    except OSError as err:
        raise CheckpointError(f"cannot read checkpoint {file}: {err.strerror or err}") from None
    except CheckpointError:
        raise
    except Exception as err:  # msgpack raises several types on truncated input
        raise CheckpointError(f"checkpoint {file} is truncated or corrupted ({type(err).__name__}: {err})") from None
    if meta.get("format") == FORMAT:
        intact = payload.get("sha256") == _digest(meta_text, state_bytes)
    elif meta.get("format") in OLD_FORMATS:
        intact = hashlib.sha256(state_bytes).hexdigest() == meta.get("sha256")
    else:
        raise CheckpointError(f"checkpoint {file} has format {meta.get('format')!r}, expected {FORMAT!r}")
    if not intact:
        raise CheckpointError(f"checkpoint {file} is corrupted: its contents do not match their SHA-256")
    try:
        state_dict = serialization.msgpack_restore(state_bytes)
    except Exception as err:
        raise CheckpointError(f"checkpoint {file} is corrupted ({type(err).__name__}: {err})") from None
    return meta, state_dict


def restore(template: Any, state_dict: dict, file: str | Path = "checkpoint") -> Any:
    """Fill ``template`` (same structure) with the saved arrays, checking shapes."""
    try:
        restored = serialization.from_state_dict(template, upgrade_state_dict(state_dict))
    except Exception as err:
        raise CheckpointError(f"checkpoint {file} does not match this config ({type(err).__name__}: {err})") from None
    for saved, want in zip(jax.tree.leaves(restored), jax.tree.leaves(template)):
        if np.shape(saved) != np.shape(want):
            raise CheckpointError(
                f"checkpoint {file} does not match this config: array of shape "
                f"{np.shape(saved)} where {np.shape(want)} was expected"
            )
    return restored


def run_meta(config: PPOConfig, params, episode: EpisodeSpec, observation: ObservationSpec, **more) -> dict:
    """A run checkpoint's meta: what :func:`config_of`, :func:`params_of` and :func:`specs_of`
    read back (``more``: the update, whether the run finished, ...)."""
    return dict(
        config=config.to_dict(),
        params=dataclasses.asdict(params),
        params_class=params_class_name(type(params)),
        episode=episode.to_dict(),
        observation=observation.to_dict(),
        **more,
    )


def config_of(meta: dict, file: str | Path = "checkpoint"):
    """The PPOConfig a checkpoint was trained with (checkpoints from before the physics
    input features were added trained on the raw observation)."""
    try:
        return PPOConfig.from_dict({"features": "raw", **meta["config"]})
    except (KeyError, TypeError, ValueError) as err:
        raise CheckpointError(f"checkpoint {file} has no usable config ({err})") from None


def params_of(meta: dict, file: str | Path = "checkpoint"):
    """The params of the tank a checkpoint was trained on, of the class it records
    (``params_class``: a stratified tank, a heat pump); a checkpoint from before that was
    recorded has the class of its scenario's params when their fields are the ones it
    saved, else ``HeaterParams``. A checkpoint from before the specs saved their fields
    with the params: they are left out here (:func:`specs_of` reads them)."""
    fields, _, _ = specs_from_legacy(meta.get("params", {}))
    try:
        if meta.get("params_class"):
            kind = params_class(meta["params_class"])
        else:
            kind = HeaterParams
            scenario = (meta.get("config") or {}).get("scenario")
            if scenario:
                try:
                    base = type(scenarios.make(str(scenario)).params())
                except (ValueError, TypeError, ImportError):
                    base = HeaterParams
                if set(fields) == {f.name for f in dataclasses.fields(base)}:
                    kind = base
        return validate_params(kind(**fields))
    except (TypeError, ValueError) as err:
        raise CheckpointError(f"checkpoint {file} has unusable heater params ({err})") from None


def specs_of(meta: dict, config: PPOConfig, file: str | Path = "checkpoint") -> tuple[EpisodeSpec, ObservationSpec]:
    """``(episode, observation)`` a checkpoint trained on: as it saved them, or for a checkpoint
    from before the specs, read from the mode fields its params held (the episode), and the
    observation its feature set reads with its forecast and constants."""
    try:
        if "episode" in meta and "observation" in meta:
            return EpisodeSpec.from_dict(meta["episode"]), ObservationSpec.from_dict(meta["observation"])
        _, episode, observation = specs_from_legacy(meta.get("params", {}))
        return episode, feature_set(config.features).with_information(observation)
    except (TypeError, ValueError) as err:
        raise CheckpointError(f"checkpoint {file} has unusable specs ({err})") from None


def policy_file(path: str | Path, which: str = "best") -> Path:
    """The checkpoint a policy is loaded from: a file as given; of a run folder, its best
    (``best.msgpack``, each seed at its best validation return) unless ``which`` is "last" or the
    run has none (runs from before best checkpoints), else its last (``checkpoint.msgpack``)."""
    if which not in ("best", "last"):
        raise ValueError(f"which must be 'best' or 'last', got {which!r}")
    path = Path(path)
    if path.is_dir() and which == "best" and (path / BEST_NAME).is_file():
        return path / BEST_NAME
    return checkpoint_file(path)


def load_policy(path: str | Path, seed_index: int = 0, which: str = "best"):
    """A :class:`jaxheat.controllers.ppo.PPOPolicy` from a run folder (its best checkpoint by
    default, :func:`policy_file`) or a checkpoint file."""
    file = policy_file(path, which)
    meta, state_dict = read(file)
    config, params = config_of(meta, file), params_of(meta, file)
    episode, observation = specs_of(meta, config, file)
    network = state_dict["network"]
    num_seeds = config.num_seeds
    if not 0 <= seed_index < num_seeds:
        raise CheckpointError(f"seed_index must be in [0, {num_seeds}), got {seed_index}")
    if num_seeds > 1:
        network = jax.tree.map(lambda x: np.asarray(x)[seed_index], network)
    network = jax.tree.map(lambda x: jax.numpy.asarray(x, jax.numpy.float32), network)
    return PPOPolicy.from_config(network, config, params, observation, episode)
