"""Any Python policy as a controller, scored by the same evaluator: ``HostPolicy``.

``HostPolicy(fn)`` wraps ``fn(observations) -> actions``, where observations are a NumPy
float32 array ``[B, 4]`` of ``[T, T_target, Ta, D - t]`` (the Gymnasium observation) and
actions are 0 (off) or 1 (on), one per row. Each step the evaluator hands the batch's
unfinished episodes to the host (``jax.pure_callback``), so ``fn`` may be anything: a
NumPy rule, a PyTorch network, ``NumpyPolicy.act``, or a Stable-Baselines3 model
(``HostPolicy.from_sb3(model)``, which calls ``model.predict(obs, deterministic=True)``).
"""

from __future__ import annotations

from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from jaxheat.controllers.base import ControllerBase, act_one
from jaxheat.env import observe

PROBE = np.array([[20.0, 60.0, 20.0, 60.0], [55.0, 60.0, 20.0, 5.0]], np.float32)


def _checked_actions(out, rows: int, name: str) -> np.ndarray:
    actions = np.asarray(out)
    if actions.shape not in ((rows,), (rows, 1)):
        raise ValueError(f"{name} must return one action per observation row: shape ({rows},) for "
                         f"observations of shape ({rows}, 4), got shape {actions.shape}")
    actions = actions.reshape(rows)
    if not np.all((actions == 0) | (actions == 1)):
        raise ValueError(f"{name} must return actions 0 (off) or 1 (on), got {np.unique(actions)[:5]}")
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
    stochastic = False  # fn gets no key; a random policy draws from its own generator
    per_params_prepare = False  # it sees each episode's observation, whatever its tank

    def __post_init__(self):
        if self.probed:  # JAX rebuilds the pytree while tracing: probe only when a user builds one
            return
        if not callable(self.fn):
            raise TypeError(f"HostPolicy needs a callable fn(observations [B, 4]) -> actions [B], got "
                            f"{type(self.fn).__name__}")
        # One probe call now, so a wrong signature or output fails here and not inside a JAX callback.
        _checked_actions(self.fn(PROBE.copy()), len(PROBE), self.name)
        object.__setattr__(self, "probed", True)

    @classmethod
    def from_sb3(cls, model, deterministic: bool = True) -> "HostPolicy":
        """A Stable-Baselines3 model (anything with ``predict(obs, deterministic=...)``)."""
        if not callable(getattr(model, "predict", None)):
            raise TypeError(f"from_sb3 needs a model with predict(obs, deterministic=...), got {type(model).__name__}")
        return cls(fn=lambda obs: model.predict(obs, deterministic=deterministic)[0], name=f"{type(model).__name__}.predict")

    def prepare(self, params, num_steps: int) -> "HostPolicy":
        return self

    def _host_actions(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, np.float32)
        actions = np.zeros(obs.shape[0], np.int32)
        active = obs[:, 3] >= 1  # finished episodes (and the evaluator's padding) are not asked
        if active.any():
            try:
                actions[active] = _checked_actions(self.fn(obs[active]), int(active.sum()), self.name)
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
        obs = observe(params, states)
        return jax.pure_callback(self._host_actions, jax.ShapeDtypeStruct(states.temp_c.shape, jnp.int32), obs)

    def act(self, params, state, key):
        return act_one(self, params, state, None)
