"""Physical and reward constants, tasks and the training task distribution.

Defaults follow Table 1 of the paper and ``DESIGN.md`` section 1. Every field is a
pytree leaf, so ``jax.vmap`` works over tank mass, ambient or power just as over the
initial temperature of a task.
"""

from __future__ import annotations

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


@struct.dataclass
class Task:
    """One episode: start temperature, target temperature and deadline (in steps)."""

    t0_c: Any = 20.0
    target_c: Any = 60.0
    deadline_steps: Any = 60


PARAM_FIELDS = tuple(HeaterParams.__dataclass_fields__)
TASK_FIELDS = tuple(Task.__dataclass_fields__)


@struct.dataclass
class TaskDistribution:
    """Uniform ranges tasks are drawn from (the training distribution); bounds inclusive."""

    t0_c: tuple[float, float] = struct.field(pytree_node=False, default=(10.0, 30.0))
    target_c: tuple[float, float] = struct.field(pytree_node=False, default=(40.0, 80.0))
    deadline_steps: tuple[int, int] = struct.field(pytree_node=False, default=(30, 90))

    def __post_init__(self):
        for name in ("t0_c", "target_c", "deadline_steps"):
            lo, hi = getattr(self, name)
            if not (np.isfinite(lo) and np.isfinite(hi)) or lo > hi:
                raise ValueError(f"TaskDistribution.{name} must be a finite (low, high) with low <= high, got {(lo, hi)}")
        lo, hi = self.deadline_steps
        if int(lo) != lo or int(hi) != hi or lo < 1:
            raise ValueError(f"TaskDistribution.deadline_steps must be integers >= 1, got {(lo, hi)}")

    def sample(self, key: jax.Array, shape: tuple[int, ...] = ()) -> Task:
        """Draw tasks of the given batch shape."""
        k0, k1, k2 = jax.random.split(key, 3)
        t0 = jax.random.uniform(k0, shape, minval=self.t0_c[0], maxval=self.t0_c[1])
        target = jax.random.uniform(k1, shape, minval=self.target_c[0], maxval=self.target_c[1])
        deadline = jax.random.randint(k2, shape, int(self.deadline_steps[0]), int(self.deadline_steps[1]) + 1)
        return Task(t0_c=t0, target_c=target, deadline_steps=deadline)

    @property
    def max_deadline(self) -> int:
        return int(self.deadline_steps[1])


# ----------------------------------------------------------------------------------
# Validation (host side, on concrete values; silently skipped under tracing).
# ----------------------------------------------------------------------------------

def _is_traced(tree) -> bool:
    return any(isinstance(leaf, jax.core.Tracer) for leaf in jax.tree.leaves(tree))


def _values(name: str, value) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return arr


def _check(name: str, ok: np.ndarray, allowed: str, value) -> None:
    if not np.all(ok):
        bad = np.asarray(value)
        shown = bad.item() if bad.ndim == 0 else bad[~np.broadcast_to(ok, bad.shape)][:3]
        raise ValueError(f"{name} must be {allowed}, got {shown!r}")


def validate_params(params: HeaterParams) -> HeaterParams:
    """Raise ``ValueError`` naming the field and its allowed range; return params unchanged."""
    if not isinstance(params, HeaterParams):
        raise TypeError(f"params must be a jaxheat.HeaterParams, got {type(params).__name__}")
    if _is_traced(params):
        return params
    v = {name: _values(f"HeaterParams.{name}", getattr(params, name)) for name in params.__dataclass_fields__}
    for name in ("mass_kg", "cp_j_per_kg_k", "dt_s", "power_on_w"):
        _check(f"HeaterParams.{name}", v[name] > 0, "> 0", v[name])
    for name in ("h_w_per_m2_k", "area_m2", "alpha_per_j", "beta_per_c", "band_c"):
        _check(f"HeaterParams.{name}", v[name] >= 0, ">= 0", v[name])
    _check("HeaterParams.eta", (v["eta"] > 0) & (v["eta"] <= 1), "in (0, 1]", v["eta"])
    _check("HeaterParams.ambient_c", (v["ambient_c"] > -273.15) & (v["ambient_c"] < 1000), "in (-273.15, 1000) degC", v["ambient_c"])
    loss = v["h_w_per_m2_k"] * v["area_m2"] * v["dt_s"] / (v["mass_kg"] * v["cp_j_per_kg_k"])
    _check("HeaterParams loss factor h_w_per_m2_k*area_m2*dt_s/(mass_kg*cp_j_per_kg_k)", loss < 1,
           "< 1 (explicit Euler is unstable otherwise; use a smaller dt_s or a larger mass_kg)", loss)
    return params


def validate_task(task: Task) -> Task:
    """Raise ``ValueError`` naming the field and its allowed range; return task unchanged."""
    if not isinstance(task, Task):
        raise TypeError(f"task must be a jaxheat.Task, got {type(task).__name__}")
    if _is_traced(task):
        return task
    t0 = _values("Task.t0_c", task.t0_c)
    target = _values("Task.target_c", task.target_c)
    deadline = _values("Task.deadline_steps", task.deadline_steps)
    _check("Task.t0_c", (t0 > -273.15) & (t0 < 1000), "in (-273.15, 1000) degC", t0)
    _check("Task.target_c", (target > -273.15) & (target < 1000), "in (-273.15, 1000) degC", target)
    _check("Task.deadline_steps", (deadline >= 1) & (deadline == np.round(deadline)), "an integer >= 1", deadline)
    _check("Task.deadline_steps", deadline <= 100_000, "<= 100000", deadline)
    return task


def params_from_overrides(items, base: HeaterParams | None = None) -> HeaterParams:
    """``["mass_kg=80", "ambient_c=15"]`` (or a dict) -> validated HeaterParams; ``ValueError`` names the field."""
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
        try:
            values[name] = float(value)
        except (TypeError, ValueError):
            raise ValueError(f"HeaterParams.{name} needs a number, got {value!r}") from None
    return validate_params((base or HeaterParams()).replace(**values))


def as_task(task: Task) -> Task:
    """Validated task with float32 temperatures and int32 deadline."""
    validate_task(task)
    return Task(
        t0_c=jnp.asarray(task.t0_c, jnp.float32),
        target_c=jnp.asarray(task.target_c, jnp.float32),
        deadline_steps=jnp.asarray(task.deadline_steps, jnp.int32),
    )


def batch_axes(tree):
    """``vmap`` in_axes for a params or task pytree: 0 for batched leaves, None for scalars.

    ``jax.vmap(f, in_axes=(batch_axes(params),))(params)`` maps over, say, only mass_kg.
    """
    return jax.tree.map(lambda x: 0 if jnp.ndim(x) > 0 else None, tree)
