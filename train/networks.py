"""Actor-critic MLPs and the fixed observation normalisation."""

from __future__ import annotations

from typing import Sequence

import flax.linen as nn
import jax.numpy as jnp
import numpy as np

# Default normalisation of [T, T_target, Ta, D - t], fixed from the training distribution's
# known bounds (not running statistics, which would break determinism and deployment).
# A run records the values it used (PPOConfig.obs_center / obs_scale) in its checkpoint.
OBS_CENTER = (45.0, 60.0, 20.0, 45.0)
OBS_SCALE = (15.0, 15.0, 10.0, 30.0)


class MLP(nn.Module):
    hidden: Sequence[int]
    out: int
    out_scale: float = 1.0

    @nn.compact
    def __call__(self, x):
        for width in self.hidden:
            x = jnp.tanh(nn.Dense(width, kernel_init=nn.initializers.orthogonal(np.sqrt(2)))(x))
        return nn.Dense(self.out, kernel_init=nn.initializers.orthogonal(self.out_scale))(x)


class ActorCritic(nn.Module):
    """Separate actor (2 logits) and critic (1 value) MLPs on the normalised observation."""

    hidden: Sequence[int] = (64, 64)
    obs_center: Sequence[float] = OBS_CENTER
    obs_scale: Sequence[float] = OBS_SCALE

    def normalize(self, obs):
        return (obs - jnp.asarray(self.obs_center, jnp.float32)) / jnp.asarray(self.obs_scale, jnp.float32)

    def setup(self):
        self.actor = MLP(self.hidden, 2, out_scale=0.01)
        self.critic = MLP(self.hidden, 1, out_scale=1.0)

    def __call__(self, obs):
        x = self.normalize(obs)
        return self.actor(x), self.critic(x)[..., 0]

    def logits(self, obs):
        return self.actor(self.normalize(obs))

    def value(self, obs):
        return self.critic(self.normalize(obs))[..., 0]
