"""Actor-critic MLPs and the fixed observation normalisation."""

from __future__ import annotations

from typing import Sequence

import flax.linen as nn
import jax.numpy as jnp
import numpy as np

# Fixed from the known observation bounds [T, T_target, Ta, D - t] of the training
# distribution (not running statistics, which would break determinism and deployment).
OBS_CENTER = np.array([45.0, 60.0, 20.0, 45.0], np.float32)
OBS_SCALE = np.array([15.0, 15.0, 10.0, 30.0], np.float32)


def normalize(obs):
    return (obs - OBS_CENTER) / OBS_SCALE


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

    def setup(self):
        self.actor = MLP(self.hidden, 2, out_scale=0.01)
        self.critic = MLP(self.hidden, 1, out_scale=1.0)

    def __call__(self, obs):
        x = normalize(obs)
        return self.actor(x), self.critic(x)[..., 0]

    def logits(self, obs):
        return self.actor(normalize(obs))

    def value(self, obs):
        return self.critic(normalize(obs))[..., 0]
