"""Deadlines up to a day (720 steps of 120 s) work everywhere: evaluate, the optimum, MCTS, PPO;
and the tariff scenario runs end to end."""

import csv
import dataclasses

import jax
import numpy as np
import pytest

import jaxheat
from jaxheat import Task, TaskDistribution
from jaxheat.apps.cli import main
from jaxheat.controllers import BangBang, CheapestSteps, LatestStart, Optimal
from jaxheat.controllers.mcts import MctsConfig, MctsPlanner
from jaxheat.controllers.ppo import PPOPolicy
from jaxheat.episode.specs import ObservationSpec
from jaxheat.evaluation.evaluator import evaluate
from jaxheat.scenarios import tariff
from jaxheat.world.signals import SignalBank, peak_window
from train.config import PPOConfig
from train.loop import train_run
from train.trainer import make_train

DAY = 720
TINY_TARIFF = PPOConfig(
    scenario="tariff",
    total_timesteps=2 * 2 * 16 * 8,
    num_envs=16,
    num_steps=8,
    num_minibatches=2,
    update_epochs=1,
    chunk_updates=2,
    eval_tasks=8,
    eval_every_chunks=1,
    hidden=(8, 8),
)


@pytest.fixture(scope="module")
def day_tasks():
    rng = np.random.default_rng(0)
    price = rng.uniform(0.1, 0.5, (6, DAY)).astype(np.float32)
    return Task(
        t0_c=rng.uniform(20, 40, 6),
        target_c=rng.uniform(50, 60, 6),
        deadline_steps=np.full(6, DAY),
        price=price,
        carbon=rng.uniform(100, 700, (6, DAY)).astype(np.float32),
    )


@pytest.mark.slow  # test budget
def test_a_day_long_deadline_on_the_paper_reward_and_on_prices(day_tasks):
    home = jaxheat.home_tank(w_energy=0.0, w_cost=1.0, beta_per_c=0.1)
    flat = evaluate(LatestStart(), jaxheat.home_tank(), day_tasks.replace(price=None, carbon=None))
    assert np.all(flat["on_target"]) and np.all(flat["regret"] >= -1e-5)
    opt = evaluate(Optimal(), home, day_tasks, with_optimum=False)
    assert np.all(opt["on_target"])
    for controller in (BangBang(), LatestStart(), CheapestSteps()):
        ev = evaluate(controller, home, day_tasks, optimum=opt)
        assert np.all(ev["regret"] >= -1e-5), type(controller).__name__
    assert np.all(evaluate(CheapestSteps(), home, day_tasks, optimum=opt)["cost"] < opt["cost"] * 1.1)


@pytest.mark.slow  # 10 s cold; MCTS with prices on the tariff nights is in the corpus's controller group (slow too)
def test_mcts_plans_a_day_with_prices_in_its_rewards(day_tasks):
    home = jaxheat.home_tank(w_energy=0.0, w_cost=1.0, beta_per_c=0.1)
    tasks = jax.tree.map(lambda x: x[:2], day_tasks)
    planner = MctsPlanner.create(MctsConfig(num_simulations=4), rollout_controller=CheapestSteps())
    ev = evaluate(planner, home, tasks, jax.random.key(1))
    assert np.all(ev["regret"] >= -1e-5) and np.all(np.isfinite(ev["episode_return"]))
    assert np.all(ev["regret"] < 0.2 * np.abs(ev["optimal_return"]))


@pytest.mark.slow  # test budget: the tariff quality test trains on priced days in the fast tier
def test_ppo_trains_and_acts_on_day_long_priced_episodes():
    params, observation = tariff.scenario_params(), ObservationSpec(forecast_steps=DAY)
    bank = SignalBank(np.stack([peak_window(DAY, start_hour=h) for h in (0, 6, 12)]))
    distribution = TaskDistribution(t0_c=(25, 45), target_c=(55, 60), deadline_steps=(DAY - 20, DAY), signals=bank)
    config = dataclasses.replace(TINY_TARIFF)
    train = make_train(config, params, distribution, observation=observation)
    runner, metrics = jax.jit(train)(jax.random.key(0))
    assert all(np.all(np.isfinite(np.asarray(metrics[name]))) for name in ("policy_loss", "value_loss"))
    policy = PPOPolicy.from_config(runner.network, config, params, observation)
    ev = evaluate(policy, params, distribution.sample(jax.random.key(1), (4,)))
    assert ev["on_steps"].shape == (4,) and np.all(np.isfinite(ev["regret"]))


@pytest.mark.slow  # 46 s; the tariff scenario's fast quality test is in tests/test_quality.py
def test_tariff_reproduction_writes_its_table_figures_and_readme(tmp_path):
    train_run(TINY_TARIFF, tmp_path / "run", progress=False, params=tariff.scenario_params())
    out = tmp_path / "tariff"
    assert (
        main(
            [
                "reproduce",
                "--scenario",
                "tariff",
                "--checkpoint",
                str(tmp_path / "run"),
                "--mcts-nights",
                "1",
                "--mcts-simulations",
                "2",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    for name in (
        "table.md",
        "table.csv",
        "README.md",
        "tariff_day.png",
        "tariff_savings.png",
        "tariff_regret.png",
        "ppo_seeds.csv",
        "targets.json",
    ):
        assert (out / name).stat().st_size > 0, name
    rows = list(csv.DictReader((out / "table.csv").open()))
    held = {r["controller"]: r for r in rows if r["tariff"] == "de-2018-held-out" and r["objective"] == "cost"}
    assert set(held) == {"bang-bang", "latest-start", "cheapest-steps", "optimum", "ppo", "mcts-mctx"}
    assert float(held["optimum"]["regret_pct"]) == 0.0 and int(held["ppo"]["tasks"]) == 73
    assert (
        float(held["optimum"]["cost_eur"])
        < float(held["latest-start"]["cost_eur"])
        < float(held["bang-bang"]["cost_eur"])
    )
    assert {r["tariff"] for r in rows} == {"de-2018-held-out", "two_rate_night", "peak_window", "de-2018-all-nights"}
    readme = (out / "README.md").read_text()
    assert "PPO (its first seed) on the held-out nights: regret" in readme and "One PPO policy here" in readme


def test_reproduce_refuses_a_paper_checkpoint_for_the_tariff_scenario(tmp_path, capsys):
    from tests.corpus import cases

    paper_checkpoint = cases.POLICIES / "paper.msgpack"  # a tiny paper run, saved in the corpus
    with pytest.raises(SystemExit, match="was not trained with --scenario tariff"):
        main(["reproduce", "--scenario", "tariff", "--checkpoint", str(paper_checkpoint), "--out", str(tmp_path / "o")])


@pytest.mark.slow
def test_the_tariff_ppo_recipe_meets_two_percent_regret_on_held_out_nights(tmp_path):

    config = PPOConfig(scenario="tariff")
    final = train_run(config, tmp_path / "run", progress=False, params=tariff.scenario_params())
    assert final["seeds"][0]["regret_share"] <= 0.02


def test_cli_evaluates_on_the_tariff_scenario_and_refuses_its_policy_elsewhere(tmp_path, capsys):
    from tests.corpus import cases

    assert (
        main(
            [
                "evaluate",
                "--scenario",
                "tariff",
                "--controller",
                "cheapest-steps",
                "--n-tasks",
                "8",
                "--no-progress",
                "--out",
                str(tmp_path / "cs.csv"),
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert "held-out 2018 nights" in text and "cost" in text and "regret / mean |optimal return|" in text
    rows = list(csv.DictReader((tmp_path / "cs.csv").open()))
    assert len(rows) == 8 and float(rows[0]["cost"]) > 0 and float(rows[0]["carbon_g"]) > 0
    with pytest.raises(SystemExit, match="evaluate it with --scenario tariff"):  # the corpus's tiny tariff run
        main(
            [
                "evaluate",
                "--controller",
                "ppo",
                "--checkpoint",
                str(cases.POLICIES / "tariff.msgpack"),
                "--n-tasks",
                "4",
            ]
        )


@pytest.mark.slow  # a tariff PPO compiles here; the fast tier trains the tariff recipe in tests/test_quality.py
def test_cli_trains_on_the_tariff_scenario(tmp_path, capsys):
    assert (
        main(
            [
                "train",
                "--scenario",
                "tariff",
                "--total-timesteps",
                "512",
                "--num-envs",
                "16",
                "--num-steps",
                "8",
                "--num-minibatches",
                "2",
                "--chunk-updates",
                "2",
                "--eval-tasks",
                "8",
                "--hidden",
                "8,8",
                "--no-progress",
                "--runs-dir",
                str(tmp_path),
                "--name",
                "t",
            ]
        )
        == 0
    )
    assert "of the optimum's mean |return| on the held-out nights" in capsys.readouterr().out
    with pytest.raises(SystemExit, match="evaluate it with --scenario tariff"):
        main(["evaluate", "--controller", "ppo", "--checkpoint", str(tmp_path / "t"), "--n-tasks", "4"])


def test_an_exported_tariff_policy_acts_as_the_jax_policy_with_numpy(tmp_path):
    from jaxheat.episode.env import init_state, observe, step
    from jaxheat.policy.deploy import NumpyPolicy, export_policy
    from tests.corpus import cases
    from train.checkpoint import load_policy

    policy = load_policy(cases.POLICIES / "tariff.msgpack")  # the corpus's tiny tariff run (its own checkpoint)
    numpy_policy = NumpyPolicy.load(export_policy(policy, tmp_path / "p.npz"))
    params = tariff.scenario_params()
    state = init_state(jax.tree.map(lambda x: x[:4], tariff.held_out_tasks()))
    act = jax.jit(jax.vmap(policy.act, in_axes=(None, 0, None)))
    seven_steps = jax.jit(lambda s, a: jax.lax.fori_loop(0, 7, lambda _, s: step(params, s, a)[0], s))
    for t in range(0, 360, 7):
        obs = np.asarray(observe(params, state, tariff.OBSERVATION))
        jax_actions = np.asarray(act(params, state, jax.random.key(0)))
        np.testing.assert_array_equal(numpy_policy.act(obs), jax_actions)
        state = seven_steps(state, jax_actions)
    assert numpy_policy.observation == tariff.OBSERVATION  # what an export from before the specs reads
    with pytest.raises(ValueError, match="last axis 724"):
        numpy_policy.act(np.zeros(4))
