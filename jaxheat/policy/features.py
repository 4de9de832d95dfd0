"""Network inputs of the PPO policy, computed from the observation (NumPy or JAX).

The observation is ``[T, T_target, Ta, D - t]``. Besides the four normalised values, the
``"physics"`` inputs give the network the quantity the task turns on: how many steps of
full power, ending at the deadline, would bring the tank from ``T`` to the target,

    n = log(1 - u*(1-g)) / log(g),   u = ((T_target - Ta) - g^s (T - Ta)) / q,

with ``g = 1 - loss_factor`` and ``q = heat_rise_c`` of the tank the policy was trained on
(``n = u`` without losses; ``n < 0`` when the tank will end above the target unheated).
The inputs are ``n/10``, the slack ``(s - n)/10`` and the phase ``sin, cos(2 pi n)``: the
fractional part of ``n`` is what decides whether the last on-step overshoots, and so
where the optimum puts its early short pulses. With these inputs PPO learns those pulses;
on the raw observation alone it stops at the "heat as late as possible" block (see the
README's PPO section for the measured difference).

The ``"tank"`` inputs serve any tank: the same physics inputs, computed with the
episode's own ``loss_factor`` and ``heat_rise_c``, with ``n`` clipped to ``[-20, s + 20]``
(beyond, the target is out of reach or far below), plus the constants themselves
(``log10(loss_factor)``, ``log(heat_rise_c)``) and what an on-step is worth: with
``c = step_cost_c`` (the reward cost of an on-step in degC of terminal error), an on-step
j steps before the deadline pays while ``q g^j > c``, so the inputs add
``w = log(q / c)`` and ``(s - w / -log(g)) / 10`` (where a target out of reach starts to
be heated). The network reads ``[T, T_target, Ta, D - t, loss_factor, heat_rise_c,
step_cost_c]`` (:func:`tank_observation`), so one trained policy acts on tanks it never
saw, given their constants at act time.

The ``"tariff"`` inputs serve one tank under time-varying prices. The observation then
ends with a forecast of k steps of price and carbon (``ObservationSpec.forecast_steps``);
with the step costs ``c_j = energy + (w_cost*price_j + w_carbon*carbon_j) * kWh`` of the training
params (:func:`cost_terms`) over the forecast steps before the deadline, the inputs add
to the "physics" ones what the cheapest-steps rule turns on: the heat still needed that
the steps cheaper than now cannot deliver, ``(y - sum_{c_j <= c_0, j > 0} q g^(s-1-j)) /
(q g^(s-1)) - 1/2`` (heat now while it is > 0), the share of those cheaper steps, the
current cost's z-score over the forecast and its worth ``1 - c_0 / (beta q g^(s-1))``.

The ``"daily"`` inputs serve a continuing day with hot-water draws: the observation then
continues with ``[sin, cos(time of day), days since disinfection]`` and the litres to be
drawn in each of the next b bins (``HeaterParams.draw_forecast_bins``, kept as the
policy's ``forecast_steps``), and the task's target is the comfort minimum. The inputs are
``(T - 50)/10``, the margin ``clip((T - target)/3, -3, 3)``, ``(Ta - 20)/10``, the clock,
``min(age/7 days, 2)``, the litres per bin over 30, and the just-in-time shortfall
(:func:`draw_shortfall`, over 3 degC clipped to [-5, 5], and over 0.3 degC clipped to
[-3, 3] for the last tenths of a degree) with the training tank's
constants (:func:`daily_constants`, kept as the policy's ``costs``).

Under ``draw_information`` "forecast" the same inputs read a forecaster's bins
(``"daily-forecast"``); under "history" the ``"daily-history"`` inputs read the past draws
(:func:`history_inputs`), and ``"clock"`` only the clocks (the ablation): see
``docs/information.md``.

This module imports no JAX, so ``jaxheat.policy.deploy`` can run a policy with NumPy alone.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from jaxheat.core.reward import energy_cost, on_step_cost
from jaxheat.core.tank import tank_ratios
from jaxheat.episode.information import FORECAST, HISTORY, ORACLE, Information
from jaxheat.episode.specs import EpisodeSpec, ObservationSpec
from jaxheat.plants.physics import heat_needed_c

TANK_CONSTANTS = ("loss_factor", "heat_rise_c", "step_cost_c")
DEFAULT_COSTS = (0.0, 0.0, 0.0, 1.0)


# ----------------------------------------------------------------------------------
# The arithmetic of the inputs (NumPy or JAX through ``xp``).
# ----------------------------------------------------------------------------------


def daily_constants(params, observation) -> tuple:
    """``(mass_kg, mains_c, draw_bin_steps, 0)`` of params and the observation spec: what
    :func:`draw_shortfall` needs besides the observation and the heat rise (a "daily" policy
    keeps them as its ``costs``)."""
    return (params.mass_kg, params.mains_c, float(observation.draw_bin_steps), 0.0)


def draw_shortfall(temp_c, t_min_c, bins_l, mass_kg, mains_c, heat_rise_c, bin_steps, xp=np):
    """How much hotter (degC) the tank must be now for the draws forecast in ``bins_l`` (litres
    per bin of ``bin_steps`` steps, the first starting now) to be served at >= ``t_min_c``.

    Drawing V litres in small parts leaves ``T_mains + (T - T_mains) exp(-V/m)``, so serving
    the last litre of bin k hot needs ``T >= T_mains + (t_min - T_mains) exp(V_k/m)`` with V_k
    the litres to the end of bin k, less the heat that full power adds before bin k starts
    (``heat_rise_c`` per step, losses neglected). The shortfall is the largest of these over
    the bins with draws, minus T; ``-inf``-like (-100) when nothing is drawn. Positive: heat now.
    The tank's constants are scalars or arrays of the batch shape.
    """
    cumulative = xp.cumsum(bins_l, axis=-1)
    start_steps = xp.arange(bins_l.shape[-1]) * bin_steps
    # the tank's constants: scalars, or one per episode of the batch
    mass_kg, mains_c, heat_rise_c = (xp.asarray(c)[..., None] for c in (mass_kg, mains_c, heat_rise_c))
    need = mains_c + (t_min_c[..., None] - mains_c) * xp.exp(cumulative / mass_kg) - heat_rise_c * start_steps
    need = xp.where(cumulative > 0, need, -1e9)
    return xp.maximum(xp.max(need, axis=-1) - temp_c, -100.0)


def daily_inputs(obs, heat_rise_c: float, constants: Sequence[float], xp=np):
    """The "daily" network inputs of ``[T, t_min, Ta, steps left, sin, cos, age days, litres per bin...]``."""
    short = draw_shortfall(
        obs[..., 0], obs[..., 1], obs[..., 7:], constants[0], constants[1], heat_rise_c, constants[2], xp
    )
    head = day_head(obs, xp) + shortfall_inputs(short, xp)
    return xp.concatenate([xp.stack(head, axis=-1), obs[..., 7:] / 30.0], axis=-1).astype(xp.float32)


def day_head(obs, xp=np) -> list:
    """The inputs every continuing day's set begins with, from ``[T, t_min, Ta, steps left, sin,
    cos, age days, ...]``: ``(T - 50)/10``, the margin ``clip((T - t_min)/3, -3, 3)``,
    ``(Ta - 20)/10``, the clock and ``min(age/7 days, 2)``."""
    temp = obs[..., 0]
    return [
        (temp - 50.0) / 10.0,
        xp.clip((temp - obs[..., 1]) / 3.0, -3.0, 3.0),
        (obs[..., 2] - 20.0) / 10.0,
        obs[..., 4],
        obs[..., 5],
        xp.minimum(obs[..., 6] / 7.0, 2.0),
    ]


def shortfall_inputs(short, xp=np) -> list:
    """A just-in-time shortfall (degC) as two inputs: over 3 degC clipped to [-5, 5], and over
    0.3 degC clipped to [-3, 3] for its last tenths of a degree."""
    return [xp.clip(short / 3.0, -5.0, 5.0), xp.clip(short / 0.3, -3.0, 3.0)]


def cost_terms(params) -> tuple:
    """``(energy, w_cost, w_carbon, beta, kwh)`` of params: the reward cost of an on-step is
    :func:`jaxheat.core.reward.on_step_cost` of the energy term, the weights per kWh and the
    kWh an on-step meters, as the env's step computes it. (Policies saved before 0.2.0 hold four
    costs, ``(energy, w_cost * kwh, w_carbon * kwh, beta)``, the kWh folded into the weights:
    :func:`tariff_inputs` reads them as stored, with a kWh of 1.)"""
    return (energy_cost(params), params.w_cost, params.w_carbon, params.beta_per_c, params.step_kwh)


def tank_constants(params) -> tuple:
    """``(loss_factor, heat_rise_c, step_cost_c)`` of a tank: ``params`` is a HeaterParams or a
    mapping of its fields (the JSON of ``jaxheat identify``); ``KeyError`` names a missing one.

    ``step_cost_c = energy_cost / beta`` (:func:`jaxheat.core.reward.energy_cost`): the reward cost
    of one on-step, in degC of terminal error; an on-step j steps before the deadline is
    worth it only while ``heat_rise_c * g^j > step_cost_c``. The first two are what the
    controller is told: with the params' identification errors (``id_loss_error``,
    ``id_rise_error``) folded in.
    """
    get = params.__getitem__ if isinstance(params, dict) else lambda name: getattr(params, name)
    loss_factor, heat_rise_c = tank_ratios(get)
    beta = get("beta_per_c")
    # beta 0 (no terminal penalty): no on-step is worth its cost; a Python 0.0 would raise
    step_cost_c = energy_cost(params) / beta if not (isinstance(beta, (int, float)) and beta == 0) else math.inf
    # The identified constants a controller is told (HeaterParams.id_loss_error, id_rise_error; 0: the truth).
    told = lambda name: get(name) if not isinstance(params, dict) or name in params else 0.0  # noqa: E731
    return loss_factor * (1.0 + told("id_loss_error")), heat_rise_c * (1.0 + told("id_rise_error")), step_cost_c


def tank_observation(obs, constants, xp=np):
    """``[..., 7]``: the observation ``[..., 4]`` and the tank's :func:`tank_constants`
    (scalars or arrays of the batch shape)."""
    obs = xp.asarray(obs, xp.float32)
    shape = obs.shape[:-1]
    consts = [xp.broadcast_to(xp.asarray(c, xp.float32), shape) for c in constants]
    return xp.concatenate([obs, xp.stack(consts, axis=-1)], axis=-1)


def steps_needed(obs, loss_factor: float, heat_rise_c: float, xp=np):
    """n: steps of full power, ending at the deadline, that bring T to the target."""
    heat_units = heat_needed_c(obs[..., 0], obs[..., 1], obs[..., 2], obs[..., 3], loss_factor) / heat_rise_c
    # cap(n) = (1 - g^n) / (1 - g) = u  ->  n = log1p(-u*lf) / log1p(-lf); heat beyond what
    # infinitely many steps could deliver saturates instead of giving NaN.
    if isinstance(loss_factor, (int, float)):  # one tank fixed at training time
        if loss_factor == 0.0:
            return heat_units
        return xp.log1p(-xp.minimum(heat_units * loss_factor, 1.0 - 1e-6)) / math.log1p(-loss_factor)
    lossy = loss_factor > 1e-9  # per-episode constants (arrays)
    safe = xp.where(lossy, loss_factor, 0.5)
    n = xp.log1p(-xp.minimum(heat_units * safe, 1.0 - 1e-6)) / xp.log1p(-safe)
    return xp.where(lossy, n, heat_units)


def cheaper_shortfall(needed, cost, heat, later, cost_now, heat_now, xp=np):
    """The cheapest-steps rule: ``(needed - heat of the later steps no dearer than now) / heat
    now - 1/2`` (heat now while it is > 0), and the mask of those steps. A later step of equal
    cost counts as cheaper: it loses less heat. ``cost``, ``heat`` (at the deadline) and
    ``later`` (the steps after now, before the deadline) are ``[..., k]``."""
    cheaper = later & (cost <= cost_now[..., None])
    shortfall = (needed - xp.sum(xp.where(cheaper, heat, 0.0), axis=-1)) / heat_now - 0.5
    return shortfall, cheaper


def forecast_costs(costs: Sequence[float], price, carbon):
    """The on-step cost of each forecast step, :func:`jaxheat.core.reward.on_step_cost` of a
    policy's :func:`cost_terms` ``(energy, w_cost, w_carbon, beta, kwh)``; four costs (saved
    before 0.2.0: the kWh folded into the weights) are read as stored, with a kWh of 1."""
    energy, w_price, w_carbon, _, *kwh = (float(c) for c in costs)
    return on_step_cost(energy, w_price, w_carbon, kwh[0] if kwh else 1.0, price, carbon)


def tariff_inputs(obs, forecast_steps: int, loss_factor: float, heat_rise_c: float, costs: Sequence[float], xp=np):
    """The four "tariff" inputs (see the module docstring) for ``[..., 4 + 2k]`` observations."""
    k = int(forecast_steps)
    beta = float(costs[3])
    base, price, carbon = obs[..., :4], obs[..., 4 : 4 + k], obs[..., 4 + k : 4 + 2 * k]
    steps_left = base[..., 3:4]
    j = xp.arange(k, dtype=xp.float32)
    valid = j < steps_left
    heat = heat_rise_c * (1.0 - loss_factor) ** xp.maximum(steps_left - 1.0 - j, 0.0)
    cost = forecast_costs(costs, price, carbon)
    now = cost[..., :1]
    needed = heat_needed_c(base[..., 0], base[..., 1], base[..., 2], base[..., 3], loss_factor)
    heat_now = heat[..., 0]
    shortfall, cheaper = cheaper_shortfall(needed, cost, heat, valid & (j > 0), now[..., 0], heat_now, xp)
    count = xp.maximum(xp.sum(valid, axis=-1), 1)
    mean = xp.sum(xp.where(valid, cost, 0.0), axis=-1) / count
    spread = xp.sqrt(xp.sum(xp.where(valid, (cost - mean[..., None]) ** 2, 0.0), axis=-1) / count)
    z = (now[..., 0] - mean) / (spread + 1e-6 * (xp.abs(mean) + 1e-6))
    worth = 1.0 - now[..., 0] / xp.maximum(beta * heat_now, 1e-9)
    return [
        xp.clip(shortfall, -10.0, 10.0) / 2.0,
        xp.sum(cheaper, axis=-1) / count,
        xp.clip(z, -5.0, 5.0) / 2.0,
        xp.clip(worth, -5.0, 1.0),
    ]


def physics_inputs(obs, loss_factor, heat_rise_c, steps_scale: float, xp=np, clip_n: bool = False) -> list:
    """``[n/scale, (s - n)/scale, sin, cos(2 pi n)]`` of ``[..., 4]`` observations (module docstring);
    ``clip_n`` keeps n in ``[-20, s + 20]`` (a target out of reach or far below)."""
    n = steps_needed(obs, loss_factor, heat_rise_c, xp).astype(xp.float32)
    if clip_n:
        n = xp.clip(n, -20.0, obs[..., 3] + 20.0)
    phase = (2.0 * math.pi) * n
    return [n / steps_scale, (obs[..., 3] - n) / steps_scale, xp.sin(phase), xp.cos(phase)]


# ----------------------------------------------------------------------------------
# Feature sets: registered parts. A policy records its set's name and its constants
# (obs_center, obs_scale, loss_factor, heat_rise_c, forecast_steps, costs).
# ----------------------------------------------------------------------------------


class FeatureSet:
    """What a policy's network reads, and how it is computed from the observation.

    * ``training_tank``: the inputs use the training tank's ``loss_factor`` and
      ``heat_rise_c``, kept with the policy;
    * ``episode_tank``: the network reads the episode's :func:`tank_constants` beside the
      observation (one policy for any tank);
    * ``forecast_field``: the :class:`jaxheat.episode.specs.ObservationSpec` field whose value
      is the length of the forecast the observation ends with (kept as the policy's
      ``forecast_steps``), or None;
    * ``precompute``: the trainer computes the inputs once per env step (long forecasts);
    * ``information``: what the observation tells of the future besides the task's own
      target and deadline: ``"present"`` (nothing), ``"forecast"`` (a published forecast,
      such as day-ahead prices) or ``"oracle"`` (the task's own future, such as the draws it
      will have: fine in simulation, not known in a home).
    """

    name: str = ""
    help: str = ""
    information = "present"
    draw_information: Information | None = None  # the information mode it reads (None: it reads no draws)
    reads_draws = True  # False: it reads a draw observation's clocks, but none of its litres
    information_variants: dict = {}  # information mode -> the registered set that reads it with these inputs
    training_tank = True
    episode_tank = False
    constant_names: tuple[str, ...] = TANK_CONSTANTS  # what an episode_tank set reads of the tank
    fixed_observation: dict = {}  # ObservationSpec fields it reads at a fixed value (besides its forecast)
    forecast_field: str | None = None
    precompute = False
    bins_in_costs = False  # its constants keep the draw bins' steps (costs[2]: daily_constants)

    @property
    def known_live(self) -> bool:
        """Whether a home knows what it reads as the day runs (not the task's own future): the
        information mode of the draws it reads says (prices are published ahead)."""
        return self.draw_information is None or self.draw_information.known_live

    @property
    def forecast_fields(self) -> frozenset:
        """The ObservationSpec fields whose forecasts the observation it reads shows (price and carbon,
        ``forecast_steps``; draws, ``draw_forecast_bins``)."""
        return frozenset({self.forecast_field} - {None})

    def week_ago_bins(self, forecast_steps: int = 0) -> int:
        """Half hours a week ago in the history observation it reads (information history)."""
        return int(forecast_steps)

    def episode_constants(self, params) -> tuple:
        """What an ``episode_tank`` set reads of the episode's tank (:data:`constant_names`), from
        HeaterParams or a mapping of its fields: :func:`tank_constants`."""
        return tank_constants(params)

    def num_inputs(self, forecast_steps: int = 0) -> int:
        raise NotImplementedError

    def sensor_width(self, forecast_steps: int = 0) -> int:
        """Width of the env's observation the set reads (before any tank constants)."""
        return 4

    def observation_width(self, forecast_steps: int = 0) -> int:
        """Width of what the network reads: the observation, with the tank constants if
        ``episode_tank``."""
        return self.sensor_width(forecast_steps) + (len(self.constant_names) if self.episode_tank else 0)

    def describe(self, forecast_steps: int = 0) -> str:
        """The observation the set reads, in words (for errors)."""
        return "[T, T_target, Ta, D - t]"

    def constants(self, params, observation: ObservationSpec, episode: EpisodeSpec) -> dict:
        """What the policy keeps from its training params and specs besides the tank:
        ``forecast_steps``, ``costs``; ``ValueError`` when the specs show it nothing to read."""
        return {}

    def observation_spec(self, base: ObservationSpec, forecast_steps: int) -> ObservationSpec:
        """The observation a policy of this set reads, trained with a forecast of
        ``forecast_steps``: ``base`` (the env's; its ``draw_bin_steps`` stay) with the fields
        the set reads."""
        want = {
            "forecast_steps": 0,
            "draw_forecast_bins": 0,
            "information": self.draw_information or ORACLE,
            **self.fixed_observation,
        }
        if self.forecast_field is not None:
            want[self.forecast_field] = int(forecast_steps)
        return base.replace(**want)

    def legacy_observation(self, forecast_steps: int, costs) -> ObservationSpec:
        """The observation a policy of this set read before policies saved theirs: its fields
        with its forecast of ``forecast_steps`` (a draw set kept its bins' steps in ``costs[2]``)."""
        base = ObservationSpec(draw_bin_steps=int(costs[2])) if self.bins_in_costs else ObservationSpec()
        return self.observation_spec(base, forecast_steps)

    def with_information(self, observation: ObservationSpec) -> ObservationSpec:
        """``observation`` with the information mode the set reads (itself if it reads no draws)."""
        if self.draw_information is None:
            return observation
        return observation.replace(information=self.draw_information)

    def knows(self) -> "Information | None":
        """What a policy of this set knows of the draws (None: nothing)."""
        return self.draw_information if self.reads_draws else None

    def inputs(self, obs, *, obs_center, obs_scale, loss_factor, heat_rise_c, forecast_steps, costs, xp):
        raise NotImplementedError

    @staticmethod
    def normalised(obs, obs_center, obs_scale, xp):
        return (obs[..., :4] - xp.asarray(obs_center, xp.float32)) / xp.asarray(obs_scale, xp.float32)

    @classmethod
    def with_normalised(cls, obs, extra: list, obs_center, obs_scale, xp):
        """``[normalised observation, extra inputs]`` as one float32 array."""
        return xp.concatenate(
            [cls.normalised(obs, obs_center, obs_scale, xp), xp.stack(extra, axis=-1).astype(xp.float32)], axis=-1
        )


class RawFeatures(FeatureSet):
    name = "raw"
    help = "the normalised observation alone"
    training_tank = False

    def num_inputs(self, forecast_steps=0):
        return 4

    def inputs(self, obs, *, obs_center, obs_scale, xp, **_):
        return self.normalised(obs, obs_center, obs_scale, xp)


class PhysicsFeatures(FeatureSet):
    name = "physics"
    help = "the observation and the steps of full power the task needs, with the training tank's constants"

    def num_inputs(self, forecast_steps=0):
        return 8

    def inputs(self, obs, *, obs_center, obs_scale, loss_factor, heat_rise_c, xp, **_):
        obs = obs[..., :4]
        extra = physics_inputs(obs, loss_factor, heat_rise_c, 10.0, xp)
        return self.with_normalised(obs, extra, obs_center, obs_scale, xp)


class TankFeatures(FeatureSet):
    name = "tank"
    help = "the physics inputs with the episode's own tank constants, and what an on-step is worth: any tank"
    training_tank = False
    episode_tank = True

    def num_inputs(self, forecast_steps=0):
        return 12

    def inputs(self, obs, *, obs_center, obs_scale, xp, **_):
        loss_factor, heat_rise_c, step_cost_c, obs = obs[..., 4], obs[..., 5], obs[..., 6], obs[..., :4]
        extra = physics_inputs(obs, loss_factor, heat_rise_c, 10.0, xp, clip_n=True)
        # worth = log(q / cost): an on-step j steps before the deadline pays while j < worth / -log(g)
        worth = xp.log(heat_rise_c / xp.maximum(step_cost_c, 1e-9))
        paying_steps = worth / xp.maximum(-xp.log1p(-loss_factor), 1e-9)
        extra += [
            xp.log10(xp.maximum(loss_factor, 1e-6)) + 2.0,
            xp.log(heat_rise_c),
            worth - 2.0,
            xp.clip((obs[..., 3] - paying_steps) / 10.0, -10.0, 10.0),
        ]
        return self.with_normalised(obs, extra, obs_center, obs_scale, xp)


class TariffFeatures(FeatureSet):
    name = "tariff"
    help = "the physics inputs and the cheapest-steps rule over a forecast of price and carbon"
    forecast_field = "forecast_steps"
    information = "forecast"  # day-ahead prices are published the day before
    precompute = True  # a 360-step forecast: computed once per env step, not in every epoch

    def num_inputs(self, forecast_steps=0):
        return 12

    def sensor_width(self, forecast_steps=0):
        return 4 + 2 * int(forecast_steps)

    def describe(self, forecast_steps=0):
        k = int(forecast_steps)
        return f"[T, T_target, Ta, D - t, price[t:t+{k}], carbon[t:t+{k}]]"

    def constants(self, params, observation, episode):
        if observation.forecast_steps < 1:
            raise ValueError("features 'tariff' need a price forecast: ObservationSpec.forecast_steps >= 1")
        return dict(forecast_steps=int(observation.forecast_steps), costs=tuple(float(c) for c in cost_terms(params)))

    def inputs(self, obs, *, obs_center, obs_scale, loss_factor, heat_rise_c, forecast_steps, costs, xp):
        base = obs[..., :4]
        extra = physics_inputs(base, loss_factor, heat_rise_c, 60.0, xp)  # deadlines ~6x the paper's (360 steps)
        extra += tariff_inputs(obs, forecast_steps, loss_factor, heat_rise_c, costs, xp)
        return self.with_normalised(base, extra, obs_center, obs_scale, xp)


DRAW_VARIANTS = {ORACLE: "daily", FORECAST: "daily-forecast", HISTORY: "daily-history"}


class DailyFeatures(FeatureSet):
    name = "daily"
    help = "the clock, the draws ahead in bins and the just-in-time shortfall: a continuing day"
    forecast_field = "draw_forecast_bins"
    information = "oracle"  # the litres ahead come from the task's own draws
    draw_information = ORACLE
    bins_in_costs = True
    information_variants = DRAW_VARIANTS

    def num_inputs(self, forecast_steps=0):
        return 8 + int(forecast_steps)

    def sensor_width(self, forecast_steps=0):
        return 7 + int(forecast_steps)

    def describe(self, forecast_steps=0):
        return f"[T, t_min, Ta, steps left, sin, cos, age days, {int(forecast_steps)} bins of litres]"

    def constants(self, params, observation, episode):
        if observation.draw_forecast_bins < 1 or not episode.continuing:
            raise ValueError(
                "features 'daily' need a continuing day with a draw forecast: EpisodeSpec(continuing=True) "
                "and ObservationSpec.draw_forecast_bins >= 1 (the daily scenario's specs)"
            )
        return dict(
            forecast_steps=int(observation.draw_forecast_bins),
            costs=tuple(float(c) for c in daily_constants(params, observation)),
        )

    def inputs(self, obs, *, heat_rise_c, costs, xp, **_):
        return daily_inputs(obs, heat_rise_c, costs, xp)


class ForecastFeatures(DailyFeatures):
    name = "daily-forecast"
    help = "the daily inputs on a forecaster's draws from the history alone (draw_information forecast)"
    information = "forecast"  # of the draws: computed from the past only
    draw_information = FORECAST

    def describe(self, forecast_steps=0):
        return (
            f"[T, t_min, Ta, steps left, sin, cos, age days, {int(forecast_steps)} half hours of litres forecast "
            f"from the history]"
        )


HISTORY_PAST_BINS = 48  # the history observation's last 24 h (jaxheat.episode.env.HISTORY_DAY_BINS; no JAX here)


def history_inputs(obs, heat_rise_c: float, constants: Sequence[float], xp=np, clock_only: bool = False):
    """The "history" inputs of ``[T, t_min, Ta, steps left, sin, cos, age days, sin, cos(day of
    the week), litres of the half hour under way, 48 past half hours, b half hours a week
    ago]``: the daily head, the week's clock, and unless ``clock_only`` the litres (over 30)
    and the just-in-time shortfall (:func:`draw_shortfall`) of two guesses of the draws ahead
    made from the past alone: yesterday's and last week's from the half hour under way on,
    less what it has drawn so far."""
    temp, t_min = obs[..., 0], obs[..., 1]
    head = day_head(obs, xp) + [obs[..., 7], obs[..., 8]]
    if clock_only:
        return xp.stack(head, axis=-1).astype(xp.float32)
    under_way = obs[..., 9]
    past = obs[..., 10 : 10 + HISTORY_PAST_BINS]
    week_ago = obs[..., 10 + HISTORY_PAST_BINS :]
    bins = week_ago.shape[-1]
    mass, mains, bin_steps = constants[0], constants[1], constants[2]
    for guess in (past[..., :bins], week_ago):
        rest = xp.maximum(guess[..., :1] - under_way[..., None], 0.0)
        short = draw_shortfall(
            temp, t_min, xp.concatenate([rest, guess[..., 1:]], axis=-1), mass, mains, heat_rise_c, bin_steps, xp
        )
        head += shortfall_inputs(short, xp)
    head.append(under_way / 30.0)
    return xp.concatenate([xp.stack(head, axis=-1), past / 30.0, week_ago / 30.0], axis=-1).astype(xp.float32)


class HistoryFeatures(DailyFeatures):
    name = "daily-history"
    help = (
        "the clock, the week's clock and the past draws (the last 24 h and a week ago in half hours), with the "
        "just-in-time shortfall of yesterday's and last week's draws: no oracle (draw_information history)"
    )
    information = "history"  # of the draws: the past only
    draw_information = HISTORY
    clock_only = False

    def num_inputs(self, forecast_steps=0):
        return 8 if self.clock_only else 13 + HISTORY_PAST_BINS + int(forecast_steps)

    def sensor_width(self, forecast_steps=0):
        return 10 + HISTORY_PAST_BINS + int(forecast_steps)

    def describe(self, forecast_steps=0):
        return (
            f"[T, t_min, Ta, steps left, sin, cos, age days, sin, cos (day of the week), litres this half hour, "
            f"{HISTORY_PAST_BINS} past half hours, {int(forecast_steps)} half hours a week ago]"
        )

    def inputs(self, obs, *, heat_rise_c, costs, xp, **_):
        return history_inputs(obs, heat_rise_c, costs, xp, clock_only=self.clock_only)


class ClockFeatures(HistoryFeatures):
    name = "clock"
    help = "the history observation's clocks alone (time of day, day of the week): the ablation of the history"
    clock_only = True
    reads_draws = False  # it reads the history's observation, but none of its litres
    information_variants = {HISTORY: "clock"}


HOME_DRAW_BINS = 12  # the home set's half hours a week ago (jaxheat.scenarios.daily.FORECAST_BINS)
HOME_PRICE_PARTS = 12  # it averages the price forecast over 12 equal parts (hours, for 12 h at 120 s steps)
HOME_CONSTANTS = ("loss_factor", "heat_rise_c", "mass_kg")


def home_constants(params) -> tuple:
    """``(loss_factor, heat_rise_c, mass_kg)`` of a tank as a controller is told them: the two
    identified ratios of :func:`tank_constants` (with the params' identification errors) and
    the nameplate volume as the mass (litres of water, kg), which a log cannot identify."""
    loss_factor, heat_rise_c, _ = tank_constants(params)
    return loss_factor, heat_rise_c, params["mass_kg"] if isinstance(params, dict) else params.mass_kg


def price_inputs(price, xp=np) -> list:
    """Inputs of a forecast of prices ``[..., k]`` (currency per kWh, the first now) for a day
    without a deadline: the price now against the forecast, ``z = (p0 - mean)/(sd + 0.01)``
    clipped to [-5, 5] over 2; the share of later steps cheaper than now; the level
    ``(p0 - 0.25)/0.1``; and the mean of each of :data:`HOME_PRICE_PARTS` equal parts of the
    forecast less p0, over the same spread, clipped to [-5, 5] over 2."""
    now = price[..., 0]
    spread = xp.std(price, axis=-1) + 0.01
    z = xp.clip((now - xp.mean(price, axis=-1)) / spread, -5.0, 5.0) / 2.0
    cheaper = xp.mean((price[..., 1:] < now[..., None]).astype(xp.float32), axis=-1)
    part = price.shape[-1] // HOME_PRICE_PARTS
    parts = xp.mean(price[..., : part * HOME_PRICE_PARTS].reshape(price.shape[:-1] + (HOME_PRICE_PARTS, part)), axis=-1)
    ahead = xp.clip((parts - now[..., None]) / spread[..., None], -5.0, 5.0) / 2.0
    return [xp.stack([z, cheaper, (now - 0.25) / 0.1], axis=-1), ahead]


class HomeFeatures(FeatureSet):
    name = "home"
    help = (
        "the history inputs (no oracle), a day-ahead price forecast and the episode's identified tank constants "
        "(loss factor, heat rise, volume): one policy for any home tank, tariff and household"
    )
    information = "forecast"  # the prices are published a day ahead; of the draws, the past only
    draw_information = HISTORY
    information_variants = {HISTORY: "home"}
    training_tank = False
    episode_tank = True
    constant_names = HOME_CONSTANTS
    fixed_observation = {"draw_forecast_bins": HOME_DRAW_BINS}
    bins_in_costs = True
    forecast_field = "forecast_steps"
    precompute = True  # a 12 h price forecast: computed once per env step

    @property
    def forecast_fields(self) -> frozenset:
        return frozenset({"forecast_steps", "draw_forecast_bins"})

    def episode_constants(self, params) -> tuple:
        return home_constants(params)

    def week_ago_bins(self, forecast_steps=0):
        return HOME_DRAW_BINS

    def history_width(self) -> int:
        return 10 + HISTORY_PAST_BINS + HOME_DRAW_BINS

    def num_inputs(self, forecast_steps=0):
        return 13 + HISTORY_PAST_BINS + HOME_DRAW_BINS + 3 + HOME_PRICE_PARTS + 3

    def sensor_width(self, forecast_steps=0):
        return self.history_width() + 2 * int(forecast_steps)

    def describe(self, forecast_steps=0):
        k = int(forecast_steps)
        return (
            f"[T, t_min, Ta, steps left, sin, cos, age days, sin, cos (day of the week), litres this half hour, "
            f"{HISTORY_PAST_BINS} past half hours, {HOME_DRAW_BINS} half hours a week ago, price[t:t+{k}], "
            f"carbon[t:t+{k}]]"
        )

    def constants(self, params, observation, episode):
        k = int(observation.forecast_steps)
        if (
            not episode.continuing
            or observation.information is not self.draw_information
            or observation.draw_forecast_bins != HOME_DRAW_BINS
            or k < HOME_PRICE_PARTS
        ):
            raise ValueError(
                f"features 'home' need a continuing day under information history with "
                f"ObservationSpec.draw_forecast_bins = {HOME_DRAW_BINS} and a price forecast of forecast_steps >= "
                f"{HOME_PRICE_PARTS} (the home scenario's specs)"
            )
        return dict(forecast_steps=k, costs=tuple(float(c) for c in daily_constants(params, observation)))

    def inputs(self, obs, *, costs, forecast_steps, xp, **_):
        width, k = self.history_width(), int(forecast_steps)
        loss_factor, heat_rise_c, mass_kg = obs[..., -3], obs[..., -2], obs[..., -1]
        history = history_inputs(obs[..., :width], heat_rise_c, (mass_kg, costs[1], costs[2]), xp)
        scale, ahead = price_inputs(obs[..., width : width + k], xp)
        tank = xp.stack(
            [xp.log10(xp.maximum(loss_factor, 1e-6)) + 3.5, xp.log(heat_rise_c) + 0.5, mass_kg / 150.0 - 1.0], axis=-1
        )
        return xp.concatenate([history, scale, ahead, tank], axis=-1).astype(xp.float32)


_FEATURE_SETS: dict[str, FeatureSet] = {}


def register_feature_set(features: FeatureSet) -> FeatureSet:
    """Add a feature set (a :class:`FeatureSet` instance with a ``name``); returns it."""
    if not isinstance(features, FeatureSet) or not features.name:
        raise TypeError(f"register_feature_set takes a named jaxheat.policy.features.FeatureSet, got {features!r}")
    _FEATURE_SETS[features.name] = features
    return features


for _set in (
    RawFeatures(),
    PhysicsFeatures(),
    TankFeatures(),
    TariffFeatures(),
    DailyFeatures(),
    ForecastFeatures(),
    HistoryFeatures(),
    ClockFeatures(),
    HomeFeatures(),
):
    register_feature_set(_set)


def feature_set_names() -> tuple[str, ...]:
    return tuple(_FEATURE_SETS)


FEATURE_SETS = feature_set_names()  # the built-in sets (register_feature_set adds more)


def feature_set(features: "str | FeatureSet") -> FeatureSet:
    """The registered set of that name; ``ValueError`` lists the names."""
    if isinstance(features, FeatureSet):
        return features
    found = _FEATURE_SETS.get(features) if isinstance(features, str) else None
    if found is None:
        raise ValueError(f"features must be one of {feature_set_names()}, got {features!r}")
    return found


def features_for_information(features: str, information: Information) -> str:
    """The registered set that reads what ``features`` reads, under the information mode
    ``information``; ``ValueError`` when it has none."""
    found = feature_set(features)
    if found.draw_information is information:
        return found.name
    variant = found.information_variants.get(information)
    if variant is None:
        modes = sorted(mode.name for mode in set(found.information_variants) | {found.draw_information} - {None})
        raise ValueError(
            f"features {found.name!r} read no draws under information {information.name!r}"
            + (f"; they serve {', '.join(modes)}" if modes else " (they read no draws at all)")
        )
    return variant


def num_inputs(features: str, forecast_steps: int = 0) -> int:
    """Width of the network input for a feature set (with its forecast of ``forecast_steps``)."""
    return feature_set(features).num_inputs(forecast_steps)


def observation_width(features: str, forecast_steps: int = 0) -> int:
    """Width of what the network reads (:meth:`FeatureSet.observation_width`)."""
    return feature_set(features).observation_width(forecast_steps)


def policy_inputs(
    obs,
    *,
    features: str,
    obs_center: Sequence[float],
    obs_scale: Sequence[float],
    loss_factor: float,
    heat_rise_c: float,
    xp=np,
    forecast_steps: int = 0,
    costs: Sequence[float] = DEFAULT_COSTS,
):
    """Network input ``[..., num_inputs(features)]`` for ``[..., observation_width(features)]``.

    ``xp`` is ``numpy`` or ``jax.numpy``. For "tariff", ``forecast_steps`` and ``costs``
    (:func:`cost_terms` of the training params) are fixed at training time too. For
    "physics" the tank constants are plain floats fixed at training time (stored with the checkpoint and the export); for "tank"
    they are the last columns of ``obs`` (:func:`tank_observation`) and the two
    arguments are unused.
    """
    obs = xp.asarray(obs, xp.float32)
    return feature_set(features).inputs(
        obs,
        obs_center=obs_center,
        obs_scale=obs_scale,
        loss_factor=loss_factor,
        heat_rise_c=heat_rise_c,
        forecast_steps=forecast_steps,
        costs=costs,
        xp=xp,
    )
