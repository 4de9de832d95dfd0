"""The stratified tank (jaxheat.plants.stratified): one node is the paper's lumped tank bit for bit,
n nodes agree with the float64 reference step by step, heat is conserved, plug flow and
inversion mixing do what docs/plants.md says, and bad fields are refused by name."""

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from jaxheat.controllers import BangBang, Optimal, PlanWith, Thermostat
from jaxheat.core.params import HeaterParams, validate_params
from jaxheat.core.tasks import Task
from jaxheat.episode.env import init_state, reset, step
from jaxheat.episode.reference import ReferenceHeaterEnv, ReferenceStratifiedTank
from jaxheat.episode.specs import CONTINUING
from jaxheat.evaluation.evaluator import evaluate
from jaxheat.plants.base import plant_for
from jaxheat.plants.stratified import (
    StratifiedParams,
    mix_inversions,
    node_capacity_j_per_k,
    node_loss_w_per_k,
    plug_flow,
    served_temp_c,
)
from jaxheat.scenarios import paper
from tests.budget import examples


@pytest.mark.parametrize(
    "controller", [BangBang(), pytest.param(PlanWith(Optimal(), HeaterParams()), marks=pytest.mark.slow, id="optimum")]
)
def test_one_node_is_the_lumped_tank_bit_for_bit_on_the_papers_tasks(controller):
    tasks = paper.held_out_tasks()
    lumped = evaluate(controller, HeaterParams(), tasks, with_optimum=False)
    one_node = evaluate(controller, StratifiedParams(nodes=1), tasks, with_optimum=False)
    for name, value in lumped.metrics.items():
        np.testing.assert_array_equal(np.asarray(one_node.metrics[name]), np.asarray(value), err_msg=name)


def test_one_node_with_draws_steps_as_the_lumped_tank_bit_for_bit():
    rng = np.random.default_rng(3)
    draws = jnp.asarray(rng.choice([0.0, 0.0, 0.0, 4.0, 12.0], size=(8, 120)), jnp.float32)
    task = Task(t0_c=jnp.linspace(30.0, 70.0, 8), target_c=60.0, deadline_steps=120, draw_l=draws)
    lumped, one = HeaterParams(), StratifiedParams(nodes=1)
    a, b = init_state(task, lumped), init_state(task, one)
    actions = jnp.asarray(rng.integers(0, 2, (120, 8)))
    jit_step = jax.jit(partial(step, episode=CONTINUING))
    for action in actions:
        a, _, ra, _, ia = jit_step(lumped, a, action)
        b, _, rb, _, ib = jit_step(one, b, action)
        np.testing.assert_array_equal(np.asarray(b.temp_c), np.asarray(a.temp_c))
        np.testing.assert_array_equal(np.asarray(rb), np.asarray(ra))
        for name in ia:
            np.testing.assert_array_equal(np.asarray(ib[name]), np.asarray(ia[name]), err_msg=name)


tanks = st.fixed_dictionaries(
    dict(
        nodes=st.integers(2, 16),
        mass_kg=st.floats(60.0, 300.0),
        h_w_per_m2_k=st.floats(0.5, 3.0),
        height_m=st.floats(0.5, 1.8),
        power_on_w=st.floats(1500.0, 6000.0),
        dt_s=st.sampled_from([60.0, 120.0]),
        ambient_c=st.floats(5.0, 25.0),
        mains_c=st.floats(5.0, 15.0),
        lower_element_height=st.floats(0.0, 0.3),
        upper_element_height=st.one_of(st.none(), st.floats(0.6, 1.0)),
        sensor_height=st.floats(0.0, 1.0),
        tap_c=st.sampled_from([0.0, 40.0]),
    )
)


@settings(max_examples=examples(12), deadline=None)
@given(tanks, st.floats(12.0, 70.0), st.integers(0, 2**31 - 1), st.booleans())
def test_the_stratified_tank_agrees_with_the_reference_on_every_step(tank, t0, seed, weather):
    """... also with the ambient as a per-step condition (``weather``, Task.ambient_c)."""
    constants = {k: tank[k] for k in ("mass_kg", "h_w_per_m2_k", "power_on_w", "dt_s", "ambient_c", "mains_c")}
    shape = {
        k: tank[k]
        for k in ("nodes", "height_m", "lower_element_height", "upper_element_height", "sensor_height", "tap_c")
    }
    params = StratifiedParams(**constants, **shape, max_temp_c=95.0)
    try:
        validate_params(params)
    except ValueError:
        return  # a tank the explicit step refuses (too many nodes for its dt)
    rng = np.random.default_rng(seed)
    horizon = 90
    draws = rng.choice([0.0, 0.0, 0.0, 2.0, 8.0, 30.0], size=horizon)  # some larger than a node
    actions = rng.integers(0, 2, horizon)
    conditions = {"ambient_c": rng.uniform(-20.0, 40.0, horizon).astype(np.float32)} if weather else {}
    ref = ReferenceHeaterEnv(
        t0_c=t0,
        target_c=60.0,
        deadline_steps=horizon,
        continuing=True,
        max_temp_c=95.0,
        draw_l=draws,
        plant=ReferenceStratifiedTank(**shape),
        conditions=conditions,
        **constants,
    )
    ref_obs, _ = ref.reset(seed=0)
    state, obs = reset(
        jax.random.key(0), params, Task(t0, 60.0, horizon, draw_l=jnp.asarray(draws, jnp.float32), **conditions)
    )
    np.testing.assert_allclose(np.asarray(obs), ref_obs, atol=1e-4)
    jit_step = jax.jit(partial(step, episode=CONTINUING))
    for action in actions:
        r_obs, r_rew, _, r_trunc, r_info = ref.step(int(action))
        state, obs, reward, _, info = jit_step(params, state, int(action))
        np.testing.assert_allclose(np.asarray(state.plant.node_c), ref.plant.nodes_c, atol=2e-3)
        np.testing.assert_allclose(float(state.temp_c), ref.temp, atol=2e-3)
        np.testing.assert_allclose(float(reward), r_rew, atol=1e-5)
        for name in ("heat_wh", "elec_wh", "cold_l", "draw_l"):
            np.testing.assert_allclose(float(info[name]), r_info[name], rtol=1e-5, atol=1e-4, err_msg=name)
        np.testing.assert_allclose(float(info["deficit_cl"]), r_info["deficit_cl"], rtol=1e-4, atol=0.05)
        np.testing.assert_allclose(np.asarray(obs), r_obs, rtol=1e-5, atol=2e-3)
    assert r_trunc and bool(info["truncated"])


@settings(max_examples=examples(12), deadline=None)
@given(tanks, st.integers(0, 2**31 - 1))
def test_heat_in_is_heat_stored_plus_losses_and_a_draw_takes_what_it_serves(tank, seed):
    params = StratifiedParams(**tank, max_temp_c=99.0)
    try:
        validate_params(params)
    except ValueError:
        return
    model = plant_for(params)
    node_j_per_k = float(node_capacity_j_per_k(params))
    ua = np.asarray([float(u) for u in node_loss_w_per_k(params)])
    rng = np.random.default_rng(seed)
    state = model.init(params, jnp.float32(40.0))
    for _ in range(20):  # no draws: what the element gives is stored or lost (conduction and mixing move heat)
        before = np.asarray(state.node_c, np.float64)
        state, out = model.step(params, state, int(rng.integers(0, 2)), None)
        stored_j = float(np.sum(np.asarray(state.node_c, np.float64) - before)) * node_j_per_k
        lost_j = params.dt_s * float(np.sum(ua * (before - params.ambient_c)))
        assert abs(float(out.heat_wh) * 3600 - lost_j - stored_j) <= 2e-5 * node_j_per_k * params.nodes
    sealed = params.replace(h_w_per_m2_k=0.0, conductivity_w_per_m_k=0.0, upper_on_below_c=1.0, upper_off_c=1.0)
    for litres in rng.choice([1.0, 7.0, 30.0, 90.0], size=8):  # no losses: a draw takes the heat it serves
        before = np.asarray(state.node_c, np.float64)
        state, out = model.step(sealed, state, 0, jnp.float32(litres))
        hot = (
            litres
            if params.tap_c <= params.mains_c or before[0] <= params.tap_c
            else litres * (params.tap_c - params.mains_c) / (before[0] - params.mains_c)
        )
        drawn_j = hot * params.cp_j_per_kg_k * (float(out.served_c) - params.mains_c)
        stored_j = float(np.sum(np.asarray(state.node_c, np.float64) - before)) * node_j_per_k
        assert abs(stored_j + drawn_j) <= 2e-5 * node_j_per_k * params.nodes + 1e-5 * abs(drawn_j)


def test_inversion_mixing_conserves_heat_and_leaves_no_inversion():
    rng = np.random.default_rng(0)
    profiles = jnp.asarray(rng.uniform(10.0, 80.0, (200, 12)), jnp.float32)
    mixed = np.asarray(mix_inversions(profiles))
    assert np.all(np.diff(mixed, axis=-1) <= 1e-4)
    np.testing.assert_allclose(mixed.sum(-1), np.asarray(profiles).sum(-1), rtol=1e-5)
    stable = jnp.sort(profiles, axis=-1)[:, ::-1]
    np.testing.assert_allclose(np.asarray(mix_inversions(stable)), np.asarray(stable), rtol=1e-6)
    np.testing.assert_allclose(
        np.asarray(mix_inversions(jnp.array([50.0, 40.0, 60.0, 30.0, 35.0]))), [50.0, 50.0, 50.0, 32.5, 32.5]
    )


def test_a_draw_of_one_node_moves_the_profile_up_one_node_and_serves_the_top():
    profile = jnp.array([60.0, 55.0, 50.0, 45.0])
    np.testing.assert_allclose(np.asarray(plug_flow(profile, 25.0, 25.0, 10.0)), [55.0, 50.0, 45.0, 10.0])
    np.testing.assert_allclose(np.asarray(plug_flow(profile, 12.5, 25.0, 10.0)), [57.5, 52.5, 47.5, 27.5])
    assert float(served_temp_c(profile, 10.0, 25.0, 10.0)) == 60.0  # fits in the top node
    np.testing.assert_allclose(float(served_temp_c(profile, 50.0, 25.0, 10.0)), 57.5)  # the top two nodes
    np.testing.assert_allclose(float(served_temp_c(profile, 125.0, 25.0, 10.0)), (210.0 + 10.0) / 5)  # past the bottom


def test_a_cold_front_reaches_the_outlet_only_after_the_tank_has_been_drawn():
    """A hot, stratified tank serves hot water for most of its volume, where the lumped
    tank's outlet cools from the first litre: the reason the models' comfort differs."""
    params = validate_params(StratifiedParams(mass_kg=150.0, nodes=12, h_w_per_m2_k=2.0 / 1.5, dt_s=60.0))
    draws = jnp.full(12, 10.0)  # 120 litres, 80% of the tank, at 10 L/min
    task = Task(t0_c=60.0, target_c=60.0, deadline_steps=12, draw_l=draws)
    state = init_state(task, params)
    served = []
    for _ in range(12):
        state, _, _, _, info = step(params, state, 0, episode=CONTINUING)
        served.append(float(state.plant.node_c[0]))
    assert min(served[:8]) > 59.0  # 80 litres at full heat; then the front, smeared by the fractional shifts
    assert min(served) > 50.0
    lumped_params = HeaterParams(mass_kg=150.0, h_w_per_m2_k=2.0 / 1.5, dt_s=60.0)
    lumped = init_state(task, lumped_params)
    for _ in range(12):
        lumped, *_ = step(lumped_params, lumped, 0, episode=CONTINUING)
    assert float(lumped.temp_c) < 35.0  # 10 + 50 (1 - 10/150)^12


def test_the_upper_element_has_priority_when_the_top_is_cold():
    params = validate_params(
        StratifiedParams(mass_kg=150.0, nodes=12, upper_element_height=0.8, dt_s=60.0, power_on_w=3000.0)
    )
    state = init_state(Task(t0_c=20.0, target_c=60.0, deadline_steps=30), params)
    for _ in range(30):
        state, *_ = step(params, state, 1)
    nodes = np.asarray(state.plant.node_c)
    assert nodes[0] > 40.0 and nodes[-1] < 21.0  # heat stays above the upper element
    assert int(state.plant.upper_on) == 1


def test_a_thermostat_on_the_stratified_tank_reads_its_sensor():
    params = validate_params(StratifiedParams(mass_kg=150.0, h_w_per_m2_k=2.0 / 1.5, power_on_w=3000.0, dt_s=60.0))
    draws = jnp.zeros(720).at[420:432].set(10.0)
    tasks = Task(t0_c=55.0, target_c=60.0, deadline_steps=720, draw_l=draws)
    ev = evaluate(Thermostat(setpoint_c=60.0, deadband_c=5.0), params, tasks, with_optimum=False, episode=CONTINUING)
    assert float(ev.metrics["cold_l"]) == 0.0
    assert 50.0 < float(ev.metrics["final_temp_c"]) <= 62.0


@pytest.mark.parametrize(
    "field, value, message",
    [
        ("nodes", 0, r"StratifiedParams.nodes must be an integer in \[1, 64\]"),
        ("sensor_height", 1.5, r"StratifiedParams.sensor_height must be a share of the tank's height in \[0, 1\]"),
        ("height_m", -1.0, r"StratifiedParams.height_m must be > 0 m"),
        ("upper_element_height", 0.1, r"upper_element_height 0.1 puts the upper element in the lower element's node"),
        ("upper_off_c", 30.0, r"StratifiedParams.upper_off_c must be >= upper_on_below_c"),
    ],
)
def test_bad_stratified_fields_are_refused_by_name(field, value, message):
    with pytest.raises(ValueError, match=message):
        validate_params(StratifiedParams(**{field: value}))


def test_too_many_nodes_for_the_step_is_refused_with_the_remedy():
    with pytest.raises(ValueError, match=r"conduction time constant.*use a smaller dt_s or fewer nodes"):
        validate_params(StratifiedParams(mass_kg=300.0, nodes=64, height_m=0.3, dt_s=600.0, h_w_per_m2_k=0.1))


def test_mcts_with_a_closed_form_rollout_is_refused_with_what_runs_instead():
    from jaxheat.controllers.mcts import MctsPlanner

    with pytest.raises(
        ValueError,
        match=r"MctsPlanner cannot run here.*StratifiedTank \(for its rollout leaf, "
        r"LatestStart\); a 'random' or 'zero' leaf",
    ):
        evaluate(MctsPlanner.create(), StratifiedParams(), Task(40.0, 60.0, 4), with_optimum=False)


@pytest.mark.parametrize("tap_c", [0.0, 40.0])
def test_one_node_is_the_lumped_tank_with_draws_through_the_valve_tempered_once(tap_c):
    """At one node the stratified tank is the lumped tank, bit for bit, with a tempering valve
    too: its draw used to be tempered twice (once here, once in the lumped step), which took
    15% off OCHRE's standard day's energy (tests/test_versus_ochre.py, slow tier)."""
    draws = jnp.zeros(60).at[10:14].set(12.0).at[40].set(30.0)
    task = Task(t0_c=55.0, target_c=60.0, deadline_steps=60, draw_l=draws)
    one = validate_params(StratifiedParams(nodes=1, tap_c=tap_c))
    lumped = validate_params(HeaterParams(**{n: getattr(one, n) for n in HeaterParams.__dataclass_fields__}))
    thermostat = Thermostat(setpoint_c=60.0, deadband_c=5.0)
    ours, theirs = (
        evaluate(thermostat, p, task, trajectory=True, with_optimum=False, episode=CONTINUING) for p in (one, lumped)
    )
    np.testing.assert_array_equal(ours.trajectory["temp_c"], theirs.trajectory["temp_c"])
    assert float(ours["elec_wh"]) == float(theirs["elec_wh"]) > 0
