"""Plant models: the tank and heater an episode steps, as registered parts.

A plant model owns the physics of one step; the episode around it (time, deadline,
truncation, the reward's weights, the signals, totals) is :mod:`jaxheat.episode.env`'s and
wraps any model. A model is an object with

* ``num_actions``: its action space, ``0 .. num_actions - 1`` (0 is off);
* ``capabilities`` (and ``capabilities_of(params)``, where a field takes one away): what
  controllers and fleets may rely on (:data:`CAPABILITIES`);
* ``init(params, t0_c) -> state``: its state, a pytree batched like ``t0_c``; the
  state's ``temp_c`` is the one temperature it shows a sensor, the thermostat and the
  observation read and the deadline penalty scores;
* ``step(params, state, action, draw_l) -> (state, PlantStep)``: one step of ``dt_s``
  with ``action`` (int, already 0 when the episode is over or the safety cut-out holds)
  and ``draw_l`` litres drawn in the step (None: a task without draws, stepped op for
  op as the paper's);
* ``stored_heat_change_wh(params, start, end)``: the heat the water gained in store
  between two states, for net heat;
* ``full_duty(params, state)``: the heat and kWh of a step at full duty, and
  ``step_cost(params, state, price, carbon)``: that step's energy, cost and carbon terms of
  the reward (:mod:`jaxheat.core.reward`); a step costs this times its ``duty`` (costs are linear
  in the duty within a step).

``PlantStep`` holds a step's delivered heat ``heat_wh``, metered ``elec_wh`` (and the
same in ``elec_kwh``, what prices are per), ``served_c``, the temperature its draw
was served at, which the comfort terms read, and ``duty``, the share of its rated input. Metered energy and heat are the model's
own, not on-steps times a constant, so a heat pump's COP fits the same protocol.

Which model steps a params pytree is registered by its type (:func:`register_plant`,
:func:`plant_for`): :class:`jaxheat.core.params.HeaterParams` is the lumped tank's.
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar

import jax
import jax.numpy as jnp
from flax import struct

from jaxheat.core import reward as reward_terms
from jaxheat.core.params import HeaterParams
from jaxheat.plants import physics

# What a plant may offer, by name (a plant model lists the ones it has).
CAPABILITIES = {
    "closed_form": "the one-node facts of jaxheat.plants.physics hold: the optimum and the heuristics solve it",
    "one_element": "it meters one element's power when on and heats only when told: a fleet sums its load and a "
    "feeder limit holds",
}


@struct.dataclass
class PlantStep:
    """What one step of a plant delivered and metered (float32, batched like its state)."""

    heat_wh: Any  # heat delivered into the water
    elec_wh: Any  # electricity metered
    elec_kwh: Any  # the same in kWh: what price and carbon are per
    served_c: Any  # temperature the step's draw was served at
    duty: Any  # the share of its rated input it ran at: 0 or 1 for an element


class PlantModel:
    """Base of the plant protocol (see the module docstring); subclasses define the physics."""

    num_actions: ClassVar[int] = 2
    capabilities: ClassVar[frozenset[str]] = frozenset()

    def capabilities_of(self, params) -> frozenset[str]:
        """What controllers and fleets may rely on for these params (:data:`CAPABILITIES`): the
        class's ``capabilities``, or fewer where a params field takes one away."""
        return self.capabilities

    # False: a step costs step_cost(state) times its duty (the action only sets how much of
    # it runs); True: the action picks what runs, and heating_cost prices the step itself
    cost_by_step: ClassVar[bool] = False

    def init(self, params, t0_c) -> Any:
        raise NotImplementedError

    def step(self, params, state, action, draw_l) -> tuple[Any, PlantStep]:
        raise NotImplementedError

    def stored_heat_change_wh(self, params, start, end):
        """Heat the water gained in store from state ``start`` to ``end`` (Wh; net heat is the
        delivered heat less this)."""
        raise NotImplementedError

    def full_duty(self, params, state) -> tuple[Any, Any]:
        """``(heat_wh, elec_kwh)`` a step at full duty would deliver and meter from ``state``."""
        raise NotImplementedError

    def step_cost(self, params, state, price, carbon):
        """The reward cost of a step at full duty, ``w_energy*alpha*heat_J + (w_cost*price +
        w_carbon*carbon) * kWh`` (:func:`jaxheat.core.reward.metered_step_cost`); a step costs this
        times its duty."""
        heat_wh, elec_kwh = self.full_duty(params, state)
        return reward_terms.metered_step_cost(params, heat_wh, elec_kwh, price, carbon)

    def heating_cost(self, params, state, out: PlantStep, price, carbon):
        """The reward cost of the step that ran (``out``), for a model with ``cost_by_step``."""
        raise NotImplementedError


@struct.dataclass
class LumpedState:
    """The lumped tank's state: the whole tank at one temperature."""

    temp_c: Any  # float32 water temperature


def transition_temp(params: HeaterParams, temp_c, on) -> jax.Array:
    """:func:`jaxheat.plants.physics.transition_temp`: one forward-Euler step of the lumped tank."""
    return physics.transition_temp(params, temp_c, on)


def mix_draw(params: HeaterParams, temp_c, draw_l) -> jax.Array:
    """:func:`jaxheat.plants.physics.mix_draw`: a draw replaced by mains water."""
    return physics.mix_draw(params, temp_c, draw_l)


def tempered_litres(params, draw_l, outlet_c):
    """:func:`jaxheat.plants.physics.tempered_litres` on JAX: the tank's litres a tap draw takes."""
    return physics.tempered_litres(params, draw_l, outlet_c, jnp)


def one_node_params(params) -> HeaterParams:
    """The lumped tank with every :class:`HeaterParams` field of ``params`` (its tank, reward and day)."""
    return HeaterParams(**{f.name: getattr(params, f.name) for f in dataclasses.fields(HeaterParams)})


def lumped_next_temp(params, temp_c, on, draw_l):
    """:func:`jaxheat.plants.physics.lumped_next_temp` on JAX: the lumped tank one step on."""
    return physics.lumped_next_temp(params, temp_c, on, draw_l, jnp)


class LumpedTank(PlantModel):
    """The paper's one-node tank: heating and losses by :func:`transition_temp`, then the
    step's draw (its tank litres through the valve, :func:`tempered_litres`) mixed in by
    :func:`mix_draw`, served at the temperature before the step.
    An on-step delivers ``eta*P*dt`` and meters ``P*dt``."""

    capabilities = frozenset({"closed_form", "one_element"})

    def init(self, params, t0_c) -> LumpedState:
        return LumpedState(temp_c=jnp.asarray(t0_c, jnp.float32))

    def step(self, params, state: LumpedState, action, draw_l) -> tuple[LumpedState, PlantStep]:
        on = (jnp.asarray(action) != 0).astype(jnp.float32)
        temp = (
            transition_temp(params, state.temp_c, on)
            if draw_l is None
            else lumped_next_temp(params, state.temp_c, on, draw_l)
        )
        f32 = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
        out = PlantStep(
            heat_wh=f32(on * params.step_heat_wh),
            elec_wh=f32(on * params.step_elec_wh),
            elec_kwh=on * params.step_kwh,
            served_c=state.temp_c,
            duty=on,
        )
        return LumpedState(temp_c=temp.astype(jnp.float32)), out

    def stored_heat_change_wh(self, params, start: LumpedState, end: LumpedState):
        """``(T_end - T_start) * m*cp`` in Wh."""
        return (end.temp_c - start.temp_c) * params.mass_kg * params.cp_j_per_kg_k / 3600.0

    def full_duty(self, params, state: LumpedState):
        return params.step_heat_wh, params.step_kwh

    def step_cost(self, params, state: LumpedState, price, carbon):
        """The on-step cost ``c_t`` (:func:`jaxheat.core.reward.params_step_cost`), as the optimum and
        the heuristics use it: equal to the metered form of :meth:`PlantModel.step_cost`."""
        return reward_terms.params_step_cost(params, price, carbon)


_PLANTS: dict[type, PlantModel] = {}


def register_plant(params_type: type, model: PlantModel) -> None:
    """Step params of ``params_type`` (and its subclasses, unless they register their own) with ``model``."""
    if not isinstance(model, PlantModel):
        raise TypeError(f"a plant model must be a jaxheat.plants.base.PlantModel, got {type(model).__name__}")
    _PLANTS[params_type] = model


def actions_text(num_actions: int) -> str:
    """The actions a plant of ``num_actions`` takes, for error messages: "0 (off) or 1 (on)", "0 to 2"."""
    return "0 (off) or 1 (on)" if num_actions == 2 else f"0 to {num_actions - 1}"


def params_class_name(params_type: type) -> str:
    """``"module:QualName"`` of a params class, as a checkpoint records the tank it trained on."""
    return f"{params_type.__module__}:{params_type.__qualname__}"


# Where the library's params classes lived before the wings (stage four): saved runs and
# policy files name them so. (Spelled in parts, so that a rename of the modules leaves them be.)
MOVED_MODULES = {
    "jaxheat." + "params": "jaxheat.core.params",
    "jaxheat." + "stratified": "jaxheat.plants.stratified",
    "jaxheat." + "heatpump": "jaxheat.plants.heatpump",
}


def params_class(name: str) -> type:
    """The registered params class named ``"module:QualName"`` (:func:`params_class_name`;
    a module's name from before the wings, :data:`MOVED_MODULES`, is read as its new one).
    Only the library's own modules (``jaxheat.``) are imported for it; a class of another
    package is found once that package has registered it (``register_plant``)."""
    module, _, qualname = str(name).partition(":")
    if module in MOVED_MODULES:
        module = MOVED_MODULES[module]
        name = f"{module}:{qualname}"
    if module.startswith("jaxheat.") or module == "jaxheat":
        import importlib

        importlib.import_module(module)
    for params_type in _PLANTS:
        if params_class_name(params_type) == name:
            return params_type
    raise ValueError(
        f"no plant model is registered for params class {name!r}; import the package that registers it "
        f"(jaxheat.plants.base.register_plant) first"
    )


def plant_for(params) -> PlantModel:
    """The plant model registered for ``type(params)`` (or the nearest base class)."""
    for cls in type(params).__mro__:
        if cls in _PLANTS:
            return _PLANTS[cls]
    raise TypeError(
        f"no plant model is registered for params of type {type(params).__name__}; "
        "use jaxheat.plants.base.register_plant(ParamsType, model)"
    )


register_plant(HeaterParams, LumpedTank())
