"""Physical and reward constants of a tank: :class:`HeaterParams`, its checks and how it is read from text.

Defaults follow Table 1 of the paper and ``DESIGN.md`` section 1. Every field is a
pytree leaf, so ``jax.vmap`` works over tank mass, ambient or power just as over the
initial temperature of a task.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
from flax import struct

from jaxheat.core.checks import check_range, finite_values, is_traced
from jaxheat.core.tank import step_kwh, tank_ratios

# Fields HeaterParams held before the specs (stage four), and the spec that holds each now
# (jaxheat.episode.specs): the params hold physics and reward weights only.
MODE_FIELDS = {
    "continuing": "EpisodeSpec(continuing=True)",
    "forecast_steps": "ObservationSpec(forecast_steps=k)",
    "draw_forecast_bins": "ObservationSpec(draw_forecast_bins=b)",
    "draw_bin_steps": "ObservationSpec(draw_bin_steps=n)",
    "draw_information": "ObservationSpec(information=jaxheat.HISTORY)",
}


def mode_field_message(owner: str, names) -> str:
    """Why ``owner`` refuses the mode fields ``names``, and the spec to use instead."""
    where = "; ".join(f"{name}: {MODE_FIELDS[name]}" for name in names)
    return (
        f"{owner} has no field {', '.join(repr(n) for n in names)}: how an episode runs and what its observation "
        f"shows are specs, passed as episode= and observation= to jaxheat.reset, step, observe, evaluate and the "
        f"Gymnasium envs ({where}; jaxheat.episode.specs; a scenario gives both: scenarios.make(name).episode, "
        f".observation)"
    )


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

    def __new__(cls, *args, **fields):
        moved = sorted(set(fields) & set(MODE_FIELDS))
        if moved:
            raise TypeError(mode_field_message(cls.__name__, moved))
        return super().__new__(cls)

    def validate_extension(self) -> None:
        """Checks of a subclass's own fields (a plant model's params), run last by
        :func:`validate_params` on concrete values; raise ``ValueError`` naming the field."""

    # Derived quantities (plain functions of the fields, jit-friendly).
    @property
    def loss_factor(self):
        """hA*dt/(m*cp): fraction of the excess over ambient lost per step (:func:`tank_ratios`)."""
        return tank_ratios(lambda name: getattr(self, name))[0]

    @property
    def heat_rise_c(self):
        """Temperature rise from one on-step of delivered heat, eta*P*dt/(m*cp), in degC (:func:`tank_ratios`)."""
        return tank_ratios(lambda name: getattr(self, name))[1]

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
        """Metered energy of one on-step, P*dt/3.6e6, in kWh: what price and carbon are per (:func:`step_kwh`)."""
        return step_kwh(lambda name: getattr(self, name))


HOME_TANK = dict(mass_kg=150.0, h_w_per_m2_k=2.0 / 1.5, power_on_w=3000.0)  # h*A = 2 W/K with the 1.5 m2 area
# The home tanks' ranges (the home scenario's tank set and the fleet's homes): 80-300 L, h*A 1-4 W/K,
# 1.5-4.5 kW, indoors at 15-25 degC, eta 0.95.
HOME_TANK_RANGES = dict(
    mass_kg=(80.0, 300.0),
    loss_w_per_k=(1.0, 4.0),
    power_on_w=(1500.0, 4500.0),
    ambient_c=(15.0, 25.0),
    eta=(0.95, 0.95),
)


def home_tank(base: "HeaterParams | None" = None, **overrides) -> "HeaterParams":
    """A realistic domestic cylinder for long horizons: 150 L (150 kg), h*A = 2 W/K, 3 kW.

    It loses heat with a time constant m*cp/(h*A) of 87 h (the paper's tank: 46 min), so
    it can store heat bought early; 0.55 degC per on-step of 120 s, 0.1 kWh metered.
    Other fields are ``base``'s (default: the paper's), then ``overrides``.
    """
    return validate_params((base or HeaterParams()).replace(**{**HOME_TANK, **overrides}))


PARAM_FIELDS = tuple(HeaterParams.__dataclass_fields__)  # every field is a float leaf
# Physical plausibility (README "Inputs, runs and files"): what a domestic tank can be.
AMBIENT_C = (-40.0, 60.0)  # where a tank stands, degC (exclusive)
WATER_C = (0.0, 100.0)  # liquid water: start, target, mains, cut-out and comfort temperatures (exclusive)
WATER_FIELDS = ("mains_c", "t_min_c", "legionella_c", "max_temp_c")
MAX_W_PER_LITRE = 500.0  # heater power per litre (kg) of water
MAX_ID_ERROR = 0.5  # |relative error| of an identified constant a controller is told
MAX_LOSS_FACTOR = 0.2  # dt_s at most this share of the loss time constant m*cp/(h*A)


def leaf_fields(params: HeaterParams) -> tuple[str, ...]:
    """The float leaves of params' own class (a plant model's params may add fields)."""
    return tuple(name for name, f in type(params).__dataclass_fields__.items() if f.metadata.get("pytree_node", True))


def static_fields(params: HeaterParams) -> dict:
    """The static (shape-setting) fields of a plant model's params, as keywords (a stratified
    tank's ``nodes``; HeaterParams itself has none)."""
    leaves = leaf_fields(params)
    return {name: getattr(params, name) for name in type(params).__dataclass_fields__ if name not in leaves}


def validate_params(params: HeaterParams) -> HeaterParams:
    """Raise ``ValueError`` naming the field and its allowed range; return params unchanged."""
    if not isinstance(params, HeaterParams):
        raise TypeError(f"params must be a jaxheat.HeaterParams, got {type(params).__name__}")
    if is_traced(params):
        return params
    v = {name: finite_values(f"HeaterParams.{name}", getattr(params, name)) for name in PARAM_FIELDS}
    for name in ("mass_kg", "cp_j_per_kg_k", "dt_s", "power_on_w"):
        check_range(f"HeaterParams.{name}", v[name] > 0, "> 0", v[name])
    for name in ("h_w_per_m2_k", "area_m2", "alpha_per_j", "beta_per_c", "band_c"):
        check_range(f"HeaterParams.{name}", v[name] >= 0, ">= 0", v[name])
    for name in ("w_energy", "w_cost", "w_carbon", "w_comfort", "w_cold_l", "w_legionella"):
        check_range(f"HeaterParams.{name}", v[name] >= 0, ">= 0", v[name])
    for name in WATER_FIELDS:
        check_range(
            f"HeaterParams.{name}",
            (v[name] > WATER_C[0]) & (v[name] < WATER_C[1]),
            f"in ({WATER_C[0]:g}, {WATER_C[1]:g}) degC (liquid water in a tank)",
            v[name],
        )
    for name in ("legionella_hold_s", "legionella_period_s"):
        check_range(f"HeaterParams.{name}", v[name] > 0, "> 0", v[name])
    check_range(
        "HeaterParams.tap_c",
        (v["tap_c"] >= 0) & (v["tap_c"] < WATER_C[1]),
        f"in [0, {WATER_C[1]:g}) degC (0, or at most mains_c: no tempering valve)",
        v["tap_c"],
    )
    for name in ("id_loss_error", "id_rise_error"):
        check_range(
            f"HeaterParams.{name}",
            np.abs(v[name]) < MAX_ID_ERROR,
            f"in (-{MAX_ID_ERROR:g}, {MAX_ID_ERROR:g}) (a relative error of an identified constant)",
            v[name],
        )
    check_range("HeaterParams.eta", (v["eta"] > 0) & (v["eta"] <= 1), "in (0, 1]", v["eta"])
    check_range(
        "HeaterParams.ambient_c",
        (v["ambient_c"] > AMBIENT_C[0]) & (v["ambient_c"] < AMBIENT_C[1]),
        f"in ({AMBIENT_C[0]:g}, {AMBIENT_C[1]:g}) degC (where a tank stands)",
        v["ambient_c"],
    )
    per_litre = v["power_on_w"] / v["mass_kg"]
    check_range(
        "HeaterParams.power_on_w per litre (power_on_w / mass_kg)",
        per_litre <= MAX_W_PER_LITRE,
        f"<= {MAX_W_PER_LITRE:g} W per litre (1 kg); a heater that strong boils the water in a step",
        per_litre,
    )
    loss = v["h_w_per_m2_k"] * v["area_m2"] * v["dt_s"] / (v["mass_kg"] * v["cp_j_per_kg_k"])
    check_range(
        "HeaterParams.dt_s as a share of the loss time constant mass_kg*cp_j_per_kg_k/(h_w_per_m2_k*area_m2) "
        "(the loss factor)",
        loss <= MAX_LOSS_FACTOR,
        f"<= {MAX_LOSS_FACTOR:g} (the explicit step is inaccurate beyond; use a smaller dt_s)",
        loss,
    )
    params.validate_extension()
    return params


def field_value(name: str, value):
    """A HeaterParams field's value from text or JSON: a number; ``ValueError`` in one form: the
    field, what it must be, what it got (a mode field of before names the spec it moved to)."""
    if name in MODE_FIELDS:
        raise ValueError(mode_field_message("HeaterParams", [name]))
    text = value.strip() if isinstance(value, str) else value
    if isinstance(text, bool):
        raise ValueError(f"HeaterParams.{name} must be a number, got {value!r}")
    try:
        return float(text)
    except (TypeError, ValueError):
        raise ValueError(f"HeaterParams.{name} must be a number, got {value!r}") from None


def params_from_overrides(items, base: HeaterParams | None = None) -> HeaterParams:
    """``["mass_kg=80", "w_cost=1"]`` (or a dict) -> validated HeaterParams (:func:`field_value`);
    ``ValueError`` names the field."""
    fields = [f for f in HeaterParams.__dataclass_fields__]
    pairs = list(items.items()) if isinstance(items, dict) else []
    for item in [] if isinstance(items, dict) else (items or []):
        name, sep, value = str(item).partition("=")
        if not sep:
            raise ValueError(f"a params override is NAME=VALUE with NAME one of {fields}, got {item!r}")
        pairs.append((name.strip(), value.strip()))
    values = {}
    for name, value in pairs:
        if name in MODE_FIELDS:
            raise ValueError(mode_field_message("HeaterParams", [name]))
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
    moved = sorted(set(data) & set(MODE_FIELDS))
    if moved:
        raise ValueError(f"param file {path}: {mode_field_message('HeaterParams', moved)}")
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
            raise ValueError(
                str(err) if str(err).startswith("param file") else f"param file {param_file}: {err}"
            ) from None
    return params_from_overrides(overrides or [], base=base)
