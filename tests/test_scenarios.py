"""Scenarios are registered parts: a new one trains, evaluates and reproduces without any other
module knowing its name, and nothing outside jaxheat/scenarios/ dispatches on a scenario,
tank-set or feature-set name."""

import ast
import json
import pathlib
import subprocess
import sys

import numpy as np
import pytest

from jaxheat import scenarios
from jaxheat.apps.cli import main
from jaxheat.core.params import HeaterParams
from jaxheat.core.tasks import TaskDistribution
from jaxheat.episode.env import check_specs
from jaxheat.policy.features import feature_set_names
from jaxheat.scenarios import ReproduceSpec, Scenario

ROOT = pathlib.Path(__file__).resolve().parents[1]


def _dispatching_names() -> set:
    return set(scenarios.names()) | set(scenarios.tank_set_names()) | set(feature_set_names())


def _hits(node, names) -> bool:
    if isinstance(node, ast.Constant):
        return isinstance(node.value, str) and node.value in names
    return isinstance(node, (ast.Tuple, ast.List, ast.Set)) and any(_hits(e, names) for e in node.elts)


def switches_in(source: str, names: set) -> list[str]:
    """Comparisons with, dict keys of and ``.get`` calls on a registered name."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Compare) and (
            _hits(node.left, names) or any(_hits(c, names) for c in node.comparators)
        ):
            found.append(f"{node.lineno}: {ast.unparse(node)}")
        elif isinstance(node, ast.Dict) and any(k is not None and _hits(k, names) for k in node.keys):
            found.append(f"{node.lineno}: dict keyed by a name")
        elif (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Attribute)
            and node.func.attr == "get"
            and node.args
            and _hits(node.args[0], names)
        ):
            found.append(f"{node.lineno}: {ast.unparse(node)}")
    return found


def test_the_switch_finder_finds_each_kind_of_switch():
    names = {"paper", "wide"}
    source = "a == 'paper'\nb in ('x', 'wide')\nc = {'paper': 1}\nd = e.get('wide')\nf = 'paper'\n"
    assert len(switches_in(source, names)) == 4


def test_nothing_outside_the_scenarios_package_dispatches_on_a_registered_name():
    names = _dispatching_names()
    found = []
    for path in sorted([*ROOT.joinpath("jaxheat").rglob("*.py"), *ROOT.joinpath("train").rglob("*.py")]):
        if "scenarios" in path.relative_to(ROOT).parts:
            continue
        found += [f"{path.relative_to(ROOT)}:{hit}" for hit in switches_in(path.read_text(), names)]
    assert not found, "dispatch on a scenario, tank-set or feature-set name:\n" + "\n".join(found)


def test_make_refuses_unknown_names_listing_the_registered_ones():
    with pytest.raises(ValueError, match="paper, tariff, daily"):
        scenarios.make("nope")
    with pytest.raises(ValueError, match="cannot import"):
        scenarios.make("no_such_package.module:NAME")
    with pytest.raises(ValueError, match="registered already"):
        scenarios.register("paper", "jaxheat.scenarios.paper:SCENARIO")


def test_importing_jaxheat_and_the_registry_loads_no_scenario_and_no_jax():
    code = (
        "import sys, jaxheat, jaxheat.scenarios as s; s.names(); s.demo_names(); "
        "print('jax' in sys.modules, any(m.startswith('jaxheat.scenarios.') for m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["False", "False"]


# ----------------------------------------------------------------------------------
# A toy scenario, registered at run time: short deadlines on a small tank.
# ----------------------------------------------------------------------------------

TOY_PARAMS = HeaterParams(mass_kg=30.0, power_on_w=3000.0)
TOY_TASKS = TaskDistribution(t0_c=(30.0, 40.0), target_c=(45.0, 55.0), deadline_steps=(8, 16))


def toy_held_out(n=None):
    import jax

    return TOY_TASKS.sample(jax.random.key(99), (16 if n is None else int(n),))


def run_toy(args, ppo, ppo_note, built):
    """The toy scenario's report: the PPO policy and the optimum on its held-out tasks."""
    from jaxheat.controllers import Optimal
    from jaxheat.evaluation.evaluator import evaluate

    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    tasks = toy_held_out(32)
    rows = {
        name: float(evaluate(c, TOY_PARAMS, tasks, with_optimum=False).summary()["heat_wh_mean"])
        for name, c in (("ppo", ppo), ("optimum", Optimal()))
    }
    (out / "toy.json").write_text(json.dumps(rows))
    return 0


TOY = Scenario(
    name="toy",
    summary="a toy: a 30 L tank, 8-16 steps",
    params=lambda: TOY_PARAMS,
    training_tasks=lambda: TOY_TASKS,
    held_out_tasks=toy_held_out,
    tasks_help="{n} toy tasks",
    ppo=dict(
        total_timesteps=20_000,
        num_envs=32,
        num_steps=16,
        num_minibatches=2,
        chunk_updates=10,
        eval_tasks=16,
        hidden=(16, 16),
    ),
    horizon_steps=16,
    reproduce=ReproduceSpec(report=run_toy, out_dir="results/toy", mcts_simulations=8),
)


@pytest.fixture
def toy():
    scenarios.register("toy", TOY)
    yield TOY
    scenarios.unregister("toy")


@pytest.mark.slow  # test budget: a scenario given as module:NAME reaches the command line in the fast tier
def test_a_scenario_registered_at_run_time_trains_evaluates_and_reproduces(toy, tmp_path, capsys):
    from train.config import PPOConfig

    config = PPOConfig(scenario="toy")
    assert (config.total_timesteps, config.hidden, config.features) == (20_000, (16, 16), "physics")
    assert main(["train", "--scenario", "toy", "--runs-dir", str(tmp_path), "--name", "t", "--no-progress"]) == 0
    assert "on-steps" not in capsys.readouterr().out  # the paper's canonical case is the paper's only
    assert (
        main(
            [
                "evaluate",
                "--scenario",
                "toy",
                "--controller",
                "ppo",
                "--checkpoint",
                str(tmp_path / "t"),
                "--n-tasks",
                "8",
                "--no-progress",
            ]
        )
        == 0
    )
    printed = capsys.readouterr().out
    assert "8 toy tasks" in printed and "regret" in printed
    out = tmp_path / "report"
    assert main(["reproduce", "--scenario", "toy", "--runs-dir", str(tmp_path), "--out", str(out)]) == 0
    report = json.loads((out / "toy.json").read_text())
    assert report["optimum"] > 0 and np.isfinite(report["ppo"])
    assert main(["scenarios"]) == 0 and "toy" in capsys.readouterr().out


def test_a_scenario_given_as_module_and_name_reaches_the_command_line(tmp_path, capsys):
    assert (
        main(
            [
                "evaluate",
                "--scenario",
                "tests.test_scenarios:TOY",
                "--n-tasks",
                "4",
                "--controller",
                "latest-start",
                "--no-progress",
            ]
        )
        == 0
    )
    assert "4 toy tasks" in capsys.readouterr().out


def test_train_help_shows_each_scenarios_recipe(capsys):
    with pytest.raises(SystemExit):
        main(["train", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "tariff: 8000000" in text and "paper --tanks wide: 15000000" in text and "daily: 0.995" in text
    assert "tariff: 0.0005" in text and "tariff-stratified: 4000000" in text


def test_a_given_value_always_wins_and_a_continuing_day_refuses_no_discount():
    from train.config import PPOConfig

    assert PPOConfig(scenario="daily", gamma=0.9).gamma == 0.9
    assert PPOConfig(scenario="daily").gamma == 0.995
    with pytest.raises(ValueError, match="gamma must be < 1"):
        PPOConfig(scenario="daily", gamma=1.0)
    paper = PPOConfig()
    assert PPOConfig(scenario="tariff", obs_center=paper.obs_center).obs_center == paper.obs_center
    wide = PPOConfig(tanks="wide")
    assert (wide.total_timesteps, wide.learning_rate, wide.features) == (15_000_000, 3e-3, "tank")
    assert PPOConfig(tanks="wide", learning_rate=1e-3).learning_rate == 1e-3
    with pytest.raises(ValueError, match="tank set"):
        PPOConfig(scenario="tariff", tanks="wide")


def test_every_registered_scenario_builds_its_parts():
    for name in scenarios.names():
        scenario = scenarios.make(name)
        params, tasks = scenario.params(), scenario.held_out_tasks(3)
        assert int(np.max(tasks.deadline_steps)) <= scenario.horizon_steps
        assert isinstance(scenario.training_tasks(), TaskDistribution)
        check_specs(params, scenario.episode, scenario.observation)  # its observation suits its episodes and steps


def test_a_policy_is_refused_on_a_scenario_whose_observation_it_does_not_read():
    from tests.corpus.cases import POLICIES

    for policy, scenario, says in (
        ("paper", "tariff", "needs features 'tariff'"),
        ("daily", "paper", "go with scenario 'daily'"),
        ("wide", "daily", "needs features 'daily'"),
    ):
        with pytest.raises(SystemExit, match=f"cannot run on scenario '{scenario}': its .*{says}"):
            main(
                [
                    "evaluate",
                    "--scenario",
                    scenario,
                    "--controller",
                    "ppo",
                    "--checkpoint",
                    str(POLICIES / f"{policy}.msgpack"),
                    "--n-tasks",
                    "2",
                    "--no-progress",
                ]
            )
