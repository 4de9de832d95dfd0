import random

import jax
import numpy as np
import pytest

import jaxheat
from jaxheat import HeaterParams, Task
from jaxheat.controllers import LatestStart
from jaxheat.controllers.mcts import MctsConfig, MctsPlanner
from jaxheat.controllers.ucb_mcts import UcbMcts
from jaxheat.evaluation.evaluator import evaluate


@pytest.mark.parametrize(
    "policy, leaf",
    [("gumbel", "rollout")]
    + [  # the rest: test budget
        pytest.param(p, leaf, marks=pytest.mark.slow)
        for p, leaf in (
            ("gumbel", "zero"),
            ("gumbel", "random"),
            ("muzero", "zero"),
            ("muzero", "random"),
            ("muzero", "rollout"),
        )
    ],
)
def test_planner_returns_valid_actions_and_never_steps_past_the_deadline(policy, leaf):
    planner = MctsPlanner.create(MctsConfig(num_simulations=8, policy=policy, leaf=leaf, num_rollouts=2))
    tasks = Task(np.array([20.0, 25.0, 15.0]), 40.0, np.array([3, 7, 5]))
    ev = evaluate(planner, HeaterParams(), tasks, trajectory=True)
    actions, valid = ev.trajectory["action"], ev.trajectory["valid"].astype(bool)
    assert set(np.unique(actions)) <= {0, 1}
    assert np.all(actions[~valid] == 0)
    assert np.all(ev["regret"] >= -1e-4)


@pytest.mark.slow  # test budget: the corpus pins the planner bit for bit in the fast tier
def test_planner_is_reproducible_for_a_fixed_key():
    planner = MctsPlanner.create(MctsConfig(num_simulations=16, leaf="random", gumbel_scale=1.0))
    tasks = Task(np.array([20.0, 22.0]), 50.0, 12)
    a = evaluate(planner, HeaterParams(), tasks, jax.random.key(3), trajectory=True)
    b = evaluate(planner, HeaterParams(), tasks, jax.random.key(3), trajectory=True)
    np.testing.assert_array_equal(a.trajectory["action"], b.trajectory["action"])


@pytest.mark.slow  # test budget: the exact-tree test pins the search in the fast tier
def test_terminal_transitions_have_discount_zero_in_the_search():
    planner = MctsPlanner.create(MctsConfig(num_simulations=6, leaf="zero")).prepare(HeaterParams(), 1)
    state, _ = jaxheat.reset(jax.random.key(0), HeaterParams(), Task(20.0, 60.0, 1))
    states = jax.tree.map(lambda x: x[None], state)
    out = planner.search(HeaterParams(), states, jax.random.key(0))
    tree = out.search_tree
    expanded = np.asarray(tree.children_index[0, 0]) >= 0
    assert np.all(np.asarray(tree.children_discounts[0, 0])[expanded] == 0.0)
    # with one step left, off (error 40 C) beats on (error ~36.8 C plus energy)? on is better: 0.03*3.2 > 0.0127
    assert int(out.action[0]) == 1


def test_rollout_leaf_planner_reaches_the_optimum_on_the_canonical_case():
    planner = MctsPlanner.create(MctsConfig(num_simulations=64, leaf="rollout"))
    ev = evaluate(planner, HeaterParams(), Task(20.0, 60.0, np.array([30, 60])))
    assert np.all(ev["on_steps"] <= 18) and np.all(ev["on_target"])


def test_value_leaf_needs_a_critic_and_config_is_validated():
    with pytest.raises(ValueError, match="critic"):
        MctsPlanner.create(MctsConfig(leaf="value"))
    with pytest.raises(ValueError, match="num_simulations"):
        MctsConfig(num_simulations=0)
    with pytest.raises(ValueError, match="policy"):
        MctsConfig(policy="alphazero")


def brute_first_action_values(params, t0, target, deadline):
    import itertools

    k, q, c = float(params.loss_factor), float(params.heat_rise_c), float(params.step_energy_cost)
    best = {0: -np.inf, 1: -np.inf}
    for bits in itertools.product((0, 1), repeat=deadline):
        temp = t0
        for a in bits:
            temp = temp + q * a - k * (temp - 20.0)
        best[bits[0]] = max(best[bits[0]], -c * sum(bits) - 0.03 * abs(target - temp))
    return best


@pytest.mark.parametrize("t0, target", [(20.0, 32.0), (20.0, 21.0), (30.0, 45.0)])
def test_ucb1_reference_picks_the_clearly_better_first_action(t0, target):
    params = HeaterParams()
    best = brute_first_action_values(params, t0, target, 4)
    assert abs(best[0] - best[1]) > 0.01  # the gap is large
    physics = tuple(float(x) for x in UcbMcts.physics(params))
    action = UcbMcts(num_simulations=400, seed=0).plan(physics, t0, target, 4, random.Random(0))
    assert action == max(best, key=best.get)


def test_latest_start_heuristic_is_close_to_optimal():
    tasks = jaxheat.TaskDistribution().sample(jax.random.key(0), (500,))
    ev = evaluate(LatestStart(), HeaterParams(), tasks)
    assert ev["regret"].mean() < 0.02 and ev["on_target"].mean() > 0.9


@pytest.mark.parametrize("policy", ["gumbel", pytest.param("muzero", marks=pytest.mark.slow)])  # test budget
def test_search_builds_exactly_the_tree_and_action_of_the_installed_mctx(policy):
    """Our search (mctx's public API, batched backup) against mctx's own policy functions.

    If a new mctx release changes its search, this fails: pin mctx or follow the change.
    """
    import mctx

    from jaxheat.controllers import mcts

    planner = MctsPlanner.create(
        MctsConfig(num_simulations=48, policy=policy, leaf="rollout", gumbel_scale=1.0)
    ).prepare(HeaterParams(), 20)
    states = jaxheat.episode.env.init_state(Task(np.array([20.0, 35.0, 10.0], np.float32), 50.0, np.array([20, 9, 14])))
    root, recurrent_fn, key = planner.problem(HeaterParams(), states, jax.random.key(1))
    if policy == "gumbel":
        ours = mcts.gumbel_policy(HeaterParams(), key, root, recurrent_fn, 48, gumbel_scale=1.0)
        theirs = mctx.gumbel_muzero_policy(HeaterParams(), key, root, recurrent_fn, 48, gumbel_scale=1.0)
    else:
        ours = mcts.muzero_policy(HeaterParams(), key, root, recurrent_fn, 48)
        theirs = mctx.muzero_policy(
            HeaterParams(), key, root, recurrent_fn, 48, temperature=0.0, dirichlet_fraction=0.0
        )
    for name in (
        "node_visits",
        "node_values",
        "children_visits",
        "children_values",
        "children_rewards",
        "parents",
        "children_index",
        "action_from_parent",
        "raw_values",
    ):
        np.testing.assert_allclose(
            np.asarray(getattr(ours.search_tree, name)),
            np.asarray(getattr(theirs.search_tree, name)),
            rtol=1e-5,
            atol=1e-6,
            err_msg=name,
        )
    np.testing.assert_array_equal(np.asarray(ours.action), np.asarray(theirs.action))
    np.testing.assert_allclose(np.asarray(ours.action_weights), np.asarray(theirs.action_weights), rtol=1e-5, atol=1e-6)


def test_ucb1_is_a_controller_the_evaluator_runs_reproducibly():
    tasks = Task(np.array([20.0, 30.0]), 45.0, np.array([6, 4]))
    a = evaluate(UcbMcts(num_simulations=200), HeaterParams(), tasks, jax.random.key(5), trajectory=True)
    b = evaluate(UcbMcts(num_simulations=200), HeaterParams(), tasks, jax.random.key(5), trajectory=True)
    np.testing.assert_array_equal(a.trajectory["action"], b.trajectory["action"])
    assert np.all(a.trajectory["action"][1, 4:] == 0)  # nothing planned after the deadline
    assert np.all(a["regret"] >= -1e-4)
