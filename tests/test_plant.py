"""Plant models (jaxheat.plants.base): the lumped tank is the first part, a new model plugs in
without editing the env, the evaluator sums each model's own energy, and the controllers
that solve the one-node closed form refuse a model without it, by name."""

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import struct
from hypothesis import given, settings
from hypothesis import strategies as st

import jaxheat
from jaxheat.controllers import BangBang, Constant, LatestStart, Optimal
from jaxheat.controllers.base import PlanWith, check_requirements
from jaxheat.core import reward
from jaxheat.core.params import HeaterParams
from jaxheat.core.tasks import Task
from jaxheat.episode.env import init_state, step
from jaxheat.evaluation.evaluator import evaluate
from jaxheat.plants.base import LumpedTank, PlantModel, PlantStep, plant_for, register_plant, transition_temp
from tests.budget import examples


@struct.dataclass
class ConvectiveParams(HeaterParams):
    """A toy tank whose loss grows as (T - Ta)^1.25 (natural convection): no closed form."""

    loss_exponent: Any = 1.25


class ConvectiveTank(PlantModel):
    """Three actions: off, half and full power."""

    num_actions = 3

    def init(self, params, t0_c):
        return jaxheat.plants.base.LumpedState(temp_c=jnp.asarray(t0_c, jnp.float32))

    def step(self, params, state, action, draw_l):
        share = jnp.asarray(action, jnp.float32) / 2.0
        excess = jnp.maximum(state.temp_c - params.ambient_c, 0.0)
        loss_w = params.h_w_per_m2_k * params.area_m2 * excess**params.loss_exponent
        heat_j = params.eta * params.power_on_w * share * params.dt_s
        temp = state.temp_c + (heat_j - loss_w * params.dt_s) / (params.mass_kg * params.cp_j_per_kg_k)
        elec_wh = params.power_on_w * share * params.dt_s / 3600.0
        out = PlantStep(
            heat_wh=heat_j / 3600.0, elec_wh=elec_wh, elec_kwh=elec_wh / 1000.0, served_c=state.temp_c, duty=share
        )
        return jaxheat.plants.base.LumpedState(temp_c=temp.astype(jnp.float32)), out

    def stored_heat_change_wh(self, params, start, end):
        return (end.temp_c - start.temp_c) * params.mass_kg * params.cp_j_per_kg_k / 3600.0

    def full_duty(self, params, state):
        return params.eta * params.power_on_w * params.dt_s / 3600.0, params.power_on_w * params.dt_s / 3.6e6


register_plant(ConvectiveParams, ConvectiveTank())
TASKS = Task(t0_c=jnp.array([20.0, 40.0, 55.0]), target_c=60.0, deadline_steps=jnp.array([60, 30, 10]))


def test_heater_params_step_with_the_lumped_tank():
    assert isinstance(plant_for(HeaterParams()), LumpedTank)
    params, state = HeaterParams(), init_state(TASKS)
    new, *_ = step(params, state, jnp.array([1, 0, 1]))
    np.testing.assert_array_equal(
        np.asarray(new.temp_c), np.asarray(transition_temp(params, state.temp_c, jnp.array([1.0, 0.0, 1.0])))
    )


@settings(max_examples=examples(60), deadline=None)
@given(
    power=st.floats(500.0, 9000.0),
    eta=st.floats(0.5, 1.0),
    price=st.floats(-0.5, 2.0),
    carbon=st.floats(0.0, 800.0),
    w_cost=st.floats(0.0, 50.0),
    w_carbon=st.floats(0.0, 0.01),
    on=st.integers(0, 1),
)
def test_the_lumped_tanks_factored_cost_is_the_metered_cost(power, eta, price, carbon, w_cost, w_carbon, on):
    params = HeaterParams(power_on_w=power, eta=eta, w_cost=w_cost, w_carbon=w_carbon)
    state = LumpedTank().init(params, 40.0)
    _, out = LumpedTank().step(params, state, jnp.int32(on), None)
    factored = LumpedTank().step_cost(params, state, price, carbon) * out.duty
    metered = reward.metered_step_cost(params, out.heat_wh, out.elec_kwh, price, carbon)
    np.testing.assert_allclose(float(factored), float(metered), rtol=1e-5, atol=1e-9)
    assert float(PlantModel.step_cost(LumpedTank(), params, state, price, carbon)) == pytest.approx(
        float(LumpedTank().step_cost(params, state, price, carbon)), rel=1e-5
    )


def test_a_new_plant_model_steps_and_is_scored_without_editing_the_env():
    params = ConvectiveParams(mass_kg=80.0)
    state = init_state(TASKS, params)
    heat = np.zeros(3)
    for t in range(60):
        state, _, _, _, info = step(params, state, jnp.array([2, 1, 0]))
        heat += np.asarray(info["heat_wh"])
    assert heat[2] == 0.0
    np.testing.assert_allclose(heat[0], 60 * params.eta * params.power_on_w * params.dt_s / 3600.0, rtol=1e-6)
    np.testing.assert_allclose(heat[1], 30 * 0.5 * params.eta * params.power_on_w * params.dt_s / 3600.0, rtol=1e-6)
    ev = evaluate(Constant(action=1), params, TASKS, with_optimum=False)  # action 1 of 0..2: half power
    half_step_wh = 0.5 * params.eta * params.power_on_w * params.dt_s / 3600.0
    np.testing.assert_allclose(ev["heat_wh"], np.asarray(TASKS.deadline_steps) * half_step_wh, rtol=1e-6)
    np.testing.assert_allclose(ev["peak_w"], 0.5 * params.power_on_w, rtol=1e-6)
    # its losses and its half power are not the lumped tank's: the same actions end elsewhere
    lumped = evaluate(Constant(action=1), HeaterParams(mass_kg=80.0), TASKS, with_optimum=False)
    assert np.all(ev["final_temp_c"] < lumped["final_temp_c"] - 1.0)
    np.testing.assert_allclose(
        ev["net_heat_wh"],
        ev["heat_wh"] - (ev["final_temp_c"] - np.asarray(TASKS.t0_c)) * 80.0 * params.cp_j_per_kg_k / 3600.0,
        rtol=1e-4,
        atol=1e-2,
    )


def test_closed_form_controllers_refuse_a_plant_without_it_naming_both():
    params = ConvectiveParams()
    for controller in (Optimal(), LatestStart()):
        with pytest.raises(
            ValueError, match=f"{type(controller).__name__} cannot run here.*closed form.*ConvectiveTank"
        ):
            evaluate(controller, params, TASKS, with_optimum=False)
    with pytest.raises(ValueError, match="regret's reference Optimal.*with_optimum=False"):
        evaluate(BangBang(), params, TASKS, with_optimum=True)
    with pytest.warns(UserWarning, match="no regret in these results: the regret's reference Optimal cannot run"):
        ev = evaluate(BangBang(), params, TASKS)  # the default: skipped, with the reason
    assert "regret" not in ev.metrics
    check_requirements(PlanWith(LatestStart(), HeaterParams()), params)  # it plans on a lumped model: allowed


def test_checkpoints_saved_before_the_plant_models_resume():
    from tests.corpus import cases
    from train import checkpoint
    from train.loop import Trainer
    from train.trainer import scenario_params

    config = cases.tiny_config("paper")
    meta, saved = checkpoint.read(cases.POLICIES / "paper.msgpack")
    assert "temp_c" in saved["env_state"]["env_state"]["env_state"]  # the old layout
    runner = checkpoint.restore(Trainer(config, scenario_params(config)).init(), saved)
    tally_state = runner.env_state.env_state
    np.testing.assert_array_equal(
        np.asarray(tally_state.env_state.temp_c), saved["env_state"]["env_state"]["env_state"]["temp_c"]
    )
    assert np.all(np.asarray(tally_state.heat_wh) == 0)
    assert jax.tree.structure(runner) == jax.tree.structure(Trainer(config, scenario_params(config)).init())


def test_a_checkpoint_gives_back_the_plant_it_was_trained_on():
    """A run records its params class (``params_class``), so `jaxheat evaluate --checkpoint`
    of a heat pump's run scores a heat pump; a run from before it was recorded gets its
    scenario's params class when the fields match; an unknown class is refused by name."""
    import dataclasses

    import pytest

    from jaxheat.plants.base import params_class_name
    from jaxheat.plants.heatpump import HeatPumpModeParams, HeatPumpParams
    from train.checkpoint import CheckpointError, params_of

    saved = dataclasses.asdict(HeatPumpModeParams(nodes=6))
    got = params_of({"params": saved, "params_class": params_class_name(HeatPumpModeParams)})
    assert type(got) is HeatPumpModeParams and got.nodes == 6
    older = params_of({"params": dataclasses.asdict(HeatPumpParams()), "config": {"scenario": "daily-heat-pump"}})
    assert type(older) is HeatPumpParams
    with pytest.raises(CheckpointError, match="no plant model is registered for params class 'mine:Tank'"):
        params_of({"params": saved, "params_class": "mine:Tank"})
