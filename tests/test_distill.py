"""The causal optimum's thresholds, and the learner distilled from them (train.distill)."""

import csv
import json

import jax
import numpy as np
import pytest

from jaxheat import controllers
from jaxheat.episode.env import init_state
from jaxheat.evaluation.evaluator import evaluate
from jaxheat.scenarios import daily
from train import PPOConfig, checkpoint
from train.distill import DistillSpec, distill_run, teacher_thresholds


def test_the_causal_optimum_heats_exactly_where_the_tank_is_below_its_threshold():
    """``heat_below_c`` is the plan's action at any temperature: on the planner's own
    trajectory, heating iff the tank is below it reproduces its actions (up to the steps where
    the tank sits between a grid point and the interpolated crossing)."""
    params, tasks = daily.scenario_params(), daily.held_out_tasks(4)
    spec = dict(episode=daily.EPISODE, observation=daily.WEEKS_OBSERVATION)
    teacher = controllers.CausalOptimum(grid_size=128)
    steps = int(np.max(tasks.deadline_steps))
    below = teacher_thresholds(teacher, params, tasks, num_steps=steps, **spec)
    run = evaluate(teacher, params, tasks, trajectory=True, with_optimum=False, **spec)
    temps, actions = run.trajectory["temp_c"][:, :-1], run.trajectory["action"]
    assert below.shape == temps.shape and not np.isnan(below).any()
    assert actions.sum() > 0 and np.mean((temps < below) == (actions > 0)) >= 0.995


def test_each_task_is_labelled_on_its_own_tank_when_tanks_are_drawn():
    """With a tank per task (the home scenario's tank set), each row of a batch's thresholds is
    its task planned on its own tank alone: the same steps heat at all and never, and the
    thresholds agree to 0.01 K on at least 95% of the steps (the batched plan rounds
    differently, and where Q_on - Q_off is flat a rounding moves its crossing), where the plan
    of the next task's tank agrees on fewer than half."""
    from jaxheat.scenarios import home

    tasks = daily.held_out_tasks(3)
    tanks = jax.tree.map(np.asarray, home.home_tanks().sample(jax.random.key(3), (3,), base=daily.scenario_params()))
    spec = dict(episode=daily.EPISODE, observation=daily.WEEKS_OBSERVATION)
    teacher = controllers.CausalOptimum(grid_size=64, episode_batch=2)
    steps = int(np.max(tasks.deadline_steps))
    together = teacher_thresholds(teacher, tanks, tasks, num_steps=steps, **spec)

    def alone(task, tank):
        row = jax.tree.map(lambda x: x[task : task + 1], tasks)
        return teacher_thresholds(teacher, jax.tree.map(lambda x: x[tank], tanks), row, num_steps=steps, **spec)[0]

    for i in range(3):
        own, other = alone(i, i), alone(i, (i + 1) % 3)
        finite = np.isfinite(together[i])
        assert (np.isfinite(own) == finite).all() and (np.isinf(own) == np.isinf(together[i])).all()
        assert np.mean(np.abs(own - together[i])[finite] < 0.01) >= 0.95
        both = finite & np.isfinite(other)
        assert np.mean(np.abs(other - together[i])[both] < 0.01) < 0.5


def test_a_prepared_planner_is_needed_for_its_thresholds():
    params, tasks = daily.scenario_params(), daily.held_out_tasks(1)
    states = init_state(tasks, params, observation=daily.WEEKS_OBSERVATION)
    with pytest.raises(ValueError, match="prepare"):
        controllers.CausalOptimum().heat_below_c(params, states, 720)


@pytest.mark.parametrize(
    "field, value",
    [
        ("iterations", 0),
        ("episodes", 2.5),
        ("pool", True),
        ("learning_rate", 0.0),
        ("beta_decay", 1.5),
        ("hidden", (64, 0)),
        ("validation", 0),
    ],
)
def test_bad_distill_settings_are_refused_naming_the_field(field, value):
    with pytest.raises(ValueError, match=f"DistillSpec.{field}"):
        DistillSpec(**{field: value})


def test_more_episodes_than_the_pool_are_refused():
    with pytest.raises(ValueError, match="at most its pool"):
        DistillSpec(episodes=9, pool=8)


def test_a_distilled_run_learns_the_teachers_actions_and_loads_as_a_policy(tmp_path):
    """A tiny run on the daily scenario with the teacher acting at every step (``beta_decay``
    1: the data are the teacher's own states): each seed's cross-entropy to the teacher's
    labels falls, below the entropy of their base rate (it reads the state, not only how often
    the teacher heats). The folder holds the last and the best networks, the metrics and the
    config (its comfort_scale the teacher's), and each seed loads as a PPO policy that is
    scored on the scenario's own reward inside its domain."""
    teacher = controllers.CausalOptimum(grid_size=128, comfort_scale=3.0)
    spec = DistillSpec(
        iterations=3,
        episodes=8,
        pool=8,
        epochs=20,
        minibatch=256,
        learning_rate=3e-3,
        beta_decay=1.0,
        validation=4,
        hidden=None,
    )
    config = PPOConfig(scenario="daily", num_seeds=2, hidden=(32, 32))
    run = tmp_path / "run"
    summary = distill_run(config, run, teacher, spec, progress=False)
    with (run / "metrics.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert [(int(r["seed_index"]), int(r["iteration"])) for r in rows] == [(s, i) for s in (0, 1) for i in (1, 2, 3)]
    for seed in (0, 1):
        mine = [r for r in rows if int(r["seed_index"]) == seed]
        loss = [float(r["loss"]) for r in mine]
        share = float(mine[-1]["teacher_heat_share"])
        base_rate = -(share * np.log(share) + (1 - share) * np.log(1 - share))
        assert loss[-1] < loss[0] and loss[-1] < 0.8 * base_rate
    assert json.loads((run / "config.json").read_text())["comfort_scale"] == 3.0
    meta, _ = checkpoint.read(run / checkpoint.BEST_NAME)
    assert meta["best_updates"] == summary["best_iterations"] and meta["distilled"]["spec"]["iterations"] == 3
    params = daily.scenario_params()
    for seed in (0, 1):
        policy = checkpoint.load_policy(run, seed)
        assert policy.outside_domain(params) is None
        result = evaluate(policy, params, daily.held_out_tasks(2), episode=daily.EPISODE, with_optimum=False)
        assert np.isfinite(result.summary()["episode_return_mean"])
    with pytest.raises(FileExistsError, match="already holds a run"):
        distill_run(config, run, teacher, spec, progress=False)


def test_only_a_causal_optimum_teaches(tmp_path):
    with pytest.raises(TypeError, match="CausalOptimum"):
        distill_run(PPOConfig(scenario="daily"), tmp_path / "run", controllers.Thermostat(60.0, 5.0))
    assert not (tmp_path / "run").exists()


@pytest.mark.slow  # about 4 minutes: the recipe's one seed on the weeks scenario
def test_the_distilled_learner_saves_against_its_comfort_matched_thermostat_on_unseen_households(tmp_path):
    """One seed of the recipe (DistillSpec's defaults, the weeks scenario's causal optimum as
    the teacher) on 32 held-out households: below its comfort-matched thermostat by at least
    2% (the causal optimum: 3.4% on all 150), serving fewer litres below 45 degC than the
    60 degC thermostat."""
    from jaxheat.apps.reproduce.weeks_scenario import THERMOSTAT, score_weeks

    run = tmp_path / "run"
    distill_run(PPOConfig(scenario="weeks"), run, progress=False)
    named = {THERMOSTAT: controllers.Thermostat(60.0, 5.0), "distilled": checkpoint.load_policy(run)}
    rows, _ = score_weeks(named, daily.scenario_params(), daily.held_out_households(32), with_optimum=False)
    row = {r["controller"]: r for r in rows}
    assert row["distilled"]["saving_vs_matched_pct"] >= 2.0
    assert row["distilled"]["cold_l_day"] < row[THERMOSTAT]["cold_l_day"]


def test_a_report_reuses_a_finished_distillation_and_refuses_one_of_other_settings(tmp_path):
    """``distill_or_load`` (the weeks report's) distils once, then reads the finished run back
    (its settings from the checkpoint's JSON equal the spec); other settings are refused."""
    from types import SimpleNamespace

    from jaxheat.apps.reproduce import distill_or_load

    args = SimpleNamespace(runs_dir=str(tmp_path), seed=0)
    teacher = controllers.CausalOptimum(grid_size=64)
    spec = DistillSpec(iterations=1, episodes=2, pool=2, epochs=1, minibatch=256, validation=2, hidden=(8, 8))
    config, params = PPOConfig(scenario="daily"), daily.scenario_params()
    first, note = distill_or_load(args, config, params, spec, teacher)
    assert note.startswith("distilled 1 seed into")
    again, note = distill_or_load(args, config, params, spec, teacher)
    assert note.startswith("reused the distilled run")
    assert all(np.array_equal(a, b) for a, b in zip(*(jax.tree.leaves(p.network) for p in (first[0], again[0]))))
    with pytest.raises(SystemExit, match="holds another distillation"):
        distill_or_load(args, config, params, DistillSpec(**{**spec.__dict__, "epochs": 2}), teacher)
