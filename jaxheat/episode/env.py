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

Hot-water draws (``Task.draw_l[t]`` litres in step t) act after heating and losses:

    T' = T1 - (V/m) * (T1 - T_mains),   T1 the Euler step above, V = draw_l[t]

and are served at the temperature before the step, T[t]: ``V * max(0, t_min - T[t])`` is
the step's degree-litre deficit, ``V`` counts as cold litres when ``T[t] < t_min``. The
tank disinfects when it has stayed at ``T >= legionella_c`` for ``legionella_hold_s``;
the time since then is ``legionella_age_s``, overdue beyond ``legionella_period_s``.
A continuing task (``episode=CONTINUING``, :class:`jaxheat.episode.specs.EpisodeSpec`) has no
deadline penalty and is truncated, not terminated, at its horizon ``deadline_steps``; its
heater cuts out at ``max_temp_c``; its reward adds ``-w_comfort * deficit - w_cold_l * cold litres -
w_legionella * overdue hours``.
With no draws a continuing day steps the temperature exactly as the deadline task.

How the episode runs and what its observation shows are static specs (``episode=``,
``observation=``; :mod:`jaxheat.episode.specs`), the params hold the physics and the reward's
weights. The tank's physics is a plant model (:mod:`jaxheat.plants.base`, chosen by the params' class;
the lumped tank above for :class:`HeaterParams`): this module keeps the episode around it
(time, deadline, truncation, cut-out, signals and the reward's terms) for any model.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from jaxheat.core import reward as reward_terms
from jaxheat.core.params import HeaterParams, validate_params
from jaxheat.core.tasks import Task, TaskDistribution, as_task, task_conditions, validate_conditions, validate_draws
from jaxheat.episode.information import DAY_S, signal_window
from jaxheat.episode.past import PastDraws
from jaxheat.episode.specs import DEADLINE, EpisodeSpec, ObservationSpec
from jaxheat.plants.base import plant_for

PAPER_OBSERVATION = ObservationSpec()  # [T, T_target, Ta, D - t]


@struct.dataclass
class EnvState:
    """Everything needed to continue an episode (all array leaves)."""

    plant: Any  # the plant model's state (jaxheat.plants.base); its temp_c is the tank's temperature
    target_c: Any  # float32 target temperature at the deadline
    deadline_steps: Any  # int32 D
    time_step: Any  # int32 t, number of actions taken so far
    last_action: Any  # int32 previous action (the relay state), 0 at reset
    price: Any  # float32 [..., H] the task's price per kWh at every step (H = 1: flat)
    carbon: Any  # float32 [..., H] the task's gCO2 per kWh at every step
    draw_l: Any  # float32 [..., H] the task's litres drawn at every step (H = 0: no draws)
    legionella_age_s: Any  # float32 time since the tank last disinfected
    hot_s: Any  # float32 time the tank has stayed at >= legionella_c so far
    # float32 [..., H] per condition the task carries (Task.ambient_c, Task.wetbulb_c): the
    # params field of that name at every step; {} (the default) when it carries none
    conditions: Any = struct.field(default_factory=dict)
    # What a controller in a home keeps of the draws: the past (PastDraws) when the observation's
    # information mode keeps it (history, forecast), else {} (the oracle keeps nothing)
    history: Any = struct.field(default_factory=dict)

    @property
    def temp_c(self):
        """The temperature the plant shows its sensor: what the observation and the deadline read."""
        return self.plant.temp_c


def _time_axis(signal, shape, horizon: int):
    """A signal as float32 of shape ``shape + (horizon,)`` (a scalar is flat over time)."""
    signal = jnp.asarray(signal, jnp.float32)
    signal = signal[..., None] if signal.ndim == 0 else signal
    return jnp.broadcast_to(signal, shape + (horizon,))


def init_state(
    task: Task, params: HeaterParams | None = None, *, observation: ObservationSpec = PAPER_OBSERVATION
) -> EnvState:
    """State at t = 0 for a (possibly batched) task, in the plant model of ``params``
    (:func:`jaxheat.plants.base.plant_for`; None: the lumped tank); no validation, jit-friendly. A
    task without draws (``draw_l`` None) gets a ``draw_l`` of no steps, ``[..., 0]``: the step
    then knows statically that there is nothing to mix in. It keeps the past draws
    (:class:`PastDraws`) when ``observation``'s information mode needs them."""
    signals = [
        jnp.asarray(0.0 if getattr(task, name) is None else getattr(task, name))
        for name in ("price", "carbon", "draw_l")
    ]
    conditions = {name: jnp.asarray(getattr(task, name), jnp.float32) for name in task_conditions(task)}
    age = jnp.asarray(0.0 if task.legionella_age_s is None else task.legionella_age_s, jnp.float32)
    shape = jnp.broadcast_shapes(
        jnp.shape(task.t0_c),
        jnp.shape(task.target_c),
        jnp.shape(task.deadline_steps),
        age.shape,
        *(s.shape[:-1] for s in signals if s.ndim),
        *(c.shape[:-1] for c in conditions.values() if c.ndim),
    )
    horizon = max([1] + [s.shape[-1] for s in signals if s.ndim])
    t0 = jnp.broadcast_to(jnp.asarray(task.t0_c, jnp.float32), shape)
    return EnvState(
        plant=plant_for(HeaterParams() if params is None else params).init(params, t0),
        target_c=jnp.broadcast_to(jnp.asarray(task.target_c, jnp.float32), shape),
        deadline_steps=jnp.broadcast_to(jnp.asarray(task.deadline_steps, jnp.int32), shape),
        time_step=jnp.zeros(shape, jnp.int32),
        last_action=jnp.zeros(shape, jnp.int32),
        price=_time_axis(signals[0], shape, horizon),
        carbon=_time_axis(signals[1], shape, horizon),
        draw_l=(
            jnp.zeros(shape + (0,), jnp.float32)
            if task.draw_l is None
            else _time_axis(signals[2], shape, signals[2].shape[-1] if signals[2].ndim else horizon)
        ),
        legionella_age_s=jnp.broadcast_to(age, shape),
        hot_s=jnp.zeros(shape, jnp.float32),
        conditions={name: _time_axis(c, shape, c.shape[-1] if c.ndim else 1) for name, c in conditions.items()},
        history=init_history(observation, shape),
    )


def init_history(observation: ObservationSpec, shape) -> Any:
    """What a controller keeps of the draws before it has seen any: the prior past
    (:meth:`PastDraws.start`, in half hours of ``observation.draw_bin_steps`` steps) when the
    information mode keeps the past, else ``{}``."""
    if not observation.information.keeps_past:
        return {}
    return PastDraws.start(shape, observation.draw_bin_steps)


def upgrade_state_dict(saved):
    """A saved state dict (``flax.serialization.to_state_dict``) in today's layout, so the
    checkpoints of earlier runs resume: an ``EnvState`` of before the plant models (a
    ``temp_c`` field, no ``plant``) gets its plant, one of before the history an empty one, and a ``TallyState`` without the heat and
    energy totals gets them at 0 (in-flight episodes' totals then start at the resume)."""
    if not isinstance(saved, dict):
        return saved
    saved = {name: upgrade_state_dict(value) for name, value in saved.items()}
    if "temp_c" in saved and "plant" not in saved and "time_step" in saved and "deadline_steps" in saved:
        saved["plant"] = {"temp_c": saved.pop("temp_c")}
    if "plant" in saved and "time_step" in saved and "hot_s" in saved:  # an EnvState of before the conditions
        saved.setdefault("conditions", {})
        saved.setdefault("history", {})  # and before the history (a run on the oracle keeps none)
    if "on_steps" in saved and "episode_return" in saved:  # a TallyState: totals added since start at 0
        for name in ("heat_wh", "elec_wh", "peak_elec_wh"):
            saved.setdefault(name, np.zeros_like(saved["episode_return"]))
    return saved


def _along(mask, leaf):
    """``mask`` (the batch's shape) with trailing axes for a leaf that has more (a tank's nodes)."""
    return mask.reshape(mask.shape + (1,) * (jnp.ndim(leaf) - mask.ndim))


def signal_at(signal, time_step):
    """``signal[..., t]`` per episode, with t clipped to the last step of the signal."""
    if signal.shape[-1] == 1:
        return signal[..., 0]
    t = jnp.clip(time_step, 0, signal.shape[-1] - 1)
    return jnp.take_along_axis(signal, t[..., None], axis=-1)[..., 0]


def params_now(params: HeaterParams, state: EnvState) -> HeaterParams:
    """``params`` with the task's conditions at step t (``Task.ambient_c``, ``wetbulb_c``) in
    place of the fields of their names; ``params`` itself when the task carries none."""
    if not state.conditions:
        return params
    return params.replace(**{name: signal_at(values, state.time_step) for name, values in state.conditions.items()})


def observe(params: HeaterParams, state: EnvState, observation: ObservationSpec = PAPER_OBSERVATION) -> jax.Array:
    """Observation ``[T, T_target, Ta, D - t]`` as float32, shape ``(..., 4)``; then, as
    ``observation`` (:class:`jaxheat.episode.specs.ObservationSpec`) says:

    * with ``draw_forecast_bins = b > 0``: ``sin, cos(2 pi time of day)`` (the episode starts
      at midnight), the days since the last disinfection, and what its information mode
      tells of the draws (:mod:`jaxheat.episode.information`):

      - oracle: the litres to be drawn in each of the next b bins, ``3 + b`` more in all;
      - forecast: the forecaster's litres for the next b half hours of the clock, ``3 + b``;
      - history: ``sin, cos(2 pi day of the week)`` (the episode starts on a Monday), the
        litres drawn so far in the half hour under way, in each of the last 48 whole half
        hours (oldest first) and in the b half hours a week before the one under way and
        after it: ``3 + 3 + 48 + b``;
    * with ``forecast_steps = k > 0``: ``price[t:t+k]`` and ``carbon[t:t+k]`` (past the
      signal's end its last value repeats): ``2k`` more.
    """
    temp = state.temp_c
    ambient = jnp.broadcast_to(jnp.asarray(params_now(params, state).ambient_c, jnp.float32), jnp.shape(temp))
    steps_left = (state.deadline_steps - state.time_step).astype(jnp.float32)
    parts = [jnp.stack([temp, state.target_c, ambient, steps_left], axis=-1)]
    if observation.draw_forecast_bins:
        phase = (2.0 * jnp.pi / DAY_S) * jnp.mod(state.time_step * params.dt_s, DAY_S)
        age_days = state.legionella_age_s / DAY_S
        parts.append(jnp.stack([jnp.sin(phase), jnp.cos(phase), age_days], axis=-1).astype(jnp.float32))
        parts += observation.information.observe(params, observation, state)
    k = observation.forecast_steps
    if k:
        parts += [signal_window(state.price, state.time_step, k), signal_window(state.carbon, state.time_step, k)]
    return parts[0] if len(parts) == 1 else jnp.concatenate(parts, axis=-1)


def check_specs(params: HeaterParams, episode: EpisodeSpec, observation: ObservationSpec) -> None:
    """``TypeError`` unless the specs are specs, ``ValueError`` when ``observation`` cannot be
    shown on ``episode`` with these params (a past-only mode needs a continuing day kept in
    half hours). Checks nothing of traced params beyond the specs' types."""
    if not isinstance(episode, EpisodeSpec):
        raise TypeError(f"episode must be a jaxheat.EpisodeSpec (DEADLINE or CONTINUING), got {episode!r}")
    if not isinstance(observation, ObservationSpec):
        raise TypeError(f"observation must be a jaxheat.ObservationSpec, got {observation!r}")
    observation.check(episode, None if isinstance(params.dt_s, jax.core.Tracer) else params.dt_s)


def reset(
    key: jax.Array,
    params: HeaterParams,
    task: Task | None = None,
    distribution: TaskDistribution = TaskDistribution(),
    *,
    episode: EpisodeSpec = DEADLINE,
    observation: ObservationSpec = PAPER_OBSERVATION,
) -> tuple[EnvState, jax.Array]:
    """Start an episode: the given task, or one drawn from ``distribution`` with ``key``. The
    specs (static) say how it runs and what it shows: step it with the same ones.

    Params, task and specs are checked here when they are concrete (outside jit).
    """
    validate_params(params)
    check_specs(params, episode, observation)
    if task is None:
        task = distribution.sample(key)
    else:
        task = as_task(task)
        validate_draws(params, task)
        validate_conditions(params, task)
    state = init_state(task, params, observation=observation)
    return state, observe(params, state, observation)


def step(
    params: HeaterParams,
    state: EnvState,
    action,
    *,
    episode: EpisodeSpec = DEADLINE,
    observation: ObservationSpec = PAPER_OBSERVATION,
) -> tuple[EnvState, jax.Array, jax.Array, jax.Array, dict[str, jax.Array]]:
    """Apply one action. Returns ``(state, obs, reward, terminated, info)``, with ``episode``
    and ``observation`` the episode's static specs (:func:`reset`'s).

    ``action`` is 0 (off) or 1 (on); any nonzero value counts as on (a continuing task's
    cut-out ignores it at ``T >= max_temp_c``). ``info`` holds the step's delivered heat
    ``heat_wh``, metered ``elec_wh``, its ``cost`` (currency) and ``carbon_g`` at the task's
    signals, the litres drawn ``draw_l``, the temperature they were served at ``served_c``
    (the tank's outlet), served cold ``cold_l`` and the ``deficit_cl``
    (degree-litres below ``t_min_c``), ``overdue_s`` (time past the legionella period) and
    ``truncated`` (a continuing task reached its horizon). Pure and jittable.
    """
    model = plant_for(params)
    action = jnp.asarray(action, jnp.int32)
    batch = jnp.shape(state.time_step)
    if action.shape != () and jnp.broadcast_shapes(action.shape, batch) != batch:  # static: checked while tracing
        raise ValueError(
            f"action must be one per episode, of the state's batch shape {batch} (or a scalar for all), "
            f"got shape {action.shape}"
        )
    active = state.time_step < state.deadline_steps
    wants_on = (action != 0) & active
    wants_on = wants_on & episode.may_heat(params, state.temp_c)  # the cut-out of a continuing task
    has_draws = state.draw_l.shape[-1] > 0  # static: a task without draws steps as the paper's, op for op
    zero = jnp.zeros_like(state.temp_c)
    draw = jnp.where(active, signal_at(state.draw_l, state.time_step), 0.0) if has_draws else zero
    now = params_now(params, state)  # params itself when the task carries no conditions
    plant, out = model.step(now, state.plant, jnp.where(wants_on, action, 0), draw if has_draws else None)
    plant = jax.tree.map(lambda new, old: jnp.where(_along(active, new), new, old), plant, state.plant)
    temp = plant.temp_c
    time_step = state.time_step + active.astype(jnp.int32)
    ended = time_step >= state.deadline_steps
    terminated = ended & (not episode.continuing)
    truncated = ended & bool(episode.continuing)
    is_last = active & terminated
    terminal_penalty = jnp.where(is_last, reward_terms.deadline_penalty(params, state.target_c, temp, jnp), 0.0)
    # comfort: the draw is served at the temperature before the step
    deficit, cold = reward_terms.draw_comfort(params, draw, out.served_c, jnp) if has_draws else (zero, zero)
    # legionella (continuing tasks): a hold of legionella_hold_s at >= legionella_c resets the age
    hot, age, overdue = state.hot_s, state.legionella_age_s, zero
    if episode.continuing:
        dt = jnp.where(active, params.dt_s, 0.0)
        hot = jnp.where(temp >= params.legionella_c, state.hot_s + dt, jnp.where(active, 0.0, state.hot_s))
        age = jnp.where(hot >= params.legionella_hold_s, 0.0, state.legionella_age_s + dt)
        overdue = jnp.clip(age - params.legionella_period_s, 0.0, dt)
    price_now, carbon_now = signal_at(state.price, state.time_step), signal_at(state.carbon, state.time_step)
    if model.cost_by_step:  # static: the action picked the device, so the step prices itself
        reward = -model.heating_cost(now, state.plant, out, price_now, carbon_now) - terminal_penalty
    else:
        reward = -model.step_cost(now, state.plant, price_now, carbon_now) * out.duty - terminal_penalty
    if episode.continuing:
        comfort, cold_litres, legionella = reward_terms.continuing_penalties(params, deficit, cold, overdue)
        reward = reward - comfort - cold_litres - legionella
    new_state = state.replace(
        plant=plant,
        time_step=time_step,
        last_action=jnp.where(active, (action != 0).astype(jnp.int32), state.last_action),
        legionella_age_s=age.astype(jnp.float32),
        hot_s=hot.astype(jnp.float32),
        history=state.history.advanced(state.time_step, draw, active)
        if isinstance(state.history, PastDraws)
        else state.history,
    )
    kwh = out.elec_kwh
    f32 = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
    info = {
        "heat_wh": out.heat_wh,
        "elec_wh": out.elec_wh,
        "cost": f32(kwh * signal_at(state.price, state.time_step)),
        "carbon_g": f32(kwh * signal_at(state.carbon, state.time_step)),
        "draw_l": f32(draw),
        "served_c": f32(out.served_c),
        "cold_l": f32(cold),
        "deficit_cl": f32(deficit),
        "overdue_s": f32(overdue),
        "truncated": truncated,
    }
    return new_state, observe(params, new_state, observation), reward.astype(jnp.float32), terminated, info
