"""A trained PPO actor-critic as a controller (greedy action) and as a critic."""

from __future__ import annotations

from typing import Any

import jax.numpy as jnp
import numpy as np
from flax import struct

from jaxheat import scenarios
from jaxheat.controllers.base import Stateless
from jaxheat.core.params import PARAM_FIELDS, HeaterParams
from jaxheat.episode.env import observe
from jaxheat.episode.information import Information
from jaxheat.episode.specs import EpisodeSpec, ObservationSpec
from jaxheat.policy.domain import RANGE_FIELDS, outside_domain
from jaxheat.policy.features import feature_set
from jaxheat.policy.networks import (
    NETWORK_FIELDS,
    OBS_CENTER,
    OBS_SCALE,
    ActorCritic,
    make_network,
    network_observation,
)

_DEFAULT = ActorCritic()


@struct.dataclass
class PPOPolicy(Stateless):
    """Greedy (argmax) action of the actor; ``value`` is the critic's estimate.

    With ``features="physics"``, ``loss_factor`` and ``heat_rise_c`` are those of the tank
    the policy was trained on (its input features use them, whatever tank it acts on).
    With ``features="tank"`` it reads the constants of the params it is given at act time,
    so one policy serves any tank (per-episode params in :func:`jaxheat.evaluation.evaluator`).
    With ``features="tariff"`` it reads a forecast of ``forecast_steps`` of the task's
    signals and weighs them by the ``costs`` of the params it was trained with.
    """

    network: Any  # flax params of jaxheat.policy.networks.ActorCritic
    hidden: tuple[int, ...] = struct.field(pytree_node=False, default=(64, 64))
    reward_scale: float = struct.field(pytree_node=False, default=1.0)  # the trainer's; undone in value()
    obs_center: tuple[float, ...] = struct.field(pytree_node=False, default=OBS_CENTER)
    obs_scale: tuple[float, ...] = struct.field(pytree_node=False, default=OBS_SCALE)
    features: str = struct.field(pytree_node=False, default="physics")
    loss_factor: float = struct.field(pytree_node=False, default=_DEFAULT.loss_factor)
    heat_rise_c: float = struct.field(pytree_node=False, default=_DEFAULT.heat_rise_c)
    forecast_steps: int = struct.field(pytree_node=False, default=0)
    costs: tuple[float, ...] = struct.field(pytree_node=False, default=_DEFAULT.costs)
    num_actions: int = struct.field(pytree_node=False, default=2)  # the plant's (3: a heat pump's device modes)
    # The training domain (written into an export's spec): scenario, tank set and the tank's fields.
    scenario: str | None = struct.field(pytree_node=False, default=None)
    tanks: str | None = struct.field(pytree_node=False, default=None)
    trained_params: tuple | None = struct.field(pytree_node=False, default=None)  # ((field, value), ...)
    tank_range: tuple | None = struct.field(pytree_node=False, default=None)  # ((field, low, high), ...): a tank set's
    # The observation it was trained on (None: the one its feature set reads with its forecast
    # and constants, as for a policy saved before the specs)
    observation: ObservationSpec | None = struct.field(pytree_node=False, default=None)

    @property
    def domain(self) -> dict | None:
        """What it was trained on (:mod:`jaxheat.policy.domain`): scenario, tank set, the training
        params and, for a tank per episode, the tanks' range; None when it does not say."""
        if self.trained_params is None:
            return None
        return {
            "scenario": self.scenario,
            "tanks": self.tanks,
            "params": dict(self.trained_params),
            "tank_range": None if self.tank_range is None else {n: [lo, hi] for n, lo, hi in self.tank_range},
        }

    def outside_domain(self, params) -> str | None:
        return outside_domain(self.domain, params)

    def action_count(self) -> int:
        return self.num_actions

    def reads(self, observation=None) -> ObservationSpec:
        """The observation it was trained on, whatever the env's (``observation``) shows."""
        if self.observation is not None:
            return self.observation
        return feature_set(self.features).legacy_observation(self.forecast_steps, self.costs)

    def knows(self, observation) -> Information | None:
        return feature_set(self.features).knows()

    def trained_features(self) -> str:
        return self.features

    @classmethod
    def from_config(
        cls,
        network,
        config,
        params: HeaterParams = HeaterParams(),
        observation: ObservationSpec | None = None,
        episode: EpisodeSpec | None = None,
    ) -> "PPOPolicy":
        """The policy of a network trained with this PPOConfig on the tank ``params`` and the
        specs ``observation`` (what the trainer's env showed it) and ``episode``; None: its
        scenario's (the observation with the information its features read), as the trainer's."""
        scenario = scenarios.make(str(config.scenario))
        if observation is None:
            observation = feature_set(config.features).with_information(scenario.observation)
        episode = scenario.episode if episode is None else episode
        module = make_network(config, params, observation, episode)
        fields = tuple(
            (name, float(np.asarray(getattr(params, name))))
            for name in PARAM_FIELDS
            if np.ndim(getattr(params, name)) == 0
        )
        tanks = scenarios.tank_set(str(config.tanks)).distribution(params)
        tank_range = (
            None
            if tanks is None
            else tuple((name, float(getattr(tanks, name)[0]), float(getattr(tanks, name)[1])) for name in RANGE_FIELDS)
        )
        return cls(
            network=network,
            reward_scale=float(config.reward_scale),
            scenario=str(config.scenario),
            tanks=str(config.tanks),
            trained_params=fields,
            tank_range=tank_range,
            observation=observation,
            **{name: getattr(module, name) for name in NETWORK_FIELDS},
        )

    def _module(self):
        return ActorCritic(**{name: getattr(self, name) for name in NETWORK_FIELDS})

    def _observation(self, params, state):
        return network_observation(self.features, params, observe(params, state, self.reads()))

    def logits(self, params, state):
        module = self._module()
        return module.apply(self.network, self._observation(params, state), method=module.logits)

    def act(self, params, state, key):
        return jnp.argmax(self.logits(params, state), axis=-1).astype(jnp.int32)

    def value(self, params, state):
        """Critic estimate of the return still to come from ``state``."""
        module = self._module()
        return module.apply(self.network, self._observation(params, state), method=module.value) / self.reward_scale

    def critic(self):
        """``value_fn(params, state)`` for the MCTS ``value`` leaf evaluator."""
        return self.value
