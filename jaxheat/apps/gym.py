"""Thin Gymnasium adapters over the JAX core: one tank, and N tanks in one jitted call.

``import jaxheat`` registers ``gymnasium.make("jaxheat/ImmersionHeater-v0", **overrides)``,
where overrides are any :class:`HeaterParams` field (``mass_kg=80``) and any task field
(``t0_c``, ``target_c``, ``deadline_steps``, ``legionella_age_s``, and the per-step ``price``,
``carbon`` and ``draw_l``), and the specs ``episode=`` (:class:`jaxheat.EpisodeSpec`: a
deadline task or a continuing day) and ``observation=`` (:class:`jaxheat.ObservationSpec`:
prices and carbon ahead, draw bins and their information); task fields left out are drawn
from the training distribution at every reset.

``gymnasium.make("jaxheat/DailyHeater-v0")`` is the daily scenario (:mod:`jaxheat.scenarios.daily`):
the home tank run from midnight for a day of random draws, ``truncated`` (not terminated)
at midnight, with the time of day, the days since the last disinfection and 6 hours of
draws ahead in the observation.

Gymnasium's conventions hold: ``reset()`` without a seed draws fresh entropy (the first
time; later resets continue the env's own stream), ``reset(seed=s)`` repeats exactly,
``reset(options={"t0_c": 15.0, ...})`` fixes task fields for that reset (others are an
error), ``render_mode`` is ``None``, ``"ansi"`` (the trajectory table) or ``"rgb_array"``
(the trajectory figure). The vector env reports ``final_obs``/``final_info`` with their
``_``-masks. ``vectorization_mode="async"`` needs ``vector_kwargs={"context": "spawn"}``:
JAX cannot run in a process forked from one that has started it.
"""

from __future__ import annotations

import dataclasses
import os
from functools import partial
from typing import Any

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv

from jaxheat.core.io import trajectory_text
from jaxheat.core.params import MODE_FIELDS, PARAM_FIELDS, HeaterParams, mode_field_message, validate_params
from jaxheat.core.tasks import (
    CONDITION_FIELDS,
    SIGNAL_FIELDS,
    TASK_FIELDS,
    TankDistribution,
    Task,
    TaskDistribution,
    validate_draws,
    validate_task,
)
from jaxheat.episode import env as core
from jaxheat.episode.env import check_specs
from jaxheat.episode.specs import DEADLINE, EpisodeSpec, ObservationSpec
from jaxheat.episode.wrappers import EpisodeParamsState, auto_reset, start_auto_reset
from jaxheat.plants.base import actions_text, plant_for
from jaxheat.policy.features import tank_constants, tank_observation

# What a keyword or a reset option may fix: the task's fields and signals, but its conditions
# (Task.ambient_c, wetbulb_c), whose keyword names the params field of a constant ambient here.
OPTION_FIELDS = TASK_FIELDS + ("legionella_age_s",) + tuple(f for f in SIGNAL_FIELDS if f not in CONDITION_FIELDS)


def split_overrides(params: HeaterParams | None, overrides: dict[str, Any]) -> tuple[HeaterParams, dict]:
    """Apply keyword overrides to params; return (params, fixed task fields)."""
    moved = sorted(set(overrides) & set(MODE_FIELDS))
    if moved:
        raise TypeError(mode_field_message("the env", moved))
    allowed = PARAM_FIELDS + OPTION_FIELDS + ("episode", "observation")
    unknown = set(overrides) - set(allowed)
    if unknown:
        raise TypeError(f"unknown keyword(s) {sorted(unknown)}; allowed: {allowed}")
    params = params if params is not None else HeaterParams()
    params = params.replace(**{k: float(v) for k, v in overrides.items() if k in PARAM_FIELDS})
    validate_params(params)
    fixed = {k: v for k, v in overrides.items() if k in OPTION_FIELDS and v is not None}
    if fixed:
        validate_task(Task(**{**dataclasses.asdict(Task(deadline_steps=1)), **fixed}))
    return params, fixed


def _check_signals(fixed: dict, distribution: TaskDistribution, params: HeaterParams | None = None) -> dict:
    """Fixed signals must cover the longest deadline the env can have, and fixed draws must fit
    the tank of ``params`` (``ValueError`` names them)."""
    longest = int(np.max(fixed.get("deadline_steps", distribution.max_deadline)))
    task = Task(**{**{name: fixed[name] for name in SIGNAL_FIELDS if name in fixed}, "deadline_steps": longest})
    validate_task(task)
    if params is not None:
        validate_draws(params, task)
    return fixed


def _signal_bounds(
    observation: ObservationSpec, distribution: TaskDistribution, fixed: dict
) -> tuple[np.ndarray, np.ndarray]:
    """Bounds of the forecast part of the observation (``forecast_steps`` of price, then carbon)."""
    k = observation.forecast_steps
    bank = distribution.signals
    lows, highs = [], []
    for name in ("price", "carbon"):
        values = np.asarray(fixed[name] if name in fixed else (getattr(bank, name) if bank is not None else 0.0))
        lows.append(np.full(k, values.min(), np.float32))
        highs.append(np.full(k, values.max(), np.float32))
    return np.concatenate(lows), np.concatenate(highs)


def observation_space(
    params: HeaterParams,
    distribution: TaskDistribution,
    fixed: dict,
    shape=(),
    episode: EpisodeSpec = DEADLINE,
    observation: ObservationSpec = ObservationSpec(),
) -> spaces.Box:
    """Tight bounds: temperatures stay within [min(T0, Ta), max(T0, Ta) + D * heat_rise]; a
    forecast lies within the signals' range; the draws' columns as their information mode says."""
    t0 = (fixed["t0_c"],) * 2 if "t0_c" in fixed else distribution.t0_c
    target = (fixed["target_c"],) * 2 if "target_c" in fixed else distribution.target_c
    d_max = fixed.get("deadline_steps", distribution.deadline_steps[1])
    ambient = float(params.ambient_c)
    rise = float(params.heat_rise_c)
    low = np.array([min(t0[0], ambient) - 1.0, target[0], ambient, 0.0], np.float32)
    high = np.array([max(t0[1], ambient) + d_max * rise + 1.0, target[1], ambient, float(d_max)], np.float32)
    high = np.maximum(high, low + 1.0)  # a fixed task or ambient still gets a non-empty box
    if episode.continuing:  # the cut-out bounds the temperature, and draws cool towards the mains
        low[0] = min(low[0], float(params.mains_c) - 1.0)
        high[0] = max(t0[1], ambient, float(params.max_temp_c) + rise) + 1.0
    elif "draw_l" in fixed or distribution.draws is not None:
        low[0] = min(low[0], float(params.mains_c) - 1.0)
    if observation.draw_forecast_bins:  # sin, cos, days since disinfection, then the draws' columns
        litres_max = float(params.mass_kg) * observation.draw_bin_steps
        draws_low, draws_high = observation.information.bounds(observation, litres_max)
        low = np.concatenate([low, [-1.0, -1.0, 0.0], draws_low]).astype(np.float32)
        high = np.concatenate([high, [1.0, 1.0, 1000.0], draws_high]).astype(np.float32)
    if observation.forecast_steps:
        sig_low, sig_high = _signal_bounds(observation, distribution, fixed)
        low, high = np.concatenate([low, sig_low]), np.concatenate([high, np.maximum(sig_high, sig_low + 1e-6)])
    width = low.shape[0]
    return spaces.Box(np.broadcast_to(low, shape + (width,)), np.broadcast_to(high, shape + (width,)), dtype=np.float32)


def _tank_distribution(tanks, params: HeaterParams, observation: ObservationSpec) -> TankDistribution | None:
    """``tanks`` ("paper", "wide", a TankDistribution or None) as a distribution checked against
    ``params`` (which give dt, cp and the reward weights); None for the one tank ``params``."""
    if isinstance(tanks, str):
        from jaxheat import scenarios

        tanks = scenarios.tank_set(tanks).distribution(params)
    if tanks is not None and not isinstance(tanks, TankDistribution):
        raise TypeError(f"tanks must be 'paper', 'wide' or a jaxheat.TankDistribution, got {type(tanks).__name__}")
    if tanks is not None:
        tanks.check_base(params)
        if observation.width != 4:
            raise ValueError(
                "tanks= and an observation beyond [T, T_target, Ta, D - t] do not go together yet: the "
                "observation holds either the tank's constants or the forecasts"
            )
    return tanks


def tank_observation_space(
    tanks: TankDistribution,
    params: HeaterParams,
    distribution: TaskDistribution,
    fixed: dict,
    episode: EpisodeSpec = DEADLINE,
) -> spaces.Box:
    """Bounds of ``[T, T_target, Ta, D - t, loss_factor, heat_rise_c, step_cost_c]`` over every tank
    the distribution can draw (``params`` gives dt, cp and the reward weights)."""
    area = float(params.area_m2)
    extremes = [
        params.replace(mass_kg=m, h_w_per_m2_k=h / area, power_on_w=p, eta=e)
        for m in tanks.mass_kg
        for h in tanks.loss_w_per_k
        for p in tanks.power_on_w
        for e in tanks.eta
    ]
    consts = np.array([[float(c) for c in tank_constants(x)] for x in extremes])
    widest = max(extremes, key=lambda x: float(x.heat_rise_c))
    low_amb, high_amb = tanks.ambient_c
    box = observation_space(widest.replace(ambient_c=low_amb), distribution, fixed, episode=episode)
    box_hi = observation_space(widest.replace(ambient_c=high_amb), distribution, fixed, episode=episode)
    low = np.concatenate([np.minimum(box.low, box_hi.low), consts.min(0)]).astype(np.float32)
    high = np.concatenate([np.maximum(box.high, box_hi.high), consts.max(0)]).astype(np.float32)
    return spaces.Box(low, np.maximum(high, low + 1e-6), dtype=np.float32)


def _draw_task(key, distribution: TaskDistribution, fixed: dict, shape) -> Task:
    task = distribution.sample(key, shape)

    def fixed_leaf(name, value):
        value = jnp.asarray(value, jnp.int32 if name == "deadline_steps" else jnp.float32)
        if name in SIGNAL_FIELDS and value.ndim:
            return jnp.broadcast_to(value, shape + value.shape[-1:])
        return jnp.broadcast_to(value, shape)

    return task.replace(**{k: fixed_leaf(k, v) for k, v in fixed.items()})


def _reset_options(options: dict | None, fixed: dict, shape=()) -> dict:
    """Task fields for this reset: the env's fixed ones, updated by ``options`` (checked)."""
    if options is None:
        return dict(fixed)
    if not isinstance(options, dict):
        raise TypeError(f"reset options must be a dict of task fields {OPTION_FIELDS}, got {type(options).__name__}")
    unknown = set(options) - set(OPTION_FIELDS)
    if unknown:
        raise ValueError(f"unknown reset option(s) {sorted(unknown)}; allowed: task fields {list(OPTION_FIELDS)}")
    values = {k: np.asarray(v) for k, v in options.items()}
    for k, v in values.items():
        if k in SIGNAL_FIELDS:
            if v.ndim and v.shape[:-1] not in ((), shape):
                raise ValueError(
                    f"reset option {k} must be a scalar, a sequence over the steps or of shape "
                    f"{shape} + (steps,), got shape {v.shape}"
                )
        elif v.shape not in ((), shape):
            raise ValueError(f"reset option {k} must be a scalar or of shape {shape}, got shape {v.shape}")
    validate_task(Task(**{**dataclasses.asdict(Task(deadline_steps=1)), **values}))
    return {**fixed, **values}


_FORKED_AFTER_JAX = False


def _note_fork() -> None:
    global _FORKED_AFTER_JAX
    _FORKED_AFTER_JAX = True


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_note_fork)  # registered when this module (and so JAX) is loaded


def _refuse_forked() -> None:
    if _FORKED_AFTER_JAX:
        raise RuntimeError(
            "jaxheat envs cannot run in a process forked from one that has started JAX (it deadlocks). With "
            "gymnasium.make_vec(..., vectorization_mode='async') pass vector_kwargs={'context': 'spawn'}, or use "
            "vectorization_mode='vector_entry_point' (jaxheat.apps.gym.HeaterVectorEnv: all tanks in one jitted call)"
        )


def _check_actions(actions: np.ndarray, shape: tuple | None = None, num_actions: int = 2) -> np.ndarray:
    actions = np.asarray(actions)
    allowed = actions_text(num_actions)
    if shape == () and actions.shape != ():
        raise ValueError(
            f"action must be one int, {allowed} (the Discrete({num_actions}) space), got an array of "
            f"shape {actions.shape}"
        )
    if not np.all((actions >= 0) & (actions < num_actions) & (actions == np.round(actions))):
        raise ValueError(f"action must be {allowed}, got {actions!r}")
    return actions.astype(np.int32)


def _info(info: dict) -> dict:
    return {k: np.asarray(v) for k, v in info.items()}


RENDER_MODES = ("ansi", "rgb_array")


def _check_render_mode(render_mode) -> str | None:
    if render_mode is not None and render_mode not in RENDER_MODES:
        raise ValueError(f"render_mode must be None or one of {RENDER_MODES}, got {render_mode!r}")
    return render_mode


def _reset_key(key, seed, np_random: np.random.Generator) -> tuple[jax.Array, jax.Array]:
    """``(carried key, this reset's key)``: from ``seed`` if given; else the carried key, or at
    the first reset one drawn from the env's NumPy generator (fresh entropy unless seeded)."""
    if seed is not None:
        key = jax.random.key(int(seed))
    elif key is None:
        key = jax.random.key(int(np_random.integers(2**32, dtype=np.uint64)))
    return tuple(jax.random.split(key))


class HeaterEnv(gym.Env):
    """Single tank over the jitted JAX ``step``; the JAX key lives on the host side.

    The observation is ``[T, T_target, Ta, D - t]``, with ``forecast_steps=k`` followed by
    ``price[t:t+k]`` and ``carbon[t:t+k]``; ``price``/``carbon`` (per-step arrays) fix the
    task's signals, ``distribution=TaskDistribution(signals=bank)`` draws them per reset, and
    ``info`` reports each step's ``cost`` and ``carbon_g``. With ``tanks="wide"`` (or a
    :class:`jaxheat.TankDistribution`) every reset draws a tank, with ``params`` giving dt,
    cp and the reward weights, and the observation adds that tank's constants:
    ``[T, T_target, Ta, D - t, loss_factor, heat_rise_c, step_cost_c]`` (see
    :func:`jaxheat.policy.features.tank_constants`); ``info["params"]`` at reset holds its fields.
    """

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 4}

    def __init__(
        self,
        params: HeaterParams | None = None,
        distribution: TaskDistribution = TaskDistribution(),
        render_mode: str | None = None,
        tanks: "str | TankDistribution | None" = None,
        *,
        episode: EpisodeSpec = DEADLINE,
        observation: ObservationSpec = ObservationSpec(),
        **overrides,
    ):
        _refuse_forked()
        self.render_mode = _check_render_mode(render_mode)
        self.params, self._fixed = split_overrides(params, overrides)
        check_specs(self.params, episode, observation)
        self.episode, self.observation = episode, observation
        self.distribution = distribution
        _check_signals(self._fixed, distribution, self.params)
        self.tanks = tanks = _tank_distribution(tanks, self.params, observation)
        self._episode_params = self.params
        if tanks is None:
            self.observation_space = observation_space(
                self.params, distribution, self._fixed, episode=episode, observation=observation
            )
        else:
            self.observation_space = tank_observation_space(tanks, self.params, distribution, self._fixed, episode)
            self._draw_tank = jax.jit(lambda key, base: tanks.sample(key, (), base=base))
        self.action_space = spaces.Discrete(plant_for(self.params).num_actions)
        self._key = None  # set at the first reset: from its seed, or fresh entropy
        self._state = None
        self._history: list[tuple] = []  # (temp_c, action, reward) per step, for render()
        dist = distribution
        specs = dict(episode=episode, observation=observation)
        self._reset = jax.jit(lambda key, p, fixed: core.reset(key, p, _draw_task(key, dist, fixed, ()), **specs))
        self._step = jax.jit(partial(core.step, **specs))

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        fixed = _check_signals(_reset_options(options, self._fixed), self.distribution)
        self._key, key = _reset_key(self._key, seed, self.np_random)
        info = {}
        if self.tanks is not None:
            self._episode_params = self._draw_tank(jax.random.fold_in(key, 1), self.params)
            info["params"] = {name: float(getattr(self._episode_params, name)) for name in PARAM_FIELDS}
        _check_signals(fixed, self.distribution, self._episode_params)
        self._state, obs = self._reset(key, self._episode_params, fixed)
        obs = self._observation(obs)
        self._steps_left = int(obs[3])  # tracked on the host: no device round trip per step
        self._history = [(float(obs[0]), None, None)]
        return obs, info

    def _observation(self, obs) -> np.ndarray:
        if self.tanks is None:
            return np.asarray(obs)
        return tank_observation(np.asarray(obs), [float(c) for c in tank_constants(self._episode_params)])

    def step(self, action):
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        if self._steps_left <= 0:
            raise RuntimeError("episode is over: call reset()")
        action = _check_actions(action, (), self.action_space.n)
        self._state, obs, reward, terminated, info = self._step(self._episode_params, self._state, action)
        obs, reward, terminated, info = jax.device_get((obs, reward, terminated, info))
        self._steps_left -= 1
        if self.render_mode is not None:
            self._history.append((float(obs[0]), int(action), float(reward)))
        info = _info(info)
        truncated = bool(info.pop("truncated"))
        return self._observation(obs), float(reward), bool(terminated), truncated, info

    def render(self):
        """``"ansi"``: the episode so far as a table; ``"rgb_array"``: its figure (H x W x 3 uint8)."""
        if self.render_mode is None:
            return None
        if self._state is None:
            raise RuntimeError("call reset() before render()")
        target, deadline = float(self._state.target_c), int(self._state.deadline_steps)
        if self.render_mode == "ansi":
            # The table `jaxheat simulate` prints: each row the state, then the action taken in it.
            temps = [h[0] for h in self._history]
            acted = [h[1:] for h in self._history[1:]] + [(None, None)]
            rows = [
                dict(step=t, steps_left=deadline - t, temp_c=temp, action=a, reward=r)
                for t, (temp, (a, r)) in enumerate(zip(temps, acted))
            ]
            return trajectory_text(rows) + f"target {target:.1f} degC at step {deadline}\n"
        return _trajectory_image(self._history, target, deadline, float(self.params.dt_s))

    @property
    def episode_params(self) -> HeaterParams:
        """The tank of the current episode (``params`` itself unless ``tanks`` draws one per reset)."""
        return self._episode_params

    @property
    def state(self) -> core.EnvState:
        return self._state


def _trajectory_image(history, target_c: float, deadline: int, dt_s: float) -> np.ndarray:
    """The episode so far: temperature and relay against time, as an RGB array."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    minutes = np.arange(len(history)) * dt_s / 60.0
    fig = Figure(figsize=(6, 4), dpi=80)
    canvas = FigureCanvasAgg(fig)
    ax_t, ax_a = fig.subplots(2, 1, sharex=True, gridspec_kw=dict(height_ratios=[3, 1]))
    ax_t.plot(minutes, [h[0] for h in history], color="tab:blue")
    ax_t.axhline(target_c, color="green", ls="--", lw=1, label=f"target {target_c:.0f} °C")
    for ax in (ax_t, ax_a):
        ax.axvline(deadline * dt_s / 60.0, color="k", ls=":", lw=1)
        ax.set_xlim(0, deadline * dt_s / 60.0)
    ax_t.set_ylabel("water temperature (°C)")
    ax_t.legend(loc="upper left", fontsize=8)
    actions = [h[1] for h in history[1:]]
    if actions:
        ax_a.step(minutes[:-1], actions, where="post", color="tab:red")
    ax_a.set_ylim(-0.1, 1.1)
    ax_a.set_yticks([0, 1], ["off", "on"])
    ax_a.set_xlabel("time (min)")
    fig.tight_layout()
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()


def _scenario_parts(scenario: str, overrides: dict) -> dict:
    """The params, task distribution and specs of a registered scenario, unless ``overrides`` gives them."""
    from jaxheat import scenarios

    found = scenarios.make(scenario)
    return dict(
        params=overrides.pop("params", None) or found.params(),
        distribution=overrides.pop("distribution", None) or found.training_tasks(),
        episode=overrides.pop("episode", found.episode),
        observation=overrides.pop("observation", found.observation),
    )


def scenario_env(scenario: str, render_mode: str | None = None, **overrides) -> HeaterEnv:
    """A registered scenario's Gymnasium env (its id, e.g. ``jaxheat/DailyHeater-v0``): its
    params, specs and random training tasks; any keyword as for :class:`HeaterEnv` (``params=``,
    ``distribution=``, ``episode=`` and ``observation=`` replace the scenario's)."""
    return HeaterEnv(render_mode=render_mode, **_scenario_parts(scenario, overrides), **overrides)


def scenario_vector_env(scenario: str, num_envs: int = 8, **overrides) -> "HeaterVectorEnv":
    """The vector form of a scenario's env."""
    return HeaterVectorEnv(num_envs=num_envs, **_scenario_parts(scenario, overrides), **overrides)


class HeaterVectorEnv(VectorEnv):
    """N tanks stepped in one jitted call; finished tanks reset in the same step.

    The observation returned for a finished tank is its new episode's first one; the last
    observation of the finished episode is in ``infos["final_obs"]`` (mask ``"_final_obs"``).
    ``tanks`` as for :class:`HeaterEnv`: every new episode draws its own tank, and the
    observations add its constants (``episode_params`` holds the current tanks).
    """

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(
        self,
        num_envs: int = 8,
        params: HeaterParams | None = None,
        distribution: TaskDistribution = TaskDistribution(),
        render_mode: str | None = None,
        tanks: "str | TankDistribution | None" = None,
        *,
        episode: EpisodeSpec = DEADLINE,
        observation: ObservationSpec = ObservationSpec(),
        **overrides,
    ):
        _refuse_forked()
        if render_mode is not None:
            raise ValueError(
                f"HeaterVectorEnv has no render modes (got {render_mode!r}); render a single "
                f"jaxheat/ImmersionHeater-v0 with render_mode='ansi' or 'rgb_array'"
            )
        self.render_mode = None
        if int(num_envs) < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        self.num_envs = int(num_envs)
        self.params, self._fixed = split_overrides(params, overrides)
        check_specs(self.params, episode, observation)
        self.episode, self.observation = episode, observation
        self.distribution = distribution
        _check_signals(self._fixed, distribution, self.params)
        self.tanks = _tank_distribution(tanks, self.params, observation)
        if self.tanks is None:
            single = observation_space(self.params, distribution, self._fixed, episode=episode, observation=observation)
        else:
            single = tank_observation_space(self.tanks, self.params, distribution, self._fixed, episode)
        self.single_observation_space = single
        self.single_action_space = spaces.Discrete(plant_for(self.params).num_actions)
        self.observation_space = spaces.Box(
            np.broadcast_to(single.low, (self.num_envs,) + single.shape),
            np.broadcast_to(single.high, (self.num_envs,) + single.shape),
            dtype=np.float32,
        )
        self.action_space = spaces.MultiDiscrete(np.full(self.num_envs, self.single_action_space.n))
        self._key = None  # set at the first reset: from its seed, or fresh entropy
        self._state = None
        n, fixed, dist, tank_dist = self.num_envs, self._fixed, distribution, self.tanks
        specs = dict(episode=episode, observation=observation)

        def reset_with(fixed_now):
            if tank_dist is None:
                return lambda key, p: core.reset(key, p, _draw_task(key, dist, fixed_now, (n,)), **specs)

            def reset_tanks(key, p):
                tank = tank_dist.sample(jax.random.fold_in(key, 1), (n,), base=p)
                state, obs = core.reset(key, tank, _draw_task(key, dist, fixed_now, (n,)), **specs)
                return EpisodeParamsState(state, tank), tank_observation(obs, tank_constants(tank), xp=jnp)

            return reset_tanks

        def tank_step(p, state, actions):  # each env with its own tank; observations with its constants
            inner, obs, reward, terminated, info = core.step(state.params, state.env_state, actions, **specs)
            obs = tank_observation(obs, tank_constants(state.params), xp=jnp)
            return EpisodeParamsState(inner, state.params), obs, reward, terminated, info

        step_fn = partial(core.step, **specs) if tank_dist is None else tank_step

        def step_all(p, state, actions):
            state, obs, reward, terminated, info = auto_reset(reset_with(fixed), step_fn)(p, state, actions)
            info = {k: v for k, v in info.items() if k != "final_state"}
            return state, obs, reward, terminated, info

        # The first episodes take this reset's options; later ones (auto-reset) the env's own fixed fields.
        self._reset_all = jax.jit(lambda key, p, fixed_now: start_auto_reset(reset_with(fixed_now), key, p))
        self._step_all = jax.jit(step_all)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None and not isinstance(seed, (int, np.integer)):
            raise TypeError(f"seed must be an int or None (one seed for all {self.num_envs} tanks), got {seed!r}")
        smallest = self.params if self.tanks is None else self.params.replace(mass_kg=self.tanks.mass_kg[0])
        fixed = _check_signals(_reset_options(options, self._fixed, (self.num_envs,)), self.distribution, smallest)
        if seed is not None:
            self._np_random, self._np_random_seed = seeding.np_random(int(seed))
        self._key, key = _reset_key(self._key, seed, self.np_random)
        self._state, obs = self._reset_all(key, self.params, fixed)
        return np.asarray(obs), {}

    def step(self, actions):
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        actions = _check_actions(actions, None, self.single_action_space.n)
        if actions.shape != (self.num_envs,):
            raise ValueError(f"actions must have shape ({self.num_envs},), got {actions.shape}")
        self._state, obs, reward, terminated, info = self._step_all(self.params, self._state, actions)
        obs, reward, terminated, info = jax.device_get((obs, reward, terminated, info))
        final_obs = np.asarray(info.pop("final_obs"))
        terminated = np.asarray(terminated)
        truncated = np.asarray(info.pop("truncated"))
        ended = terminated | truncated
        # Gymnasium's SAME_STEP layout: a finished tank's step info moves to final_info and its
        # top-level entries (those of the new episode's reset, which has none) are masked off.
        step_info = _info(info)
        infos = {}
        for k, v in step_info.items():
            infos[k], infos["_" + k] = v, ~ended
        if ended.any():
            final = np.full(self.num_envs, None, dtype=object)
            for i in np.flatnonzero(ended):
                final[i] = final_obs[i]
            infos["final_obs"], infos["_final_obs"] = final, ended.copy()
            infos["final_info"] = {k2: v2 for k, v in step_info.items() for k2, v2 in ((k, v), ("_" + k, ended.copy()))}
            infos["_final_info"] = ended.copy()
        return np.asarray(obs), np.asarray(reward), terminated, truncated, infos

    @property
    def episode_params(self) -> HeaterParams:
        """Each env's tank now (``params`` itself unless ``tanks`` draws one per episode)."""
        if self.tanks is None or self._state is None:
            return self.params
        return self._state.env_state.params
