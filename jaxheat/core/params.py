"""Physical and reward constants, tasks and the training task distribution.

Defaults follow Table 1 of the paper and ``DESIGN.md`` section 1. Every field is a
pytree leaf, so ``jax.vmap`` works over tank mass, ambient or power just as over the
initial temperature of a task.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct


@struct.dataclass
class HeaterParams:
    """Constants of the tank, the heater and the reward (SI units unless named)."""

    mass_kg: Any = 50.0
    cp_j_per_kg_k: Any = 4184.0
    h_w_per_m2_k: Any = 50.0
    area_m2: Any = 1.5
    dt_s: Any = 120.0
    eta: Any = 0.95
    power_on_w: Any = 6000.0
    ambient_c: Any = 20.0
    alpha_per_j: Any = 1.86e-8
    beta_per_c: Any = 0.03
    band_c: Any = 1.0
    # Weights of the step cost (DESIGN.md section 4): energy (the alpha term), money at the
    # task's price signal, emissions at its carbon signal. The defaults are the paper's reward.
    w_energy: Any = 1.0
    w_cost: Any = 0.0  # reward units per currency unit
    w_carbon: Any = 0.0  # reward units per gCO2
    # Hot-water draws and continuing operation (DESIGN.md section 4; jaxheat.scenarios.daily).
    mains_c: Any = 10.0  # cold mains water that replaces each litre drawn
    t_min_c: Any = 45.0  # a draw served below this is unmet demand (comfort)
    w_comfort: Any = 0.0  # reward units per degree-litre served below t_min_c
    w_cold_l: Any = 0.0  # reward units per litre served below t_min_c (however little below)
    # A tempering valve at the tap (jaxheat.plants.base.tempered_litres): a draw is litres at tap_c,
    # mixed down from the tank's outlet with mains water; <= mains_c (the default 0): none, a
    # draw takes its litres from the tank whatever its temperature.
    tap_c: Any = 0.0
    legionella_c: Any = 60.0  # the tank disinfects when held at >= this ...
    legionella_hold_s: Any = 3600.0  # ... for this long without a break
    legionella_period_s: Any = 7 * 86400.0  # and must do so at least once per this period
    w_legionella: Any = 0.0  # reward units per hour overdue
    max_temp_c: Any = 85.0  # continuing tasks: the heater's safety cut-out (on is ignored at or above it)
    # What a controller that reads the tank's constants (an episode_tank feature set) is told:
    # the identified loss_factor*(1 + id_loss_error) and heat_rise_c*(1 + id_rise_error)
    # (jaxheat.policy.features.tank_constants); 0, the default: the truth. The physics never reads them.
    id_loss_error: Any = 0.0
    id_rise_error: Any = 0.0
    # Steps of price and carbon forecast in the observation (static: it sets the shape).
    # 0 keeps the paper's observation [T, T_target, Ta, D - t]; k > 0 appends
    # price[t .. t+k-1] and carbon[t .. t+k-1].
    forecast_steps: int = struct.field(pytree_node=False, default=0)
    # Continuing operation (static): no deadline penalty, the episode is truncated at its horizon
    # (the task's deadline_steps) and the safety cut-out applies. ``draw_forecast_bins = b > 0``
    # appends [sin, cos of the time of day, days since the last disinfection] and the litres to be
    # drawn in each of the next b bins of ``draw_bin_steps`` steps to the observation.
    continuing: bool = struct.field(pytree_node=False, default=False)
    draw_forecast_bins: int = struct.field(pytree_node=False, default=0)
    draw_bin_steps: int = struct.field(pytree_node=False, default=30)
    # What the observation tells of the draws (static; DRAW_INFORMATION, jaxheat.episode.env.observe):
    # "oracle" the task's own draws ahead, "history" only the past (the last 24 h and a week
    # ago, in half hours), "forecast" a forecaster's output from the past alone.
    draw_information: str = struct.field(pytree_node=False, default="oracle")

    def validate_extension(self) -> None:
        """Checks of a subclass's own fields (a plant model's params), run last by
        :func:`validate_params` on concrete values; raise ``ValueError`` naming the field."""

    # Derived quantities (plain functions of the fields, jit-friendly).
    @property
    def loss_factor(self):
        """hA*dt/(m*cp): fraction of the excess over ambient lost per step."""
        return self.h_w_per_m2_k * self.area_m2 * self.dt_s / (self.mass_kg * self.cp_j_per_kg_k)

    @property
    def heat_rise_c(self):
        """Temperature rise from one on-step of delivered heat, eta*P*dt/(m*cp), in degC."""
        return self.eta * self.power_on_w * self.dt_s / (self.mass_kg * self.cp_j_per_kg_k)

    @property
    def step_heat_wh(self):
        """Delivered heat of one on-step, eta*P*dt, in Wh (190 Wh at defaults)."""
        return self.eta * self.power_on_w * self.dt_s / 3600.0

    @property
    def step_elec_wh(self):
        """Metered electrical energy of one on-step, P*dt, in Wh (200 Wh at defaults)."""
        return self.power_on_w * self.dt_s / 3600.0

    @property
    def step_energy_cost(self):
        """Reward penalty of one on-step, alpha*eta*P*dt (0.0127 at defaults)."""
        return self.alpha_per_j * self.eta * self.power_on_w * self.dt_s

    @property
    def step_kwh(self):
        """Metered energy of one on-step, P*dt/3.6e6, in kWh: what price and carbon are per."""
        return self.power_on_w * self.dt_s / 3.6e6


@struct.dataclass
class Task:
    """One episode: start temperature, target temperature and deadline (in steps), and the
    signals over its horizon, indexed by the step t along their last axis:

    * ``price``: currency per kWh of metered electricity (negative prices are allowed);
    * ``carbon``: gCO2 per kWh of metered electricity;
    * ``draw_l``: litres of hot water drawn during the step (>= 0; replaced by mains water);
    * ``ambient_c``: the air around the tank in that step, degC, in place of
      ``HeaterParams.ambient_c`` (a garage through a winter week; the observation shows it);
    * ``wetbulb_c``: the wet-bulb temperature of that air, degC, in place of a heat pump's
      ``HeatPumpParams.wetbulb_c`` (its capacity and COP read it; at most ``ambient_c``).

    The last two are *conditions* (:data:`CONDITION_FIELDS`): each replaces the params field
    of its name for the step. The one-node closed form (the optimum, latest-start, ...)
    plans with a constant ambient, so it refuses tasks that carry them.

    ``legionella_age_s`` is the time since the tank last disinfected, at the start (None: 0).

    A signal is None (the default: 0 at every step), a scalar (flat) or an array whose last
    axis is time, of length >= the deadline; the leading axes batch like the other fields,
    so a ``(H,)`` price is shared by every task of a batch and ``(N, H)`` gives one per task.
    """

    t0_c: Any = 20.0
    target_c: Any = 60.0
    deadline_steps: Any = 60
    price: Any = None
    carbon: Any = None
    draw_l: Any = None
    legionella_age_s: Any = None  # None: 0 (just disinfected)
    ambient_c: Any = None  # None: params.ambient_c at every step
    wetbulb_c: Any = None  # None: params.wetbulb_c (a heat pump's) at every step


HOME_TANK = dict(mass_kg=150.0, h_w_per_m2_k=2.0 / 1.5, power_on_w=3000.0)  # h*A = 2 W/K with the 1.5 m2 area


def home_tank(base: "HeaterParams | None" = None, **overrides) -> "HeaterParams":
    """A realistic domestic cylinder for long horizons: 150 L (150 kg), h*A = 2 W/K, 3 kW.

    It loses heat with a time constant m*cp/(h*A) of 87 h (the paper's tank: 46 min), so
    it can store heat bought early; 0.55 degC per on-step of 120 s, 0.1 kWh metered.
    Other fields are ``base``'s (default: the paper's), then ``overrides``.
    """
    return validate_params((base or HeaterParams()).replace(**{**HOME_TANK, **overrides}))


PARAM_FIELDS = tuple(name for name, f in HeaterParams.__dataclass_fields__.items()
                     if f.metadata.get("pytree_node", True))  # the float leaves; forecast_steps is static
STATIC_FIELDS = tuple(name for name in HeaterParams.__dataclass_fields__ if name not in PARAM_FIELDS)
MAX_FORECAST_STEPS = 10_000
# Physical plausibility (README "Inputs, runs and files"): what a domestic tank can be.
AMBIENT_C = (-40.0, 60.0)  # where a tank stands, degC (exclusive)
WATER_C = (0.0, 100.0)  # liquid water: start, target, mains, cut-out and comfort temperatures (exclusive)
WATER_FIELDS = ("mains_c", "t_min_c", "legionella_c", "max_temp_c")
MAX_W_PER_LITRE = 500.0  # heater power per litre (kg) of water
MAX_ID_ERROR = 0.5  # |relative error| of an identified constant a controller is told
MAX_LOSS_FACTOR = 0.2  # dt_s at most this share of the loss time constant m*cp/(h*A)
DRAW_INFORMATION = ("oracle", "history", "forecast")
HISTORY_BIN_S = 1800.0  # the history is kept in half hours (jaxheat.world.forecast.BINS_PER_DAY)
STATIC_RANGES = {"forecast_steps": (0, MAX_FORECAST_STEPS), "draw_forecast_bins": (0, 1000), "draw_bin_steps": (1, 10_000)}


def leaf_fields(params: HeaterParams) -> tuple[str, ...]:
    """The float leaves of params' own class (a plant model's params may add fields)."""
    return tuple(name for name, f in type(params).__dataclass_fields__.items() if f.metadata.get("pytree_node", True))


def static_fields(params: HeaterParams) -> dict:
    """The static (shape-setting) fields of params, as keywords: forecast lengths, continuing."""
    leaves = leaf_fields(params)
    return {name: getattr(params, name) for name in type(params).__dataclass_fields__ if name not in leaves}
TASK_FIELDS = ("t0_c", "target_c", "deadline_steps")  # the scalar fields of a task (and legionella_age_s, None: 0)
CONDITION_FIELDS = ("ambient_c", "wetbulb_c")  # per-step task fields that replace the params field of their name
SIGNAL_FIELDS = ("price", "carbon", "draw_l") + CONDITION_FIELDS  # the per-step fields of a task (time on the last axis)


def task_conditions(task: Task) -> tuple[str, ...]:
    """The condition signals a task carries (:data:`CONDITION_FIELDS` that are not None)."""
    return tuple(name for name in CONDITION_FIELDS if getattr(task, name, None) is not None)


@struct.dataclass
class TaskDistribution:
    """Uniform ranges tasks are drawn from (the training distribution); bounds inclusive.
    With ``signals`` (a :class:`jaxheat.world.signals.SignalBank`) each task also gets a random row
    of its price and carbon; with ``draws`` (a :class:`jaxheat.world.draws.DrawGenerator` or
    :class:`jaxheat.world.draws.DrawBank`) a random series of draws, and with ``legionella_age_s``
    a uniform age of its last disinfection."""

    t0_c: tuple[float, float] = struct.field(pytree_node=False, default=(10.0, 30.0))
    target_c: tuple[float, float] = struct.field(pytree_node=False, default=(40.0, 80.0))
    deadline_steps: tuple[int, int] = struct.field(pytree_node=False, default=(30, 90))
    signals: Any = struct.field(pytree_node=False, default=None)  # a jaxheat.world.signals.SignalBank to draw from
    draws: Any = struct.field(pytree_node=False, default=None)  # a draw generator or bank: sample(key, shape), horizon
    legionella_age_s: tuple[float, float] = struct.field(pytree_node=False, default=(0.0, 0.0))

    def __post_init__(self):
        for name in ("t0_c", "target_c", "deadline_steps"):
            lo, hi = getattr(self, name)
            if not (np.isfinite(lo) and np.isfinite(hi)) or lo > hi:
                raise ValueError(f"TaskDistribution.{name} must be a finite (low, high) with low <= high, got {(lo, hi)}")
        lo, hi = self.deadline_steps
        if int(lo) != lo or int(hi) != hi or lo < 1:
            raise ValueError(f"TaskDistribution.deadline_steps must be integers >= 1, got {(lo, hi)}")
        for name, kind in (("signals", "a jaxheat.world.signals.SignalBank"),
                           ("draws", "a jaxheat.world.draws.DrawGenerator or DrawBank")):
            bank = getattr(self, name)
            if bank is None:
                continue
            horizon = getattr(bank, "horizon", None)
            if horizon is None or not callable(getattr(bank, "sample", None)):
                raise TypeError(f"TaskDistribution.{name} must be {kind}, got {type(bank).__name__}")
            if hi > horizon:
                raise ValueError(f"TaskDistribution.{name} covers {horizon} steps, fewer than the longest "
                                 f"deadline {int(hi)}")
        lo_age, hi_age = self.legionella_age_s
        if not (np.isfinite(lo_age) and np.isfinite(hi_age)) or not 0 <= lo_age <= hi_age:
            raise ValueError(f"TaskDistribution.legionella_age_s must be a finite (low, high) with 0 <= low <= high, "
                             f"got {self.legionella_age_s}")

    def sample(self, key: jax.Array, shape: tuple[int, ...] = ()) -> Task:
        """Draw tasks of the given batch shape."""
        k0, k1, k2 = jax.random.split(key, 3)
        t0 = jax.random.uniform(k0, shape, minval=self.t0_c[0], maxval=self.t0_c[1])
        target = jax.random.uniform(k1, shape, minval=self.target_c[0], maxval=self.target_c[1])
        deadline = jax.random.randint(k2, shape, int(self.deadline_steps[0]), int(self.deadline_steps[1]) + 1)
        task = Task(t0_c=t0, target_c=target, deadline_steps=deadline)
        if self.signals is not None:
            price, carbon = self.signals.sample(jax.random.fold_in(key, 3), shape)
            task = task.replace(price=price, carbon=carbon)
        if self.draws is not None:
            task = task.replace(draw_l=self.draws.sample(jax.random.fold_in(key, 4), shape))
        lo_age, hi_age = self.legionella_age_s
        if hi_age > 0:
            task = task.replace(legionella_age_s=jax.random.uniform(jax.random.fold_in(key, 5), shape,
                                                                    minval=lo_age, maxval=hi_age))
        return task

    @property
    def max_deadline(self) -> int:
        return int(self.deadline_steps[1])


TANK_FIELDS = ("mass_kg", "loss_w_per_k", "power_on_w", "ambient_c", "eta")  # the ranges of a TankDistribution


@struct.dataclass
class TankDistribution:
    """Ranges tanks are drawn from: ``sample`` gives ``HeaterParams`` with batched leaves.

    Bounds are inclusive. The fields named in ``log_uniform`` are drawn log-uniform, by
    default ``loss_w_per_k`` (h*A), since tank losses span two orders of magnitude (1-3 W/K
    for a well-insulated tank, the paper's 75 W/K); the others uniform. It sets ``h_w_per_m2_k = loss_w_per_k / base.area_m2``; every field
    not drawn (dt, cp, the reward weights, the band) is the ``base`` params' value. The
    default ranges are wide and realistic; :meth:`paper` is the paper's tank alone.
    """

    mass_kg: tuple[float, float] = struct.field(pytree_node=False, default=(30.0, 300.0))
    loss_w_per_k: tuple[float, float] = struct.field(pytree_node=False, default=(0.5, 150.0))
    power_on_w: tuple[float, float] = struct.field(pytree_node=False, default=(1000.0, 6000.0))
    ambient_c: tuple[float, float] = struct.field(pytree_node=False, default=(0.0, 30.0))
    eta: tuple[float, float] = struct.field(pytree_node=False, default=(0.8, 1.0))
    log_uniform: tuple[str, ...] = struct.field(pytree_node=False, default=("loss_w_per_k",))
    # The standard deviation of the relative error of the identified loss factor and heat rise
    # a controller is told (HeaterParams.id_loss_error, id_rise_error): normal, cut at 3 sd.
    identification_error: float = struct.field(pytree_node=False, default=0.0)

    def __post_init__(self):
        if not (np.isfinite(self.identification_error) and 0 <= 3 * self.identification_error < MAX_ID_ERROR):
            raise ValueError(f"TankDistribution.identification_error must be in [0, {MAX_ID_ERROR / 3:.4g}) (a relative "
                             f"standard deviation, cut at 3 sd), got {self.identification_error!r}")
        unknown = set(self.log_uniform) - {"mass_kg", "loss_w_per_k", "power_on_w"}
        if unknown:
            raise ValueError(f"TankDistribution.log_uniform may name mass_kg, loss_w_per_k and power_on_w, "
                             f"got {sorted(unknown)}")
        for name in TANK_FIELDS:
            value = getattr(self, name)
            try:
                lo, hi = (float(v) for v in value)
            except (TypeError, ValueError):
                raise ValueError(f"TankDistribution.{name} must be a (low, high) pair of numbers, got {value!r}") from None
            if not (np.isfinite(lo) and np.isfinite(hi)) or lo > hi:
                raise ValueError(f"TankDistribution.{name} must be a finite (low, high) with low <= high, got {value!r}")
        for name in ("mass_kg", "loss_w_per_k", "power_on_w"):
            if getattr(self, name)[0] <= 0:
                raise ValueError(f"TankDistribution.{name} must have low > 0, got {getattr(self, name)!r}")
        if not (0 < self.eta[0] and self.eta[1] <= 1):
            raise ValueError(f"TankDistribution.eta must lie in (0, 1], got {self.eta!r}")
        if not (AMBIENT_C[0] < self.ambient_c[0] and self.ambient_c[1] < AMBIENT_C[1]):
            raise ValueError(f"TankDistribution.ambient_c must lie in ({AMBIENT_C[0]:g}, {AMBIENT_C[1]:g}) degC, "
                             f"got {self.ambient_c!r}")

    @classmethod
    def paper(cls, base: "HeaterParams | None" = None) -> "TankDistribution":
        """The one tank of ``base`` (default: the paper's), as a distribution."""
        base = base or HeaterParams()
        one = lambda v: (float(v), float(v))  # noqa: E731
        return cls(mass_kg=one(base.mass_kg), loss_w_per_k=one(base.h_w_per_m2_k * base.area_m2),
                   power_on_w=one(base.power_on_w), ambient_c=one(base.ambient_c), eta=one(base.eta))

    def check_base(self, base: HeaterParams) -> HeaterParams:
        """Validate ``base`` and that the extreme tank (lightest, leakiest, strongest) is valid
        with its dt: stable, and at most 500 W per litre."""
        validate_params(base)
        worst = base.replace(mass_kg=self.mass_kg[0], h_w_per_m2_k=self.loss_w_per_k[1] / float(base.area_m2),
                             power_on_w=self.power_on_w[1])
        try:
            validate_params(worst)
        except ValueError as err:
            raise ValueError(f"TankDistribution: its lightest, leakiest, strongest tank is invalid ({err})") from None
        return base

    def sample(self, key: jax.Array, shape: tuple[int, ...] = (), base: HeaterParams | None = None) -> HeaterParams:
        """Draw tanks of the given batch shape; every leaf of the result has that shape."""
        base = HeaterParams() if base is None else base
        keys = dict(zip(TANK_FIELDS, jax.random.split(key, len(TANK_FIELDS))))

        def draw(name):
            lo, hi = getattr(self, name)
            if lo == hi:
                return jnp.full(shape, lo, jnp.float32)
            if name in self.log_uniform:
                return jnp.exp(jax.random.uniform(keys[name], shape, minval=np.log(lo), maxval=np.log(hi)))
            return jax.random.uniform(keys[name], shape, minval=lo, maxval=hi)

        drawn = dict(mass_kg=draw("mass_kg"), h_w_per_m2_k=draw("loss_w_per_k") / base.area_m2,
                     power_on_w=draw("power_on_w"), ambient_c=draw("ambient_c"), eta=draw("eta"))
        if self.identification_error > 0:
            errors = self.identification_error * jax.random.truncated_normal(jax.random.fold_in(key, 7), -3.0, 3.0,
                                                                             (2, *shape))
            drawn.update(id_loss_error=errors[0], id_rise_error=errors[1])
        return jax.tree.map(lambda x: jnp.broadcast_to(jnp.asarray(x, jnp.float32), shape), base.replace(**drawn))


# ----------------------------------------------------------------------------------
# Validation (host side, on concrete values; silently skipped under tracing).
# ----------------------------------------------------------------------------------

def _is_traced(tree) -> bool:
    return any(isinstance(leaf, jax.core.Tracer) for leaf in jax.tree.leaves(tree))


def finite_values(name: str, value) -> np.ndarray:
    """``value`` as float64, or ``ValueError`` naming ``name`` when any of it is not finite."""
    arr = np.asarray(value, dtype=np.float64)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return arr


def check_range(name: str, ok: np.ndarray, allowed: str, value) -> None:
    """``ValueError`` "``name`` must be ``allowed``, got ..." (the first bad values) unless ``ok`` holds everywhere."""
    if not np.all(ok):
        bad = np.asarray(value)
        shown = bad.item() if bad.ndim == 0 else bad[~np.broadcast_to(ok, bad.shape)][:3]
        raise ValueError(f"{name} must be {allowed}, got {shown!r}")


def validate_information(params: HeaterParams, dt_s) -> None:
    """``draw_information`` is one of :data:`DRAW_INFORMATION`; past-only information needs a
    continuing day with draw bins of half an hour (the history's bins)."""
    mode = params.draw_information
    if mode not in DRAW_INFORMATION:
        raise ValueError(f"HeaterParams.draw_information must be one of {', '.join(DRAW_INFORMATION)}, got {mode!r}")
    if mode == "oracle":
        return
    if not params.continuing or params.draw_forecast_bins < 1:
        raise ValueError(f"HeaterParams.draw_information {mode!r} needs a continuing day with draw bins: continuing "
                         f"and draw_forecast_bins >= 1 (jaxheat.scenarios.daily.scenario_params)")
    bin_s = np.asarray(dt_s, np.float64) * params.draw_bin_steps
    check_range(f"HeaterParams.draw_bin_steps * dt_s under draw_information {mode!r}",
                np.abs(bin_s - HISTORY_BIN_S) < 1e-6, f"{HISTORY_BIN_S:g} s (the history's half hours)", bin_s)


def validate_params(params: HeaterParams) -> HeaterParams:
    """Raise ``ValueError`` naming the field and its allowed range; return params unchanged."""
    if not isinstance(params, HeaterParams):
        raise TypeError(f"params must be a jaxheat.HeaterParams, got {type(params).__name__}")
    if _is_traced(params):
        return params
    v = {name: finite_values(f"HeaterParams.{name}", getattr(params, name)) for name in PARAM_FIELDS}
    for name in ("mass_kg", "cp_j_per_kg_k", "dt_s", "power_on_w"):
        check_range(f"HeaterParams.{name}", v[name] > 0, "> 0", v[name])
    for name in ("h_w_per_m2_k", "area_m2", "alpha_per_j", "beta_per_c", "band_c"):
        check_range(f"HeaterParams.{name}", v[name] >= 0, ">= 0", v[name])
    for name in ("w_energy", "w_cost", "w_carbon", "w_comfort", "w_cold_l", "w_legionella"):
        check_range(f"HeaterParams.{name}", v[name] >= 0, ">= 0", v[name])
    for name, (lo, hi) in STATIC_RANGES.items():
        k = getattr(params, name)
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not lo <= k <= hi:
            raise ValueError(f"HeaterParams.{name} must be an integer in [{lo}, {hi}], got {k!r} "
                             f"(a static field: it sets the observation's shape)")
    if not isinstance(params.continuing, (bool, np.bool_)):
        raise ValueError(f"HeaterParams.continuing must be true or false (or 1 or 0), got {params.continuing!r}")
    validate_information(params, v["dt_s"])
    for name in WATER_FIELDS:
        check_range(f"HeaterParams.{name}", (v[name] > WATER_C[0]) & (v[name] < WATER_C[1]),
               f"in ({WATER_C[0]:g}, {WATER_C[1]:g}) degC (liquid water in a tank)", v[name])
    for name in ("legionella_hold_s", "legionella_period_s"):
        check_range(f"HeaterParams.{name}", v[name] > 0, "> 0", v[name])
    check_range("HeaterParams.tap_c", (v["tap_c"] >= 0) & (v["tap_c"] < WATER_C[1]),
                f"in [0, {WATER_C[1]:g}) degC (0, or at most mains_c: no tempering valve)", v["tap_c"])
    for name in ("id_loss_error", "id_rise_error"):
        check_range(f"HeaterParams.{name}", np.abs(v[name]) < MAX_ID_ERROR, f"in (-{MAX_ID_ERROR:g}, {MAX_ID_ERROR:g}) "
                    f"(a relative error of an identified constant)", v[name])
    check_range("HeaterParams.eta", (v["eta"] > 0) & (v["eta"] <= 1), "in (0, 1]", v["eta"])
    check_range("HeaterParams.ambient_c", (v["ambient_c"] > AMBIENT_C[0]) & (v["ambient_c"] < AMBIENT_C[1]),
           f"in ({AMBIENT_C[0]:g}, {AMBIENT_C[1]:g}) degC (where a tank stands)", v["ambient_c"])
    per_litre = v["power_on_w"] / v["mass_kg"]
    check_range("HeaterParams.power_on_w per litre (power_on_w / mass_kg)", per_litre <= MAX_W_PER_LITRE,
           f"<= {MAX_W_PER_LITRE:g} W per litre (1 kg); a heater that strong boils the water in a step", per_litre)
    loss = v["h_w_per_m2_k"] * v["area_m2"] * v["dt_s"] / (v["mass_kg"] * v["cp_j_per_kg_k"])
    check_range("HeaterParams.dt_s as a share of the loss time constant mass_kg*cp_j_per_kg_k/(h_w_per_m2_k*area_m2) "
           "(the loss factor)", loss <= MAX_LOSS_FACTOR,
           f"<= {MAX_LOSS_FACTOR:g} (the explicit step is inaccurate beyond; use a smaller dt_s)", loss)
    params.validate_extension()
    return params


def validate_task(task: Task) -> Task:
    """Raise ``ValueError`` naming the field and its allowed range; return task unchanged."""
    if not isinstance(task, Task):
        raise TypeError(f"task must be a jaxheat.Task, got {type(task).__name__}")
    if _is_traced(task):
        return task
    t0 = finite_values("Task.t0_c", task.t0_c)
    target = finite_values("Task.target_c", task.target_c)
    deadline = finite_values("Task.deadline_steps", task.deadline_steps)
    water = f"in ({WATER_C[0]:g}, {WATER_C[1]:g}) degC (liquid water in a tank)"
    check_range("Task.t0_c", (t0 > WATER_C[0]) & (t0 < WATER_C[1]), water, t0)
    check_range("Task.target_c", (target > WATER_C[0]) & (target < WATER_C[1]), water, target)
    check_range("Task.deadline_steps", (deadline >= 1) & (deadline == np.round(deadline)), "an integer >= 1", deadline)
    check_range("Task.deadline_steps", deadline <= 100_000, "<= 100000", deadline)
    age = finite_values("Task.legionella_age_s", 0.0 if task.legionella_age_s is None else task.legionella_age_s)
    check_range("Task.legionella_age_s", age >= 0, ">= 0 s", age)
    shapes = [np.shape(task.t0_c), np.shape(task.target_c), np.shape(task.deadline_steps), age.shape]
    for name in SIGNAL_FIELDS:
        if getattr(task, name) is None:
            continue
        signal = finite_values(f"Task.{name}", getattr(task, name))
        if name == "draw_l":
            check_range("Task.draw_l", signal >= 0, ">= 0 litres per step", signal)
        if name in CONDITION_FIELDS:
            check_range(f"Task.{name}", (signal > AMBIENT_C[0]) & (signal < AMBIENT_C[1]),
                        f"in ({AMBIENT_C[0]:g}, {AMBIENT_C[1]:g}) degC (the air where a tank stands)", signal)
        if signal.ndim == 0:
            continue
        if signal.shape[-1] < deadline.max():
            raise ValueError(f"Task.{name} must be a scalar or have a last (time) axis of length >= the deadline "
                             f"({int(deadline.max())} steps), got shape {signal.shape}")
        shapes.append(signal.shape[:-1])
    lengths = {name: np.shape(getattr(task, name))[-1] for name in ("price", "carbon")
               if getattr(task, name) is not None and np.ndim(getattr(task, name)) and np.shape(getattr(task, name))[-1] > 1}
    if len(set(lengths.values())) > 1:
        raise ValueError(f"Task.price and Task.carbon must cover the same steps (one time axis), got "
                         f"{lengths['price']} and {lengths['carbon']} steps; give both for the same hours")
    try:
        np.broadcast_shapes(*shapes)
    except ValueError:
        raise ValueError(f"Task fields must broadcast to one batch shape (a signal's last axis is time): got "
                         f"t0_c {shapes[0]}, target_c {shapes[1]}, deadline_steps {shapes[2]}, "
                         f"legionella_age_s {shapes[3]}, price {np.shape(task.price)}, carbon {np.shape(task.carbon)}, "
                         f"draw_l {np.shape(task.draw_l)}, ambient_c {np.shape(task.ambient_c)}, "
                         f"wetbulb_c {np.shape(task.wetbulb_c)}") from None
    return task


def validate_conditions(params: HeaterParams, task: Task) -> None:
    """``ValueError`` when a task's condition signal names a field the params lack (wet bulb
    on a tank that is not a heat pump) or a wet bulb lies above its ambient. Validates
    nothing under tracing."""
    if _is_traced((params, task)):
        return
    for name in task_conditions(task):
        if not hasattr(params, name):
            raise ValueError(f"Task.{name} is a condition of {name} in the params, which "
                             f"{type(params).__name__} does not have (it is a heat pump's: HeatPumpParams)")
    if task.wetbulb_c is not None:
        ambient = task.ambient_c if task.ambient_c is not None else params.ambient_c
        try:
            ok = np.asarray(task.wetbulb_c, np.float64) <= np.asarray(ambient, np.float64) + 1e-9
        except ValueError:
            return  # shapes that do not line up are refused by the batch checks
        check_range("Task.wetbulb_c", ok, "<= the ambient (Task.ambient_c, or HeaterParams.ambient_c) in every step",
                    task.wetbulb_c)


def validate_draws(params: HeaterParams, task: Task) -> None:
    """Raise ``ValueError`` if a step draws more than the tank holds (``draw_l > mass_kg``,
    1 litre taken as 1 kg). Validates nothing under tracing."""
    if task.draw_l is None or _is_traced((params, task)):
        return
    draw = np.asarray(task.draw_l, np.float64)
    mass = np.asarray(params.mass_kg, np.float64)
    mass = mass[..., None] if mass.ndim and draw.ndim else mass
    try:
        ok = draw <= mass
    except ValueError:
        return  # shapes that do not line up are refused by the batch checks
    check_range("Task.draw_l", ok, f"<= the tank's HeaterParams.mass_kg ({float(np.min(mass)):g} litres) in every step", draw)


TRUE_WORDS, FALSE_WORDS = ("true", "1", "yes", "on"), ("false", "0", "no", "off")


def field_value(name: str, value):
    """A HeaterParams field's value from text or JSON: a number for the float fields, an
    integer (``4``, ``"4"``, ``4.0``) for the forecast lengths, true or false (or 1/0) for
    ``continuing``; ``ValueError`` in one form: the field, what it must be, what it got."""
    text = value.strip() if isinstance(value, str) else value
    if name == "draw_information":
        if text not in DRAW_INFORMATION:
            raise ValueError(f"HeaterParams.draw_information must be one of {', '.join(DRAW_INFORMATION)}, "
                             f"got {value!r}")
        return text
    if name == "continuing":
        word = str(text).lower() if isinstance(text, (str, bool, int, float)) else None
        if isinstance(text, bool):
            return text
        if word in TRUE_WORDS or (not isinstance(text, str) and text == 1):
            return True
        if word in FALSE_WORDS or (not isinstance(text, str) and text == 0):
            return False
        raise ValueError(f"HeaterParams.continuing must be true or false (or 1 or 0), got {value!r}")
    if name in STATIC_RANGES:
        lo, hi = STATIC_RANGES[name]
        try:
            number = float(text)
        except (TypeError, ValueError):
            number = math.nan
        if isinstance(text, bool) or not (number == round(number) and lo <= number <= hi):
            raise ValueError(f"HeaterParams.{name} must be an integer in [{lo}, {hi}], got {value!r}")
        return int(number)
    if isinstance(text, bool):
        raise ValueError(f"HeaterParams.{name} must be a number, got {value!r}")
    try:
        return float(text)
    except (TypeError, ValueError):
        raise ValueError(f"HeaterParams.{name} must be a number, got {value!r}") from None


def params_from_overrides(items, base: HeaterParams | None = None) -> HeaterParams:
    """``["mass_kg=80", "forecast_steps=4"]`` (or a dict) -> validated HeaterParams; any field,
    static ones included (:func:`field_value`); ``ValueError`` names the field."""
    fields = [f for f in HeaterParams.__dataclass_fields__]
    pairs = list(items.items()) if isinstance(items, dict) else []
    for item in ([] if isinstance(items, dict) else (items or [])):
        name, sep, value = str(item).partition("=")
        if not sep:
            raise ValueError(f"a params override is NAME=VALUE with NAME one of {fields}, got {item!r}")
        pairs.append((name.strip(), value.strip()))
    values = {}
    for name, value in pairs:
        if name not in fields:
            raise ValueError(f"a params override is NAME=VALUE with NAME one of {fields}, got unknown {name!r}")
        values[name] = field_value(name, value)
    return validate_params((base or HeaterParams()).replace(**values))


def read_param_file(path) -> dict:
    """``{field: value}`` from a JSON file of HeaterParams fields: a flat object, or the
    ``{"params": {...}}`` that ``jaxheat identify`` writes. ``ValueError`` names the file."""
    try:
        data = json.loads(Path(path).read_text())
    except OSError as err:
        raise ValueError(f"cannot read param file {path}: {err.strerror or err}") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ValueError(f"param file {path} is not JSON ({err})") from None
    if isinstance(data, dict) and isinstance(data.get("params"), dict):
        data = data["params"]
    if not isinstance(data, dict):
        raise ValueError(f"param file {path} must hold a JSON object of HeaterParams fields, got {type(data).__name__}")
    allowed = list(HeaterParams.__dataclass_fields__)
    unknown = sorted(set(data) - set(allowed))
    if unknown:
        raise ValueError(f"param file {path}: unknown field(s) {unknown}; allowed: {allowed}")
    try:
        return {name: field_value(name, value) for name, value in data.items()}
    except ValueError as err:
        raise ValueError(f"param file {path}: {err}") from None


def load_params(param_file=None, overrides=None, base: HeaterParams | None = None) -> HeaterParams:
    """HeaterParams from ``base`` (default: the paper's), then a JSON ``param_file``, then
    ``NAME=VALUE`` overrides; validated."""
    base = HeaterParams() if base is None else base
    if param_file:
        try:
            base = validate_params(base.replace(**read_param_file(param_file)))
        except ValueError as err:
            raise ValueError(str(err) if str(err).startswith("param file") else f"param file {param_file}: {err}") from None
    return params_from_overrides(overrides or [], base=base)


def as_task(task: Task) -> Task:
    """Validated task with float32 temperatures and int32 deadline."""
    validate_task(task)
    return Task(
        t0_c=jnp.asarray(task.t0_c, jnp.float32),
        target_c=jnp.asarray(task.target_c, jnp.float32),
        deadline_steps=jnp.asarray(task.deadline_steps, jnp.int32),
        price=None if task.price is None else jnp.asarray(task.price, jnp.float32),
        carbon=None if task.carbon is None else jnp.asarray(task.carbon, jnp.float32),
        draw_l=None if task.draw_l is None else jnp.asarray(task.draw_l, jnp.float32),
        legionella_age_s=None if task.legionella_age_s is None else jnp.asarray(task.legionella_age_s, jnp.float32),
        **{name: jnp.asarray(getattr(task, name), jnp.float32) for name in task_conditions(task)},
    )


def batch_axes(tree):
    """``vmap`` in_axes for a params or task pytree: 0 for batched leaves, None for scalars.

    ``jax.vmap(f, in_axes=(batch_axes(params),))(params)`` maps over, say, only mass_kg.
    """
    return jax.tree.map(lambda x: 0 if jnp.ndim(x) > 0 else None, tree)
