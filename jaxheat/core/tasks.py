"""Tasks (one episode's start, target, deadline and signals), the task and tank distributions, and their checks."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from jaxheat.core.checks import check_range, finite_values, is_traced
from jaxheat.core.params import AMBIENT_C, MAX_ID_ERROR, WATER_C, HeaterParams, validate_params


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


TASK_FIELDS = ("t0_c", "target_c", "deadline_steps")  # the scalar fields of a task (and legionella_age_s, None: 0)


CONDITION_FIELDS = ("ambient_c", "wetbulb_c")  # per-step task fields that replace the params field of their name


SIGNAL_FIELDS = (
    "price",
    "carbon",
    "draw_l",
) + CONDITION_FIELDS  # the per-step fields of a task (time on the last axis)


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
                raise ValueError(
                    f"TaskDistribution.{name} must be a finite (low, high) with low <= high, got {(lo, hi)}"
                )
        lo, hi = self.deadline_steps
        if int(lo) != lo or int(hi) != hi or lo < 1:
            raise ValueError(f"TaskDistribution.deadline_steps must be integers >= 1, got {(lo, hi)}")
        for name, kind in (
            ("signals", "a jaxheat.world.signals.SignalBank"),
            ("draws", "a jaxheat.world.draws.DrawGenerator or DrawBank"),
        ):
            bank = getattr(self, name)
            if bank is None:
                continue
            horizon = getattr(bank, "horizon", None)
            if horizon is None or not callable(getattr(bank, "sample", None)):
                raise TypeError(f"TaskDistribution.{name} must be {kind}, got {type(bank).__name__}")
            if hi > horizon:
                raise ValueError(
                    f"TaskDistribution.{name} covers {horizon} steps, fewer than the longest deadline {int(hi)}"
                )
        lo_age, hi_age = self.legionella_age_s
        if not (np.isfinite(lo_age) and np.isfinite(hi_age)) or not 0 <= lo_age <= hi_age:
            raise ValueError(
                f"TaskDistribution.legionella_age_s must be a finite (low, high) with 0 <= low <= high, "
                f"got {self.legionella_age_s}"
            )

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
            task = task.replace(
                legionella_age_s=jax.random.uniform(jax.random.fold_in(key, 5), shape, minval=lo_age, maxval=hi_age)
            )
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
            raise ValueError(
                f"TankDistribution.identification_error must be in [0, {MAX_ID_ERROR / 3:.4g}) (a relative "
                f"standard deviation, cut at 3 sd), got {self.identification_error!r}"
            )
        unknown = set(self.log_uniform) - {"mass_kg", "loss_w_per_k", "power_on_w"}
        if unknown:
            raise ValueError(
                f"TankDistribution.log_uniform may name mass_kg, loss_w_per_k and power_on_w, got {sorted(unknown)}"
            )
        for name in TANK_FIELDS:
            value = getattr(self, name)
            try:
                lo, hi = (float(v) for v in value)
            except (TypeError, ValueError):
                raise ValueError(
                    f"TankDistribution.{name} must be a (low, high) pair of numbers, got {value!r}"
                ) from None
            if not (np.isfinite(lo) and np.isfinite(hi)) or lo > hi:
                raise ValueError(
                    f"TankDistribution.{name} must be a finite (low, high) with low <= high, got {value!r}"
                )
        for name in ("mass_kg", "loss_w_per_k", "power_on_w"):
            if getattr(self, name)[0] <= 0:
                raise ValueError(f"TankDistribution.{name} must have low > 0, got {getattr(self, name)!r}")
        if not (0 < self.eta[0] and self.eta[1] <= 1):
            raise ValueError(f"TankDistribution.eta must lie in (0, 1], got {self.eta!r}")
        if not (AMBIENT_C[0] < self.ambient_c[0] and self.ambient_c[1] < AMBIENT_C[1]):
            raise ValueError(
                f"TankDistribution.ambient_c must lie in ({AMBIENT_C[0]:g}, {AMBIENT_C[1]:g}) degC, "
                f"got {self.ambient_c!r}"
            )

    @classmethod
    def paper(cls, base: "HeaterParams | None" = None) -> "TankDistribution":
        """The one tank of ``base`` (default: the paper's), as a distribution."""
        base = base or HeaterParams()
        one = lambda v: (float(v), float(v))  # noqa: E731
        return cls(
            mass_kg=one(base.mass_kg),
            loss_w_per_k=one(base.h_w_per_m2_k * base.area_m2),
            power_on_w=one(base.power_on_w),
            ambient_c=one(base.ambient_c),
            eta=one(base.eta),
        )

    def check_base(self, base: HeaterParams) -> HeaterParams:
        """Validate ``base`` and that the extreme tank (lightest, leakiest, strongest) is valid
        with its dt: stable, and at most 500 W per litre."""
        validate_params(base)
        worst = base.replace(
            mass_kg=self.mass_kg[0],
            h_w_per_m2_k=self.loss_w_per_k[1] / float(base.area_m2),
            power_on_w=self.power_on_w[1],
        )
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

        drawn = dict(
            mass_kg=draw("mass_kg"),
            h_w_per_m2_k=draw("loss_w_per_k") / base.area_m2,
            power_on_w=draw("power_on_w"),
            ambient_c=draw("ambient_c"),
            eta=draw("eta"),
        )
        if self.identification_error > 0:
            errors = self.identification_error * jax.random.truncated_normal(
                jax.random.fold_in(key, 7), -3.0, 3.0, (2, *shape)
            )
            drawn.update(id_loss_error=errors[0], id_rise_error=errors[1])
        return jax.tree.map(lambda x: jnp.broadcast_to(jnp.asarray(x, jnp.float32), shape), base.replace(**drawn))


def validate_task(task: Task) -> Task:
    """Raise ``ValueError`` naming the field and its allowed range; return task unchanged."""
    if not isinstance(task, Task):
        raise TypeError(f"task must be a jaxheat.Task, got {type(task).__name__}")
    if is_traced(task):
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
            check_range(
                f"Task.{name}",
                (signal > AMBIENT_C[0]) & (signal < AMBIENT_C[1]),
                f"in ({AMBIENT_C[0]:g}, {AMBIENT_C[1]:g}) degC (the air where a tank stands)",
                signal,
            )
        if signal.ndim == 0:
            continue
        if signal.shape[-1] < deadline.max():
            raise ValueError(
                f"Task.{name} must be a scalar or have a last (time) axis of length >= the deadline "
                f"({int(deadline.max())} steps), got shape {signal.shape}"
            )
        shapes.append(signal.shape[:-1])
    lengths = {
        name: np.shape(getattr(task, name))[-1]
        for name in ("price", "carbon")
        if getattr(task, name) is not None and np.ndim(getattr(task, name)) and np.shape(getattr(task, name))[-1] > 1
    }
    if len(set(lengths.values())) > 1:
        raise ValueError(
            f"Task.price and Task.carbon must cover the same steps (one time axis), got "
            f"{lengths['price']} and {lengths['carbon']} steps; give both for the same hours"
        )
    try:
        np.broadcast_shapes(*shapes)
    except ValueError:
        raise ValueError(
            f"Task fields must broadcast to one batch shape (a signal's last axis is time): got "
            f"t0_c {shapes[0]}, target_c {shapes[1]}, deadline_steps {shapes[2]}, "
            f"legionella_age_s {shapes[3]}, price {np.shape(task.price)}, carbon {np.shape(task.carbon)}, "
            f"draw_l {np.shape(task.draw_l)}, ambient_c {np.shape(task.ambient_c)}, "
            f"wetbulb_c {np.shape(task.wetbulb_c)}"
        ) from None
    return task


def validate_conditions(params: HeaterParams, task: Task) -> None:
    """``ValueError`` when a task's condition signal names a field the params lack (wet bulb
    on a tank that is not a heat pump) or a wet bulb lies above its ambient. Validates
    nothing under tracing."""
    if is_traced((params, task)):
        return
    for name in task_conditions(task):
        if name not in type(params).__dataclass_fields__:
            raise ValueError(
                f"Task.{name} is a condition of {name} in the params, which "
                f"{type(params).__name__} does not have (it is a heat pump's: HeatPumpParams)"
            )
    if task.wetbulb_c is not None:
        ambient = task.ambient_c if task.ambient_c is not None else params.ambient_c
        try:
            ok = np.asarray(task.wetbulb_c, np.float64) <= np.asarray(ambient, np.float64) + 1e-9
        except ValueError:
            return  # shapes that do not line up are refused by the batch checks
        check_range(
            "Task.wetbulb_c",
            ok,
            "<= the ambient (Task.ambient_c, or HeaterParams.ambient_c) in every step",
            task.wetbulb_c,
        )


def validate_draws(params: HeaterParams, task: Task) -> None:
    """Raise ``ValueError`` if a step draws more than the tank holds (``draw_l > mass_kg``,
    1 litre taken as 1 kg). Validates nothing under tracing."""
    if task.draw_l is None or is_traced((params, task)):
        return
    draw = np.asarray(task.draw_l, np.float64)
    mass = np.asarray(params.mass_kg, np.float64)
    mass = mass[..., None] if mass.ndim and draw.ndim else mass
    try:
        ok = draw <= mass
    except ValueError:
        return  # shapes that do not line up are refused by the batch checks
    check_range(
        "Task.draw_l", ok, f"<= the tank's HeaterParams.mass_kg ({float(np.min(mass)):g} litres) in every step", draw
    )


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
