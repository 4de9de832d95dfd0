"""Network inputs of the PPO policy, computed from the observation (NumPy or JAX).

The observation is ``[T, T_target, Ta, D - t]``. Besides the four normalised values, the
``"physics"`` inputs give the network the quantity the task turns on: how many steps of
full power, ending at the deadline, would bring the tank from ``T`` to the target,

    n = log(1 - u*(1-g)) / log(g),   u = ((T_target - Ta) - g^s (T - Ta)) / q,

with ``g = 1 - loss_factor`` and ``q = heat_rise_c`` of the tank the policy was trained on
(``n = u`` without losses; ``n < 0`` when the tank will end above the target unheated).
The inputs are ``n/10``, the slack ``(s - n)/10`` and the phase ``sin, cos(2 pi n)``: the
fractional part of ``n`` is what decides whether the last on-step overshoots, and so
where the optimum puts its early short pulses. With these inputs PPO learns those pulses;
on the raw observation alone it stops at the "heat as late as possible" block (see the
README's PPO section for the measured difference).

This module imports no JAX, so ``jaxheat.deploy`` can run a policy with NumPy alone.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from jaxheat.physics import heat_needed_c

FEATURE_SETS = ("raw", "physics")


def num_inputs(features: str) -> int:
    """Width of the network input for a feature set."""
    return {"raw": 4, "physics": 8}[check_features(features)]


def check_features(features: str) -> str:
    if features not in FEATURE_SETS:
        raise ValueError(f"features must be one of {FEATURE_SETS}, got {features!r}")
    return features


def steps_needed(obs, loss_factor: float, heat_rise_c: float, xp=np):
    """n: steps of full power, ending at the deadline, that bring T to the target."""
    heat_units = heat_needed_c(obs[..., 0], obs[..., 1], obs[..., 2], obs[..., 3], loss_factor) / heat_rise_c
    if loss_factor == 0.0:
        return heat_units
    # cap(n) = (1 - g^n) / (1 - g) = u  ->  n = log1p(-u*lf) / log1p(-lf); heat beyond what
    # infinitely many steps could deliver saturates instead of giving NaN.
    return xp.log1p(-xp.minimum(heat_units * loss_factor, 1.0 - 1e-6)) / math.log1p(-loss_factor)


def policy_inputs(obs, *, features: str, obs_center: Sequence[float], obs_scale: Sequence[float],
                  loss_factor: float, heat_rise_c: float, xp=np):
    """Network input ``[..., num_inputs(features)]`` for observations ``[..., 4]``.

    ``xp`` is ``numpy`` or ``jax.numpy``; the tank constants are plain floats fixed at
    training time (stored with the checkpoint and the export).
    """
    obs = xp.asarray(obs, xp.float32)
    normalised = (obs - xp.asarray(obs_center, xp.float32)) / xp.asarray(obs_scale, xp.float32)
    if check_features(features) == "raw":
        return normalised
    n = steps_needed(obs, loss_factor, heat_rise_c, xp).astype(xp.float32)
    phase = (2.0 * math.pi) * n
    extra = xp.stack([n / 10.0, (obs[..., 3] - n) / 10.0, xp.sin(phase), xp.cos(phase)], axis=-1)
    return xp.concatenate([normalised, extra.astype(xp.float32)], axis=-1)
