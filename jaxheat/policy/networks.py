"""Actor-critic MLPs and the fixed observation normalisation."""

from __future__ import annotations

from typing import Sequence

import flax.linen as nn
import jax.numpy as jnp
import numpy as np

from jaxheat.core.params import HeaterParams
from jaxheat.episode.specs import DEADLINE, EpisodeSpec, ObservationSpec
from jaxheat.plants.base import plant_for
from jaxheat.policy.features import DEFAULT_COSTS, feature_set, observation_width, policy_inputs, tank_observation

_DEFAULT_PARAMS = HeaterParams()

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
    """Separate actor (``num_actions`` logits: the plant's, 2 for on/off) and critic (1 value) MLPs on the network inputs of
    :func:`jaxheat.policy.features.policy_inputs`: the normalised observation, plus physics
    features computed with the training tank's ``loss_factor`` and ``heat_rise_c``
    ("physics") or with the episode's own, which it reads with the observation ("tank":
    see :func:`network_observation`)."""

    hidden: Sequence[int] = (64, 64)
    obs_center: Sequence[float] = OBS_CENTER
    obs_scale: Sequence[float] = OBS_SCALE
    features: str = "physics"
    loss_factor: float = float(_DEFAULT_PARAMS.loss_factor)
    heat_rise_c: float = float(_DEFAULT_PARAMS.heat_rise_c)
    forecast_steps: int = 0  # "tariff": steps of price and carbon the observation ends with; "daily": bins of draws
    costs: Sequence[float] = DEFAULT_COSTS  # a forecast set's constants (FeatureSet.constants)
    num_actions: int = 2  # the plant's action space (jaxheat.plants.base.PlantModel.num_actions)

    def normalize(self, obs):
        return policy_inputs(
            obs,
            features=self.features,
            obs_center=self.obs_center,
            obs_scale=self.obs_scale,
            loss_factor=self.loss_factor,
            heat_rise_c=self.heat_rise_c,
            xp=jnp,
            forecast_steps=self.forecast_steps,
            costs=self.costs,
        )

    def setup(self):
        self.actor = MLP(self.hidden, self.num_actions, out_scale=0.01)
        self.critic = MLP(self.hidden, 1, out_scale=1.0)

    def __call__(self, obs):
        x = self.normalize(obs)
        return self.actor(x), self.critic(x)[..., 0]

    def from_inputs(self, x):
        """``(logits, value)`` of network inputs already computed by :meth:`normalize`."""
        return self.actor(x), self.critic(x)[..., 0]

    def logits(self, obs):
        return self.actor(self.normalize(obs))

    def value(self, obs):
        return self.critic(self.normalize(obs))[..., 0]


# The module fields that define a trained network's function (stored with a policy).
NETWORK_FIELDS = (
    "hidden",
    "obs_center",
    "obs_scale",
    "features",
    "loss_factor",
    "heat_rise_c",
    "forecast_steps",
    "costs",
    "num_actions",
)


def network_observation(features: str, params: HeaterParams, obs):
    """What the network reads: the observation, and for a set that reads the episode's tank
    ("tank", "home") what it reads of that tank (:meth:`FeatureSet.episode_constants`) beside it."""
    found = feature_set(features)
    if found.episode_tank:
        return tank_observation(obs, found.episode_constants(params), xp=jnp)
    return obs


def init_network(network: ActorCritic, key):
    """Initial flax params of ``network`` for its observation width."""
    return network.init(key, jnp.zeros((1, observation_width(network.features, network.forecast_steps)), jnp.float32))


def make_network(
    config,
    params: HeaterParams = _DEFAULT_PARAMS,
    observation: ObservationSpec = ObservationSpec(),
    episode: EpisodeSpec = DEADLINE,
) -> ActorCritic:
    """The ActorCritic of a PPOConfig for a tank (whose constants a ``training_tank`` feature
    set uses; an ``episode_tank`` set reads each episode's own, so any params serve, batched or
    not) and the specs it trains on (what a forecast set keeps of them)."""
    features = feature_set(config.features)
    common = dict(
        hidden=tuple(config.hidden),
        obs_center=tuple(config.obs_center),
        obs_scale=tuple(config.obs_scale),
        features=features.name,
        num_actions=plant_for(params).num_actions,
    )
    if features.episode_tank:
        return ActorCritic(**common, **features.constants(params, observation, episode))
    loss_factor, heat_rise_c = np.asarray(params.loss_factor), np.asarray(params.heat_rise_c)
    if loss_factor.ndim or heat_rise_c.ndim:
        raise ValueError("PPO trains a policy for one tank: HeaterParams fields must be scalars, not batches")
    return ActorCritic(
        **common,
        loss_factor=float(loss_factor),
        heat_rise_c=float(heat_rise_c),
        **features.constants(params, observation, episode),
    )
