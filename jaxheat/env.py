"""Functional JAX core of the immersion-heater environment.

Source: "Deadline-Aware, Energy-Efficient Control of Domestic Immersion Hot Water
Heaters" (``shared/paper.tex``), with the episode semantics of ``DESIGN.md`` section 1:

    T[t+1] = T[t] + dt/(m*cp) * (eta*P[t] - hA*(T[t] - Ta))

A task (T0, target, D) takes exactly D actions; the D-th transition is terminal. The
reward of a transition (``DESIGN.md`` section 4) is

    -(w_energy*alpha*eta*P*dt + (w_cost*price[t] + w_carbon*carbon[t]) * E)

with ``E = P*dt/3.6e6`` kWh the step's metered energy (0 for an off-step), plus, on the
terminal one, ``-beta*|target - T[D]|``. The defaults (w_energy 1, the others 0, flat
signals) are the paper's reward. Stepping a finished episode is a no-op (zero reward,
state unchanged), so batches of different deadlines can be scanned to the longest one.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from jaxheat.params import HeaterParams, Task, TaskDistribution, as_task, validate_params

OBS_SIZE = 4  # [temp_c, target_c, ambient_c, steps_left]; plus 2 * params.forecast_steps with a forecast
NUM_ACTIONS = 2  # 0: off, 1: on at params.power_on_w


@struct.dataclass
class EnvState:
    """Everything needed to continue an episode (all array leaves)."""

    temp_c: Any  # float32 water temperature
    target_c: Any  # float32 target temperature at the deadline
    deadline_steps: Any  # int32 D
    time_step: Any  # int32 t, number of actions taken so far
    last_action: Any  # int32 previous action (the relay state), 0 at reset
    price: Any  # float32 [..., H] the task's price per kWh at every step (H = 1: flat)
    carbon: Any  # float32 [..., H] the task's gCO2 per kWh at every step


def _time_axis(signal, shape, horizon: int):
    """A signal as float32 of shape ``shape + (horizon,)`` (a scalar is flat over time)."""
    signal = jnp.asarray(signal, jnp.float32)
    signal = signal[..., None] if signal.ndim == 0 else signal
    return jnp.broadcast_to(signal, shape + (horizon,))


def init_state(task: Task) -> EnvState:
    """State at t = 0 for a (possibly batched) task; no validation, jit-friendly."""
    signals = [jnp.asarray(0.0 if getattr(task, name) is None else getattr(task, name)) for name in ("price", "carbon")]
    shape = jnp.broadcast_shapes(jnp.shape(task.t0_c), jnp.shape(task.target_c), jnp.shape(task.deadline_steps),
                                 *(s.shape[:-1] for s in signals if s.ndim))
    horizon = max([1] + [s.shape[-1] for s in signals if s.ndim])
    t0 = jnp.broadcast_to(jnp.asarray(task.t0_c, jnp.float32), shape)
    return EnvState(
        temp_c=t0,
        target_c=jnp.broadcast_to(jnp.asarray(task.target_c, jnp.float32), shape),
        deadline_steps=jnp.broadcast_to(jnp.asarray(task.deadline_steps, jnp.int32), shape),
        time_step=jnp.zeros(shape, jnp.int32),
        last_action=jnp.zeros(shape, jnp.int32),
        price=_time_axis(signals[0], shape, horizon),
        carbon=_time_axis(signals[1], shape, horizon),
    )


def signal_at(signal, time_step):
    """``signal[..., t]`` per episode, with t clipped to the last step of the signal."""
    if signal.shape[-1] == 1:
        return signal[..., 0]
    t = jnp.clip(time_step, 0, signal.shape[-1] - 1)
    return jnp.take_along_axis(signal, t[..., None], axis=-1)[..., 0]


def signal_window(signal, time_step, num_steps: int):
    """``signal[..., t : t + num_steps]`` per episode, repeating the last value past the end."""
    t = jnp.clip(time_step[..., None] + jnp.arange(num_steps), 0, signal.shape[-1] - 1)
    return jnp.take_along_axis(jnp.broadcast_to(signal, t.shape[:-1] + signal.shape[-1:]), t, axis=-1)


def observe(params: HeaterParams, state: EnvState) -> jax.Array:
    """Observation ``[T, T_target, Ta, D - t]`` as float32, shape ``(..., 4)``; with
    ``params.forecast_steps = k > 0`` also ``price[t:t+k]`` and ``carbon[t:t+k]``
    (shape ``(..., 4 + 2k)``; past the signal's end its last value repeats)."""
    temp = state.temp_c
    ambient = jnp.broadcast_to(jnp.asarray(params.ambient_c, jnp.float32), jnp.shape(temp))
    steps_left = (state.deadline_steps - state.time_step).astype(jnp.float32)
    obs = jnp.stack([temp, state.target_c, ambient, steps_left], axis=-1)
    k = params.forecast_steps
    if k == 0:
        return obs
    return jnp.concatenate([obs, signal_window(state.price, state.time_step, k),
                            signal_window(state.carbon, state.time_step, k)], axis=-1)


def step_signal_cost(params: HeaterParams, state: EnvState):
    """Reward weight of the signals for one on-step now: (w_cost*price[t] + w_carbon*carbon[t]) * E."""
    return (params.w_cost * signal_at(state.price, state.time_step)
            + params.w_carbon * signal_at(state.carbon, state.time_step)) * params.step_kwh


def reset(
    key: jax.Array,
    params: HeaterParams,
    task: Task | None = None,
    distribution: TaskDistribution = TaskDistribution(),
) -> tuple[EnvState, jax.Array]:
    """Start an episode: the given task, or one drawn from ``distribution`` with ``key``.

    Params and task are validated here when they are concrete (outside jit).
    """
    validate_params(params)
    if task is None:
        task = distribution.sample(key)
    else:
        task = as_task(task)
    state = init_state(task)
    return state, observe(params, state)


def transition_temp(params: HeaterParams, temp_c, on) -> jax.Array:
    """One forward-Euler step of the lumped tank; ``on`` is 0/1 (float)."""
    dt = params.dt_s / (params.mass_kg * params.cp_j_per_kg_k)
    loss_w = params.h_w_per_m2_k * params.area_m2 * (temp_c - params.ambient_c)
    return temp_c + dt * (params.eta * params.power_on_w * on - loss_w)


def step(
    params: HeaterParams, state: EnvState, action
) -> tuple[EnvState, jax.Array, jax.Array, jax.Array, dict[str, jax.Array]]:
    """Apply one action. Returns ``(state, obs, reward, terminated, info)``.

    ``action`` is 0 (off) or 1 (on); any nonzero value counts as on. ``info`` holds the
    step's delivered heat ``heat_wh``, metered ``elec_wh``, its ``cost`` (currency) and
    ``carbon_g`` at the task's signals. Pure and jittable.
    """
    action = jnp.asarray(action, jnp.int32)
    active = state.time_step < state.deadline_steps
    on = ((action != 0) & active).astype(jnp.float32)
    temp = jnp.where(active, transition_temp(params, state.temp_c, on), state.temp_c)
    time_step = state.time_step + active.astype(jnp.int32)
    terminated = time_step >= state.deadline_steps
    is_last = active & terminated
    terminal_penalty = jnp.where(is_last, params.beta_per_c * jnp.abs(state.target_c - temp), 0.0)
    step_cost = params.w_energy * params.step_energy_cost + step_signal_cost(params, state)
    reward = (-step_cost * on - terminal_penalty).astype(jnp.float32)
    new_state = state.replace(
        temp_c=temp.astype(jnp.float32),
        time_step=time_step,
        last_action=jnp.where(active, (action != 0).astype(jnp.int32), state.last_action),
    )
    kwh = on * params.step_kwh
    info = {
        "heat_wh": (on * params.step_heat_wh).astype(jnp.float32),
        "elec_wh": (on * params.step_elec_wh).astype(jnp.float32),
        "cost": (kwh * signal_at(state.price, state.time_step)).astype(jnp.float32),
        "carbon_g": (kwh * signal_at(state.carbon, state.time_step)).astype(jnp.float32),
    }
    return new_state, observe(params, new_state), reward, terminated, info
