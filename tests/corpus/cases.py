"""The result corpus: fixed cases whose arrays must not change under refactoring.

``tests/corpus/build.py`` runs every case once and saves the arrays in ``results.npz``;
``tests/test_corpus.py`` runs them again and compares bit for bit. The cases cover the
saved policies of the three scenarios and the any-tank policy (``policies/``), MCTS, the
optimum and the heuristics on each scenario's tasks, and the first 3 PPO updates of each
scenario from a fixed key. They use the public API only, so a refactor that moves names
updates this file, never the saved arrays.
"""

from __future__ import annotations

from pathlib import Path

import jax
import numpy as np

HERE = Path(__file__).parent
POLICIES = HERE / "policies"
RESULTS = HERE / "results.npz"
METRICS = (
    "episode_return",
    "heat_wh",
    "elec_wh",
    "on_steps",
    "cost",
    "carbon_g",
    "final_temp_c",
    "net_heat_wh",
    "draw_l",
    "cold_l",
    "deficit_cl",
    "regret",
    "optimal_return",
)
# Tiny trainer settings: the corpus needs fixed numbers, not good policies.
TINY = dict(
    num_envs=16,
    num_steps=8,
    num_minibatches=2,
    update_epochs=2,
    hidden=(16, 16),
    chunk_updates=3,
    eval_tasks=8,
    eval_every_chunks=1,
)
# (name, scenario config fields): the saved policies and the PPO-update cases.
# "wide" gives its learning rate: the corpus was built when its recipe (3e-3 since) was not the default.
RUNS = {
    "paper": dict(),
    "tariff": dict(scenario="tariff"),
    "daily": dict(scenario="daily"),
    "wide": dict(tanks="wide", learning_rate=1e-3),
}


def scenario_setup(name: str):
    """(params, tasks, specs) of a case's scenario: a few of its held-out tasks, and its
    episode and observation specs as evaluate's keywords."""
    from jaxheat.core.params import HeaterParams
    from jaxheat.core.tasks import TankDistribution, TaskDistribution
    from jaxheat.scenarios import daily, tariff

    if name == "paper":
        return HeaterParams(), TaskDistribution().sample(jax.random.key(5), (32,)), {}
    if name == "wide":
        params = TankDistribution().sample(jax.random.key(6), (32,), base=HeaterParams())
        return params, TaskDistribution().sample(jax.random.key(7), (32,)), {}
    if name == "tariff":
        return tariff.scenario_params(), tariff.held_out_tasks(6), dict(observation=tariff.OBSERVATION)
    return (
        daily.scenario_params(),
        daily.held_out_tasks(3),
        dict(episode=daily.EPISODE, observation=daily.OBSERVATION),
    )


def _metrics(prefix: str, ev) -> dict:
    return {f"{prefix}/{k}": np.asarray(ev[k]) for k in METRICS if k in ev.metrics}


def tiny_config(name: str):
    from train.config import PPOConfig

    return PPOConfig(total_timesteps=1, seed=3, **TINY, **RUNS[name])


def train_policies(out: Path = POLICIES) -> None:
    """Train and save the corpus's tiny policies (once, by build.py)."""
    import shutil
    import tempfile

    from train.loop import train_run
    from train.trainer import scenario_params

    out.mkdir(parents=True, exist_ok=True)
    for name in RUNS:
        config = tiny_config(name)
        with tempfile.TemporaryDirectory() as tmp:
            train_run(config, Path(tmp) / name, progress=False, params=scenario_params(config))
            shutil.copy(Path(tmp) / name / "checkpoint.msgpack", out / f"{name}.msgpack")


def policy_cases() -> dict:
    from jaxheat.evaluation.evaluator import evaluate
    from train.checkpoint import load_policy

    out = {}
    for name in RUNS:
        policy = load_policy(POLICIES / f"{name}.msgpack")
        params, tasks, specs = scenario_setup(name)
        out.update(_metrics(f"policy-{name}", evaluate(policy, params, tasks, jax.random.key(1), **specs)))
    return out


def controller_cases() -> dict:
    from jaxheat import controllers
    from jaxheat.controllers.mcts import MctsConfig, MctsPlanner
    from jaxheat.controllers.ucb_mcts import UcbMcts
    from jaxheat.evaluation.evaluator import evaluate

    per_scenario = {
        "paper": {
            "bang-bang": controllers.BangBang(),
            "latest-start": controllers.LatestStart(),
            "optimal": controllers.Optimal(),
            "mcts": MctsPlanner.create(MctsConfig(num_simulations=16)),
        },
        "wide": {
            "bang-bang": controllers.BangBang(),
            "latest-start": controllers.LatestStart(),
            "optimal": controllers.Optimal(),
        },
        "tariff": {
            "cheapest-steps": controllers.CheapestSteps(),
            "latest-start": controllers.LatestStart(),
            "optimal": controllers.Optimal(),
            "mcts": MctsPlanner.create(MctsConfig(num_simulations=4)),
        },
        "daily": {
            "thermostat": controllers.Thermostat(),
            "just-in-time": controllers.JustInTime(),
            "optimal": controllers.Optimal(),
            "mcts": MctsPlanner.create(MctsConfig(num_simulations=2), rollout_controller=controllers.JustInTime()),
        },
    }
    out = {}
    for scenario, named in per_scenario.items():
        params, tasks, specs = scenario_setup(scenario)
        if scenario in ("tariff", "daily"):  # the planners on the first tasks only
            few = jax.tree.map(lambda x: x[:2], tasks)
        for name, controller in named.items():
            use = few if scenario in ("tariff", "daily") and name == "mcts" else tasks
            ev = evaluate(
                controller,
                params,
                use,
                jax.random.key(2),
                with_optimum=name != "optimal",
                trajectory=scenario == "paper",
                **specs,
            )
            out.update(_metrics(f"{scenario}-{name}", ev))
            if ev.trajectory is not None:
                out[f"{scenario}-{name}/trajectory_temp_c"] = ev.trajectory["temp_c"]
    params, tasks, _ = scenario_setup("paper")
    few = jax.tree.map(lambda x: x[:3], tasks)
    out.update(_metrics("paper-ucb1", evaluate(UcbMcts(num_simulations=50, seed=1), params, few, jax.random.key(2))))
    return out


def ppo_update_cases() -> dict:
    """The first 3 updates of each scenario's trainer from a fixed key: metrics and parameters."""
    from train.trainer import make_trainer, scenario_distribution, scenario_params

    out = {}
    for name in RUNS:
        config = tiny_config(name)
        fns = make_trainer(config, scenario_params(config), scenario_distribution(config))
        runner, metrics = jax.jit(fns.run_chunk)(jax.jit(fns.init)(jax.random.key(11)))
        for k, v in metrics.items():
            out[f"ppo-{name}/{k}"] = np.asarray(v)
        leaves, _ = jax.tree_util.tree_flatten_with_path(runner.network)
        for path, leaf in leaves:
            out[f"ppo-{name}/net{jax.tree_util.keystr(path)}"] = np.asarray(leaf)
    return out


CASES = {"policies": policy_cases, "controllers": controller_cases, "ppo_updates": ppo_update_cases}
