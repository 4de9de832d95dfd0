"""Any Python policy as a controller, scored by the same evaluator: ``HostPolicy``.

``HostPolicy(fn)`` wraps ``fn(observations) -> actions``, where observations are a NumPy
float32 array ``[B, 4]`` of ``[T, T_target, Ta, D - t]`` (the Gymnasium observation) and
actions are 0 (off) or 1 (on), one per row. Each step the evaluator hands the batch's
unfinished episodes to the host (``jax.pure_callback``), so ``fn`` may be anything: a
NumPy rule, a PyTorch network, ``NumpyPolicy.act``, or a Stable-Baselines3 model
(``HostPolicy.from_sb3(model)``, which calls ``model.predict(obs, deterministic=True)``).
A policy that reads more than those four (an exported daily policy reads the time of day
and the draws ahead) gets the scenario's whole observation, ``[B, obs_width]``:
``HostPolicy.from_numpy(NumpyPolicy.load("policy.npz"))`` runs an export as the home
service runs it, with its feature set and training domain checked as a PPO policy's are.
"""

from __future__ import annotations

from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from jaxheat.controllers.base import ControllerBase, act_one
from jaxheat.episode.env import PAPER_OBSERVATION, observe
from jaxheat.episode.specs import DEADLINE, ObservationSpec
from jaxheat.plants.base import actions_text

PROBE = np.array([[20.0, 60.0, 20.0, 60.0], [55.0, 60.0, 20.0, 5.0]], np.float32)


def _checked_actions(out, rows: int, name: str, width: int = 4, num_actions: int = 2) -> np.ndarray:
    actions = np.asarray(out)
    if actions.shape not in ((rows,), (rows, 1)):
        raise ValueError(
            f"{name} must return one action per observation row: shape ({rows},) for "
            f"observations of shape ({rows}, {width}), got shape {actions.shape}"
        )
    actions = actions.reshape(rows)
    if not np.all((actions >= 0) & (actions < num_actions) & (actions == np.round(actions))):
        allowed = actions_text(num_actions)
        raise ValueError(f"{name} must return actions {allowed}, got {np.unique(actions)[:5]}")
    return actions.astype(np.int32)


class _Failures:
    """Where a host call's exception is kept (by the call, read by the evaluator): the
    callback's own error reaches the caller only as an XLA runtime error with its traceback
    in the text."""

    def __init__(self):
        self.first: BaseException | None = None


@struct.dataclass
class HostPolicy(ControllerBase):
    """A Python callable ``fn(obs [B, 4] float32) -> actions [B]`` run on the host each step."""

    fn: Callable[[np.ndarray], Any] = struct.field(pytree_node=False)
    name: str = struct.field(pytree_node=False, default="policy")
    probed: bool = struct.field(pytree_node=False, default=False)  # set once fn has passed the probe
    failures: _Failures = struct.field(pytree_node=False, default_factory=_Failures)
    obs_width: int = struct.field(pytree_node=False, default=4)  # the observation's last axis that fn reads
    source: Any = struct.field(pytree_node=False, default=None)  # the NumpyPolicy behind fn (from_numpy), or None
    num_actions: int = struct.field(pytree_node=False, default=2)  # the actions fn may return: 0 .. num_actions - 1
    # The observation fn reads (None: the env's, given to prepare; an export's own: from_numpy)
    observation: ObservationSpec | None = struct.field(pytree_node=False, default=None)
    stochastic = False  # fn gets no key; a random policy draws from its own generator
    per_params_prepare = False  # it sees each episode's observation, whatever its tank
    blockable = False  # its host function sees whole steps of the batch, in order

    def __post_init__(self):
        if self.probed:  # JAX rebuilds the pytree while tracing: probe only when a user builds one
            return
        if not callable(self.fn):
            raise TypeError(
                f"HostPolicy needs a callable fn(observations [B, 4]) -> actions [B], got {type(self.fn).__name__}"
            )
        # One probe call now, so a wrong signature or output fails here and not inside a JAX callback.
        probe = np.zeros((len(PROBE), self.obs_width), np.float32)
        probe[:, :4] = PROBE
        _checked_actions(self.fn(probe), len(PROBE), self.name, self.obs_width, self.num_actions)
        object.__setattr__(self, "probed", True)

    @classmethod
    def from_numpy(cls, policy, tank=None) -> "HostPolicy":
        """An exported policy (:class:`jaxheat.policy.deploy.NumpyPolicy`) on the host, reading the
        whole observation it was trained on; ``tank`` (HeaterParams fields) for a policy that
        serves any tank. Its training domain is checked by the evaluator (``outside_domain``)."""
        if policy.feature_set.episode_tank and tank is None:
            raise ValueError(
                "this exported policy serves any tank: give its tank, HostPolicy.from_numpy(policy, "
                "tank=params), with one tank (not a tank per episode)"
            )
        tank = None if tank is None else {name: float(np.asarray(value)) for name, value in dict(tank).items()}
        fn = (lambda obs: policy.act(obs, tank=tank)) if tank is not None else policy.act
        return cls(
            fn=fn,
            name=f"NumpyPolicy({policy.features})",
            source=policy,
            obs_width=policy.feature_set.sensor_width(policy.forecast_steps),
            num_actions=policy.num_actions,
            observation=policy.observation,
        )

    @property
    def features(self) -> str | None:
        """The feature set of an exported policy behind ``fn`` (None for any other callable)."""
        return None if self.source is None else self.source.features

    def trained_features(self) -> str | None:
        return self.features

    def outside_domain(self, params) -> str | None:
        return None if self.source is None else self.source.outside_domain(params)

    def action_count(self) -> int | None:
        return None if self.source is None else self.num_actions  # an export's own; a user's fn: any

    @classmethod
    def from_sb3(cls, model, deterministic: bool = True) -> "HostPolicy":
        """A Stable-Baselines3 model (anything with ``predict(obs, deterministic=...)``)."""
        if not callable(getattr(model, "predict", None)):
            raise TypeError(f"from_sb3 needs a model with predict(obs, deterministic=...), got {type(model).__name__}")
        return cls(
            fn=lambda obs: model.predict(obs, deterministic=deterministic)[0], name=f"{type(model).__name__}.predict"
        )

    def reads(self, observation):
        return observation if self.observation is None else self.observation

    def prepare(self, params, num_steps: int, *, episode=DEADLINE, observation=PAPER_OBSERVATION) -> "HostPolicy":
        return self.replace(observation=self.reads(observation))

    def _host_actions(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, np.float32)
        actions = np.zeros(obs.shape[0], np.int32)
        active = obs[:, 3] >= 1  # finished episodes (and the evaluator's padding) are not asked
        if active.any():
            try:
                actions[active] = _checked_actions(
                    self.fn(obs[active]), int(active.sum()), self.name, obs.shape[1], self.num_actions
                )
            except Exception as err:
                if self.failures.first is None:
                    self.failures.first = err
                raise
        return actions

    def failure(self) -> BaseException | None:
        """The first exception ``fn`` raised during a rollout (the evaluator reports it), then clears it."""
        err, self.failures.first = self.failures.first, None
        return err

    def act_batch(self, params, states, keys):
        obs = observe(params, states, self.reads(PAPER_OBSERVATION))
        return jax.pure_callback(self._host_actions, jax.ShapeDtypeStruct(states.temp_c.shape, jnp.int32), obs)

    def act(self, params, state, key):
        return act_one(self, params, state, None)
