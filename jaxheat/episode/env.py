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
A continuing task (``params.continuing``) has no deadline penalty and is truncated,
not terminated, at its horizon ``deadline_steps``; its heater cuts out at
``max_temp_c``; its reward adds ``-w_comfort * deficit - w_cold_l * cold litres -
w_legionella * overdue hours``.
With no draws a continuing day steps the temperature exactly as the deadline task.

The tank's physics is a plant model (:mod:`jaxheat.plants.base`, chosen by the params' class;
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
from jaxheat.plants.base import plant_for
from jaxheat.world.forecast import (
    BINS_PER_DAY,
    DAYS_PER_WEEK,
    HistoricalQuantile,
    clock_of,
    generator_prior,
    predict_from,
)

OBS_SIZE = 4  # [temp_c, target_c, ambient_c, steps_left]; plus 2 * params.forecast_steps with a forecast
DAY_S = 86400.0
WEEK_BINS = DAYS_PER_WEEK * BINS_PER_DAY  # the history a home keeps: a week of half hours
HISTORY_FORECASTER = HistoricalQuantile(quantile=0.5)  # "forecast" information: the median by weekday and half hour
HISTORY_DAY_BINS = BINS_PER_DAY  # the history observation's past: the last 24 h of half hours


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
    # What a controller in a home keeps of the draws (params.draw_information "history" or
    # "forecast"; {} under "oracle"): see init_history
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


def init_state(task: Task, params: HeaterParams | None = None) -> EnvState:
    """State at t = 0 for a (possibly batched) task, in the plant model of ``params``
    (:func:`jaxheat.plants.base.plant_for`; None: the lumped tank); no validation, jit-friendly. A
    task without draws (``draw_l`` None) gets a ``draw_l`` of no steps, ``[..., 0]``: the step
    then knows statically that there is nothing to mix in."""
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
        history=init_history(params, shape),
    )


def init_history(params: HeaterParams | None, shape) -> dict:
    """What a home's controller keeps of the draws, before it has seen any (``{}`` under
    ``draw_information = "oracle"``). An episode starts at midnight on a Monday; its history is

    * ``binned_l`` ``[..., 336]``: litres in each of the last 336 whole half hours, the
      half hour of absolute index b (from the start) in slot ``b mod 336``;
    * ``bin_l``: litres drawn so far in the half hour now under way;
    * ``forecaster``: the state of :data:`HISTORY_FORECASTER` (:mod:`jaxheat.world.forecast`).

    Before the start it is the documented prior: the generator's mean day
    (:func:`jaxheat.world.forecast.generator_prior`) on every day."""
    if params is None or params.draw_information == "oracle":
        return {}
    prior = jnp.asarray(generator_prior(), jnp.float32)
    grow = lambda x: jnp.broadcast_to(x, tuple(shape) + x.shape)  # noqa: E731
    return {
        "binned_l": grow(jnp.tile(prior, DAYS_PER_WEEK)),
        "bin_l": jnp.zeros(shape, jnp.float32),
        "forecaster": jax.tree.map(grow, HISTORY_FORECASTER.init(prior)),
    }


def _per_episode(fn, batch_shape, *args):
    """``fn`` of one episode mapped over the batch (leading axes ``batch_shape``) of ``args``."""
    size = int(np.prod(batch_shape, dtype=np.int64))
    flat = jax.tree.map(lambda x: jnp.reshape(x, (size,) + jnp.shape(x)[len(batch_shape) :]), args)
    out = jax.vmap(fn)(*flat)
    return jax.tree.map(lambda x: jnp.reshape(x, tuple(batch_shape) + jnp.shape(x)[1:]), out)


def _clock_bin(params: HeaterParams, time_step):
    """(absolute half hour since the start, its day of the week, its half hour of the day) of step t."""
    b = time_step // params.draw_bin_steps
    return (b, *clock_of(b))


def advance_history(params: HeaterParams, history: dict, time_step, draw_l, active) -> dict:
    """The history after step ``time_step`` drew ``draw_l`` litres: the litres join the half
    hour under way; when the step ends it, that half hour goes into its slot and the
    forecaster sees it."""
    if not history:
        return history
    bin_l = history["bin_l"] + jnp.where(active, draw_l, 0.0)
    closes = active & (jnp.mod(time_step + 1, params.draw_bin_steps) == 0)
    b, weekday, bin_ = _clock_bin(params, time_step)
    slot = jnp.mod(b, WEEK_BINS)
    binned = jnp.where(
        closes[..., None] & (jnp.arange(WEEK_BINS) == slot[..., None]), bin_l[..., None], history["binned_l"]
    )
    seen = _per_episode(HISTORY_FORECASTER.update, jnp.shape(time_step), history["forecaster"], weekday, bin_, bin_l)
    forecaster = jax.tree.map(lambda new, old: jnp.where(_along(closes, new), new, old), seen, history["forecaster"])
    return {"binned_l": binned, "bin_l": jnp.where(closes, 0.0, bin_l), "forecaster": forecaster}


def history_forecast(params: HeaterParams, state: EnvState) -> jax.Array:
    """The forecaster's litres for the next ``draw_forecast_bins`` half hours of the clock,
    from its history alone: the first is the half hour under way, less what it has drawn so
    far (at least 0), ``(..., bins)``."""
    _, weekday, bin_ = _clock_bin(params, state.time_step)
    predict = lambda f, day, half_hour: predict_from(  # noqa: E731
        HISTORY_FORECASTER, f, day, half_hour, params.draw_forecast_bins
    )
    ahead = _per_episode(predict, jnp.shape(state.time_step), state.history["forecaster"], weekday, bin_)
    first = jnp.maximum(ahead[..., 0] - state.history["bin_l"], 0.0)
    return jnp.concatenate([first[..., None], ahead[..., 1:]], axis=-1)


def history_window(params: HeaterParams, state: EnvState, start: int, num_bins: int) -> jax.Array:
    """Litres of the whole half hours ``b + start, ..., b + start + num_bins - 1``, oldest
    first (b: the half hour under way; ``-336 <= start <= -num_bins``, so all are past),
    ``(..., num_bins)``."""
    b = state.time_step // params.draw_bin_steps
    slots = jnp.mod(b[..., None] + start + jnp.arange(num_bins), WEEK_BINS)
    return jnp.take_along_axis(state.history["binned_l"], slots, axis=-1)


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


def signal_window(signal, time_step, num_steps: int):
    """``signal[..., t : t + num_steps]`` per episode, repeating the last value past the end."""
    t = jnp.clip(time_step[..., None] + jnp.arange(num_steps), 0, signal.shape[-1] - 1)
    return jnp.take_along_axis(jnp.broadcast_to(signal, t.shape[:-1] + signal.shape[-1:]), t, axis=-1)


def params_now(params: HeaterParams, state: EnvState) -> HeaterParams:
    """``params`` with the task's conditions at step t (``Task.ambient_c``, ``wetbulb_c``) in
    place of the fields of their names; ``params`` itself when the task carries none."""
    if not state.conditions:
        return params
    return params.replace(**{name: signal_at(values, state.time_step) for name, values in state.conditions.items()})


def draw_forecast(params: HeaterParams, state: EnvState) -> jax.Array:
    """Litres to be drawn in each of the next ``draw_forecast_bins`` bins of ``draw_bin_steps``
    steps from t on (0 past the episode's horizon), shape ``(..., bins)``."""
    bins, width = params.draw_forecast_bins, params.draw_bin_steps
    if state.draw_l.shape[-1] == 0:
        return jnp.zeros(state.temp_c.shape + (bins,), jnp.float32)
    t = state.time_step[..., None] + jnp.arange(bins * width)
    inside = t < state.deadline_steps[..., None]
    window = jnp.where(inside, signal_window(state.draw_l, state.time_step, bins * width), 0.0)
    return window.reshape(window.shape[:-1] + (bins, width)).sum(-1)


def observed_draw_forecast(params: HeaterParams, state: EnvState) -> jax.Array:
    """The draws ahead as the controller knows them: the task's own (:func:`draw_forecast`)
    under ``draw_information = "oracle"``, else the forecaster's from the history alone
    (:func:`history_forecast`)."""
    if params.draw_information == "oracle":
        return draw_forecast(params, state)
    _check_history(params, state)
    return history_forecast(params, state)


def _check_history(params: HeaterParams, state: EnvState) -> None:
    if not state.history:
        raise ValueError(
            f"HeaterParams.draw_information {params.draw_information!r} needs the state's history: start "
            f"the episode with jaxheat.reset(key, params, task) or init_state(task, params)"
        )


def observe(params: HeaterParams, state: EnvState) -> jax.Array:
    """Observation ``[T, T_target, Ta, D - t]`` as float32, shape ``(..., 4)``; then

    * with ``params.draw_forecast_bins = b > 0``: ``sin, cos(2 pi time of day)`` (the
      episode starts at midnight), the days since the last disinfection, and what the
      controller knows of the draws (``params.draw_information``):

      - ``"oracle"``: the litres to be drawn in each of the next b bins
        (:func:`draw_forecast`), ``3 + b`` more in all;
      - ``"forecast"``: the forecaster's litres for the next b half hours of the clock
        (:func:`history_forecast`), ``3 + b``;
      - ``"history"``: ``sin, cos(2 pi day of the week)`` (the episode starts on a
        Monday), the litres drawn so far in the half hour under way, in each of the last
        48 whole half hours (oldest first) and in the b half hours a week before the one
        under way and after it (:func:`history_window`): ``3 + 3 + 48 + b``;
    * with ``params.forecast_steps = k > 0``: ``price[t:t+k]`` and ``carbon[t:t+k]``
      (past the signal's end its last value repeats): ``2k`` more.
    """
    temp = state.temp_c
    ambient = jnp.broadcast_to(jnp.asarray(params_now(params, state).ambient_c, jnp.float32), jnp.shape(temp))
    steps_left = (state.deadline_steps - state.time_step).astype(jnp.float32)
    parts = [jnp.stack([temp, state.target_c, ambient, steps_left], axis=-1)]
    if params.draw_forecast_bins:
        phase = (2.0 * jnp.pi / DAY_S) * jnp.mod(state.time_step * params.dt_s, DAY_S)
        age_days = state.legionella_age_s / DAY_S
        parts.append(jnp.stack([jnp.sin(phase), jnp.cos(phase), age_days], axis=-1).astype(jnp.float32))
        if params.draw_information == "history":
            _check_history(params, state)
            week = (2.0 * jnp.pi / (DAYS_PER_WEEK * DAY_S)) * jnp.mod(
                state.time_step * params.dt_s, DAYS_PER_WEEK * DAY_S
            )
            parts += [
                jnp.stack([jnp.sin(week), jnp.cos(week), state.history["bin_l"]], axis=-1).astype(jnp.float32),
                history_window(params, state, -HISTORY_DAY_BINS, HISTORY_DAY_BINS),
                history_window(params, state, -WEEK_BINS, params.draw_forecast_bins),
            ]
        else:
            parts.append(observed_draw_forecast(params, state))
    k = params.forecast_steps
    if k:
        parts += [signal_window(state.price, state.time_step, k), signal_window(state.carbon, state.time_step, k)]
    return parts[0] if len(parts) == 1 else jnp.concatenate(parts, axis=-1)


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
        validate_draws(params, task)
        validate_conditions(params, task)
    state = init_state(task, params)
    return state, observe(params, state)


def step(
    params: HeaterParams, state: EnvState, action
) -> tuple[EnvState, jax.Array, jax.Array, jax.Array, dict[str, jax.Array]]:
    """Apply one action. Returns ``(state, obs, reward, terminated, info)``.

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
    if params.continuing:
        wants_on = wants_on & (state.temp_c < params.max_temp_c)
    has_draws = state.draw_l.shape[-1] > 0  # static: a task without draws steps as the paper's, op for op
    zero = jnp.zeros_like(state.temp_c)
    draw = jnp.where(active, signal_at(state.draw_l, state.time_step), 0.0) if has_draws else zero
    now = params_now(params, state)  # params itself when the task carries no conditions
    plant, out = model.step(now, state.plant, jnp.where(wants_on, action, 0), draw if has_draws else None)
    plant = jax.tree.map(lambda new, old: jnp.where(_along(active, new), new, old), plant, state.plant)
    temp = plant.temp_c
    time_step = state.time_step + active.astype(jnp.int32)
    ended = time_step >= state.deadline_steps
    terminated = ended & (not params.continuing)
    truncated = ended & bool(params.continuing)
    is_last = active & terminated
    terminal_penalty = jnp.where(is_last, reward_terms.deadline_penalty(params, state.target_c, temp, jnp), 0.0)
    # comfort: the draw is served at the temperature before the step
    deficit = draw * jnp.maximum(params.t_min_c - out.served_c, 0.0) if has_draws else zero
    cold = jnp.where(out.served_c < params.t_min_c, draw, 0.0) if has_draws else zero
    # legionella (continuing tasks): a hold of legionella_hold_s at >= legionella_c resets the age
    hot, age, overdue = state.hot_s, state.legionella_age_s, zero
    if params.continuing:
        dt = jnp.where(active, params.dt_s, 0.0)
        hot = jnp.where(temp >= params.legionella_c, state.hot_s + dt, jnp.where(active, 0.0, state.hot_s))
        age = jnp.where(hot >= params.legionella_hold_s, 0.0, state.legionella_age_s + dt)
        overdue = jnp.clip(age - params.legionella_period_s, 0.0, dt)
    price_now, carbon_now = signal_at(state.price, state.time_step), signal_at(state.carbon, state.time_step)
    if model.cost_by_step:  # static: the action picked the device, so the step prices itself
        reward = -model.heating_cost(now, state.plant, out, price_now, carbon_now) - terminal_penalty
    else:
        reward = -model.step_cost(now, state.plant, price_now, carbon_now) * out.duty - terminal_penalty
    if params.continuing:
        comfort, cold_litres, legionella = reward_terms.continuing_penalties(params, deficit, cold, overdue)
        reward = reward - comfort - cold_litres - legionella
    new_state = state.replace(
        plant=plant,
        time_step=time_step,
        last_action=jnp.where(active, (action != 0).astype(jnp.int32), state.last_action),
        legionella_age_s=age.astype(jnp.float32),
        hot_s=hot.astype(jnp.float32),
        history=advance_history(params, state.history, state.time_step, draw, active),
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
    return new_state, observe(params, new_state), reward.astype(jnp.float32), terminated, info
