"""Functional JAX core of the immersion-heater environment.

Source: "Deadline-Aware, Energy-Efficient Control of Domestic Immersion Hot Water
Heaters" (``shared/paper.tex``), with the episode semantics of ``DESIGN.md`` section 1:

    T[t+1] = T[t] + dt/(m*cp) * (eta*P[t] - hA*(T[t] - Ta))

A task (T0, target, D) takes exactly D actions; the D-th transition is terminal. The
reward of a transition is ``-alpha*eta*P*dt`` plus, on the terminal one,
``-beta*|target - T[D]|``. Stepping a finished episode is a no-op (zero reward, state
unchanged), so batches of different deadlines can be scanned to the longest one.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from jaxheat.params import HeaterParams, Task, TaskDistribution, as_task, validate_params

OBS_SIZE = 4  # [temp_c, target_c, ambient_c, steps_left]
NUM_ACTIONS = 2  # 0: off, 1: on at params.power_on_w


@struct.dataclass
class EnvState:
    """Everything needed to continue an episode (all array leaves)."""

    temp_c: Any  # float32 water temperature
    target_c: Any  # float32 target temperature at the deadline
    deadline_steps: Any  # int32 D
    time_step: Any  # int32 t, number of actions taken so far
    last_action: Any  # int32 previous action (the relay state), 0 at reset


def init_state(task: Task) -> EnvState:
    """State at t = 0 for a (possibly batched) task; no validation, jit-friendly."""
    t0 = jnp.asarray(task.t0_c, jnp.float32)
    return EnvState(
        temp_c=t0,
        target_c=jnp.broadcast_to(jnp.asarray(task.target_c, jnp.float32), t0.shape),
        deadline_steps=jnp.broadcast_to(jnp.asarray(task.deadline_steps, jnp.int32), t0.shape),
        time_step=jnp.zeros(t0.shape, jnp.int32),
        last_action=jnp.zeros(t0.shape, jnp.int32),
    )


def observe(params: HeaterParams, state: EnvState) -> jax.Array:
    """Observation ``[T, T_target, Ta, D - t]`` as float32, shape ``(..., 4)``."""
    temp = state.temp_c
    ambient = jnp.broadcast_to(jnp.asarray(params.ambient_c, jnp.float32), jnp.shape(temp))
    steps_left = (state.deadline_steps - state.time_step).astype(jnp.float32)
    return jnp.stack([temp, state.target_c, ambient, steps_left], axis=-1)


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
    step's delivered heat ``heat_wh`` and metered ``elec_wh``. Pure and jittable.
    """
    action = jnp.asarray(action, jnp.int32)
    active = state.time_step < state.deadline_steps
    on = ((action != 0) & active).astype(jnp.float32)
    temp = jnp.where(active, transition_temp(params, state.temp_c, on), state.temp_c)
    time_step = state.time_step + active.astype(jnp.int32)
    terminated = time_step >= state.deadline_steps
    is_last = active & terminated
    terminal_penalty = jnp.where(is_last, params.beta_per_c * jnp.abs(state.target_c - temp), 0.0)
    reward = (-params.step_energy_cost * on - terminal_penalty).astype(jnp.float32)
    new_state = EnvState(
        temp_c=temp.astype(jnp.float32),
        target_c=state.target_c,
        deadline_steps=state.deadline_steps,
        time_step=time_step,
        last_action=jnp.where(active, (action != 0).astype(jnp.int32), state.last_action),
    )
    info = {
        "heat_wh": (on * params.step_heat_wh).astype(jnp.float32),
        "elec_wh": (on * params.step_elec_wh).astype(jnp.float32),
    }
    return new_state, observe(params, new_state), reward, terminated, info
