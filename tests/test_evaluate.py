import jax
import numpy as np
import pytest

from jaxheat import HeaterParams, Task, TaskDistribution
from jaxheat.controllers import ActionSequence, BangBang, Optimal
from jaxheat.evaluation.evaluator import evaluate


def test_any_batch_shape_of_tasks_and_params_broadcasts():
    tasks = Task(t0_c=np.array([[10.0], [20.0]]), target_c=60.0, deadline_steps=np.array([30, 45, 60]))
    ev = evaluate(BangBang(), HeaterParams(ambient_c=np.array([15.0, 20.0, 25.0])), tasks)
    assert ev["heat_wh"].shape == (2, 3)
    assert ev["regret"].shape == (2, 3)


def test_mixed_deadlines_in_one_batch_equal_separate_runs():
    tasks = TaskDistribution().sample(jax.random.key(0), (50,))
    batch = evaluate(BangBang(), HeaterParams(), tasks, with_optimum=False)
    for i in range(0, 50, 10):
        single = evaluate(
            BangBang(),
            HeaterParams(),
            Task(tasks.t0_c[i], tasks.target_c[i], tasks.deadline_steps[i]),
            with_optimum=False,
        )
        for name in ("episode_return", "heat_wh", "final_temp_c", "on_steps"):
            np.testing.assert_allclose(batch[name][i], single[name], rtol=1e-6)


def test_trajectory_records_temperatures_actions_and_a_valid_mask():
    ev = evaluate(
        ActionSequence.from_string("0011"), HeaterParams(), Task(20.0, 30.0, np.array([3, 4])), trajectory=True
    )
    traj = ev.trajectory
    assert traj["temp_c"].shape == (2, 5) and traj["action"].shape == (2, 4)
    np.testing.assert_array_equal(traj["valid"], [[1, 1, 1, 0], [1, 1, 1, 1]])
    np.testing.assert_array_equal(traj["action"], [[0, 0, 1, 0], [0, 0, 1, 1]])
    np.testing.assert_allclose(traj["temp_c"][:, 0], 20.0)
    np.testing.assert_allclose(traj["reward"].sum(-1), ev["episode_return"], rtol=1e-6)
    assert ev["on_steps"].tolist() == [1, 2]


def test_metrics_are_consistent_with_each_other():
    tasks = TaskDistribution().sample(jax.random.key(5), (500,))
    ev = evaluate(BangBang(), HeaterParams(), tasks)
    np.testing.assert_allclose(ev["heat_wh"], 190.0 * ev["on_steps"], rtol=1e-6)
    np.testing.assert_allclose(ev["elec_wh"], 200.0 * ev["on_steps"], rtol=1e-6)
    np.testing.assert_allclose(ev["regret"], ev["optimal_return"] - ev["episode_return"], rtol=1e-6)
    np.testing.assert_allclose(ev["excess_heat_wh"], ev["heat_wh"] - ev["optimal_heat_wh"])
    np.testing.assert_array_equal(ev["on_target"], np.abs(ev["terminal_error_c"]) <= 1.0)
    summary = ev.summary()
    assert summary["episodes"] == 500 and 0 <= summary["on_target_rate"] <= 1


def test_same_key_same_result_and_bad_controller_is_rejected():
    tasks = TaskDistribution().sample(jax.random.key(2), (20,))
    a = evaluate(Optimal(), HeaterParams(), tasks, jax.random.key(4))
    b = evaluate(Optimal(), HeaterParams(), tasks, jax.random.key(4))
    np.testing.assert_array_equal(a["episode_return"], b["episode_return"])
    with pytest.raises(TypeError, match="controller"):
        evaluate(object(), HeaterParams(), tasks)


def test_a_per_step_ambient_is_refused_by_the_closed_form_and_planned_through_a_model():
    """Task.ambient_c: the one-node closed form plans with a constant ambient, so the
    optimum and latest-start refuse it by name and the regret is skipped with a note; a
    PlanWith on a constant-ambient model runs, and a colder night costs bang-bang more heat."""
    import warnings

    from jaxheat.controllers import LatestStart, PlanWith

    params = HeaterParams()
    tasks = Task(t0_c=20.0, target_c=60.0, deadline_steps=60)
    cold = tasks.replace(ambient_c=np.full(60, 5.0, np.float32))
    with pytest.raises(
        ValueError,
        match=r"LatestStart cannot run here: its one-node closed form plans with the "
        r"params' constant ambient_c",
    ):
        evaluate(LatestStart(), params, cold)
    with pytest.raises(ValueError, match="the regret's reference Optimal cannot run here"):
        evaluate(BangBang(), params, cold, with_optimum=True)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        ev_cold = evaluate(BangBang(), params, cold)
    assert "regret" not in ev_cold.metrics and any("no regret" in str(w.message) for w in caught)
    ev_room = evaluate(BangBang(), params, tasks, with_optimum=False)
    assert float(ev_cold["heat_wh"]) > float(ev_room["heat_wh"])
    planned = evaluate(PlanWith(LatestStart(), params), params, cold)
    assert 0 < int(planned["on_steps"]) <= 60


def test_controllers_whose_fields_line_up_are_told_apart():
    """jax compares two flax.struct trees with the same fields as equal, whatever their
    classes; the evaluator passes the classes (jaxheat.core.pytrees.type_signature) to its jit as
    a static argument, so that such controllers never share a compiled run."""
    from jaxheat.controllers import CheapestSteps, LatestStart, PlanWith
    from jaxheat.core.pytrees import type_signature

    assert type_signature(LatestStart()) != type_signature(CheapestSteps())
    params = HeaterParams()
    assert type_signature(PlanWith(LatestStart(), params)) != type_signature(PlanWith(CheapestSteps(), params))
    assert type_signature((LatestStart(), params)) == type_signature((LatestStart(), params.replace(mass_kg=9.0)))


@pytest.mark.slow
def test_many_controllers_of_one_shape_each_run_their_own_code():
    """24 field-less controllers, each on for its own number of first steps, evaluated one
    after another in one process: without the static classes, 2 of them ran another's code."""
    import jax.numpy as jnp
    from flax import struct

    from jaxheat.controllers import Stateless

    def first_steps(i):
        def act(self, params, state, key):
            return jnp.asarray(state.time_step < i, jnp.int32)

        return struct.dataclass(type(f"FirstSteps{i}", (Stateless,), {"act": act, "__annotations__": {}}))

    tasks = Task(t0_c=20.0, target_c=60.0, deadline_steps=30)
    got = [int(evaluate(first_steps(i)(), HeaterParams(), tasks, with_optimum=False)["on_steps"]) for i in range(1, 25)]
    assert got == [min(i, 30) for i in range(1, 25)]
