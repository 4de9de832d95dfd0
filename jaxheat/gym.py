"""Thin Gymnasium adapters over the JAX core: one tank, and N tanks in one jitted call.

``import jaxheat`` registers ``gymnasium.make("jaxheat/ImmersionHeater-v0", **overrides)``,
where overrides are any :class:`HeaterParams` field (``mass_kg=80``) and any task field
(``t0_c``, ``target_c``, ``deadline_steps``); task fields left out are drawn from the
training distribution at every reset.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv

from jaxheat import ENV_ID
from jaxheat import env as core
from jaxheat.params import PARAM_FIELDS, TASK_FIELDS, HeaterParams, Task, TaskDistribution, validate_params, validate_task
from jaxheat.wrappers import auto_reset, start_auto_reset


def split_overrides(params: HeaterParams | None, overrides: dict[str, Any]) -> tuple[HeaterParams, dict]:
    """Apply keyword overrides to params; return (params, fixed task fields)."""
    unknown = set(overrides) - set(PARAM_FIELDS) - set(TASK_FIELDS)
    if unknown:
        raise TypeError(f"unknown keyword(s) {sorted(unknown)}; allowed: {PARAM_FIELDS + TASK_FIELDS}")
    params = params if params is not None else HeaterParams()
    params = params.replace(**{k: float(v) for k, v in overrides.items() if k in PARAM_FIELDS})
    validate_params(params)
    fixed = {k: v for k, v in overrides.items() if k in TASK_FIELDS and v is not None}
    if fixed:
        validate_task(Task(**{**dataclasses.asdict(Task()), **fixed}))
    return params, fixed


def observation_space(params: HeaterParams, distribution: TaskDistribution, fixed: dict, shape=()) -> spaces.Box:
    """Tight bounds: temperatures stay within [min(T0, Ta), max(T0, Ta) + D * heat_rise]."""
    t0 = (fixed["t0_c"],) * 2 if "t0_c" in fixed else distribution.t0_c
    target = (fixed["target_c"],) * 2 if "target_c" in fixed else distribution.target_c
    d_max = fixed.get("deadline_steps", distribution.deadline_steps[1])
    ambient = float(params.ambient_c)
    rise = float(params.heat_rise_c)
    low = np.array([min(t0[0], ambient) - 1.0, target[0], ambient, 0.0], np.float32)
    high = np.array([max(t0[1], ambient) + d_max * rise + 1.0, target[1], ambient, float(d_max)], np.float32)
    high = np.maximum(high, low + 1.0)  # a fixed task or ambient still gets a non-empty box
    return spaces.Box(np.broadcast_to(low, shape + (4,)), np.broadcast_to(high, shape + (4,)), dtype=np.float32)


def _draw_task(key, distribution: TaskDistribution, fixed: dict, shape) -> Task:
    task = distribution.sample(key, shape)
    return task.replace(**{k: jnp.full(shape, v, jnp.int32 if k == "deadline_steps" else jnp.float32) for k, v in fixed.items()})


def _check_actions(actions: np.ndarray) -> np.ndarray:
    actions = np.asarray(actions)
    if not np.all((actions == 0) | (actions == 1)):
        raise ValueError(f"action must be 0 (off) or 1 (on), got {actions!r}")
    return actions.astype(np.int32)


def _info(info: dict) -> dict:
    return {k: np.asarray(v) for k, v in info.items()}


class HeaterEnv(gym.Env):
    """Single tank over the jitted JAX ``step``; the JAX key lives on the host side."""

    metadata = {"render_modes": []}

    def __init__(self, params: HeaterParams | None = None, distribution: TaskDistribution = TaskDistribution(), **overrides):
        self.params, self._fixed = split_overrides(params, overrides)
        self.distribution = distribution
        self.observation_space = observation_space(self.params, distribution, self._fixed)
        self.action_space = spaces.Discrete(2)
        self._key = jax.random.key(0)
        self._state = None
        fixed, dist = self._fixed, distribution
        self._reset = jax.jit(lambda key, p: core.reset(key, p, _draw_task(key, dist, fixed, ())))
        self._step = jax.jit(core.step)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self._key = jax.random.key(seed)
        self._key, key = jax.random.split(self._key)
        self._state, obs = self._reset(key, self.params)
        obs = np.asarray(obs)
        self._steps_left = int(obs[3])  # tracked on the host: no device round trip per step
        return obs, {}

    def step(self, action):
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        if self._steps_left <= 0:
            raise RuntimeError("episode is over: call reset()")
        action = _check_actions(action)
        self._state, obs, reward, terminated, info = self._step(self.params, self._state, action)
        obs, reward, terminated, info = jax.device_get((obs, reward, terminated, info))
        self._steps_left -= 1
        return np.asarray(obs), float(reward), bool(terminated), False, _info(info)

    @property
    def state(self) -> core.EnvState:
        return self._state


class HeaterVectorEnv(VectorEnv):
    """N tanks stepped in one jitted call; finished tanks reset in the same step.

    The observation returned for a finished tank is its new episode's first one; the last
    observation of the finished episode is in ``infos["final_obs"]`` (mask ``"_final_obs"``).
    """

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, num_envs: int = 8, params: HeaterParams | None = None,
                 distribution: TaskDistribution = TaskDistribution(), **overrides):
        if int(num_envs) < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        self.num_envs = int(num_envs)
        self.params, self._fixed = split_overrides(params, overrides)
        self.distribution = distribution
        self.single_observation_space = observation_space(self.params, distribution, self._fixed)
        self.single_action_space = spaces.Discrete(2)
        self.observation_space = observation_space(self.params, distribution, self._fixed, (self.num_envs,))
        self.action_space = spaces.MultiDiscrete(np.full(self.num_envs, 2))
        self._key = jax.random.key(0)
        self._state = None
        n, fixed, dist = self.num_envs, self._fixed, distribution

        def reset_all(key, p):
            return core.reset(key, p, _draw_task(key, dist, fixed, (n,)))

        def step_all(p, state, actions):
            state, obs, reward, terminated, info = auto_reset(reset_all)(p, state, actions)
            info = {k: v for k, v in info.items() if k != "final_state"}
            return state, obs, reward, terminated, info

        self._reset_all = jax.jit(lambda key, p: start_auto_reset(reset_all, key, p))
        self._step_all = jax.jit(step_all)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self._key = jax.random.key(seed)
        self._key, key = jax.random.split(self._key)
        self._state, obs = self._reset_all(key, self.params)
        return np.asarray(obs), {}

    def step(self, actions):
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        actions = _check_actions(actions)
        if actions.shape != (self.num_envs,):
            raise ValueError(f"actions must have shape ({self.num_envs},), got {actions.shape}")
        self._state, obs, reward, terminated, info = self._step_all(self.params, self._state, actions)
        obs, reward, terminated, info = jax.device_get((obs, reward, terminated, info))
        final_obs = info.pop("final_obs")
        infos = _info(info)
        if terminated.any():
            infos["final_obs"], infos["_final_obs"] = np.asarray(final_obs), np.asarray(terminated)
        return (np.asarray(obs), np.asarray(reward), np.asarray(terminated),
                np.zeros(self.num_envs, bool), infos)
