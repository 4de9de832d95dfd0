"""Run an exported policy with NumPy alone (no JAX), e.g. on a small device.

    policy = NumpyPolicy.load("policy.npz")
    action = policy.act([temp_c, target_c, ambient_c, steps_left])   # 0 or 1

``export_policy`` (``jaxheat export``) writes the actor's weights as plain arrays, with
the observation normalisation and the tank constants of the input features.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from jaxheat.features import check_features, policy_inputs
from jaxheat.io import atomic_write

FORMAT = "jaxheat-policy/2"
OLD_FORMAT = "jaxheat-policy/1"  # raw-observation policies, before the physics features


def export_policy(policy, path) -> Path:
    """Write a PPOPolicy's actor, its input normalisation and feature constants to ``path`` (.npz)."""
    path = Path(path)
    if path.suffix != ".npz":
        raise ValueError(f"export path must end in .npz, got {path}")
    actor = policy.network["params"]["actor"]
    layers = sorted(actor, key=lambda name: int(name.split("_")[-1]))
    arrays = {"format": np.array(FORMAT), "obs_center": np.asarray(policy.obs_center, np.float32),
              "obs_scale": np.asarray(policy.obs_scale, np.float32), "features": np.array(policy.features),
              "loss_factor": np.array(policy.loss_factor, np.float64),
              "heat_rise_c": np.array(policy.heat_rise_c, np.float64)}
    for i, name in enumerate(layers):
        arrays[f"kernel_{i}"] = np.asarray(actor[name]["kernel"], np.float32)
        arrays[f"bias_{i}"] = np.asarray(actor[name]["bias"], np.float32)
    return atomic_write(path, lambda fh: np.savez(fh, **arrays))


class NumpyPolicy:
    """The greedy actor as a NumPy MLP: tanh hidden layers, argmax of the logits."""

    def __init__(self, kernels: list[np.ndarray], biases: list[np.ndarray], obs_center, obs_scale,
                 features: str = "raw", loss_factor: float | None = None, heat_rise_c: float | None = None):
        self.kernels, self.biases = kernels, biases
        self.obs_center, self.obs_scale = np.asarray(obs_center, np.float32), np.asarray(obs_scale, np.float32)
        self.features = check_features(str(features))
        if self.features != "raw" and (loss_factor is None or heat_rise_c is None):
            raise ValueError(f"features={self.features!r} needs the training tank's loss_factor and heat_rise_c")
        self.loss_factor = 0.0 if loss_factor is None else float(loss_factor)
        self.heat_rise_c = 1.0 if heat_rise_c is None else float(heat_rise_c)

    @classmethod
    def load(cls, path) -> "NumpyPolicy":
        try:
            with np.load(path, allow_pickle=False) as data:
                fmt = str(data.get("format", ""))
                if fmt == OLD_FORMAT:
                    extra = dict(features="raw")
                elif fmt == FORMAT:
                    extra = dict(features=str(data["features"]), loss_factor=float(data["loss_factor"]),
                                 heat_rise_c=float(data["heat_rise_c"]))
                else:
                    raise ValueError(f"{path} is not a jaxheat policy export (format {FORMAT})")
                n = sum(1 for k in data.files if k.startswith("kernel_"))
                return cls([data[f"kernel_{i}"] for i in range(n)], [data[f"bias_{i}"] for i in range(n)],
                           data["obs_center"], data["obs_scale"], **extra)
        except (OSError, KeyError, EOFError) as err:
            raise ValueError(f"cannot read policy {path}: {err}") from None

    def logits(self, obs) -> np.ndarray:
        x = policy_inputs(obs, features=self.features, obs_center=self.obs_center, obs_scale=self.obs_scale,
                          loss_factor=self.loss_factor, heat_rise_c=self.heat_rise_c)
        for kernel, bias in zip(self.kernels[:-1], self.biases[:-1]):
            x = np.tanh(x @ kernel + bias)
        return x @ self.kernels[-1] + self.biases[-1]

    def act(self, obs) -> np.ndarray | int:
        """Action(s) for one observation [T, T_target, Ta, D - t] or a batch of them."""
        actions = np.argmax(self.logits(obs), axis=-1)
        return int(actions) if np.ndim(actions) == 0 else actions.astype(np.int64)
