import argparse
import csv
import json

import pytest

from jaxheat import scenarios
from jaxheat.apps.cli import main
from jaxheat.apps.reproduce import add_reproduce_parser, check_options
from jaxheat.apps.reproduce.plant_scenario import CAUSAL, CHANCE
from tests.test_train import TINY
from train.loop import train_run


def test_reproduce_writes_the_table_figures_and_summary(tmp_path):
    train_run(TINY, tmp_path / "run", progress=False)
    out = tmp_path / "results"
    assert (
        main(
            [
                "reproduce",
                "--checkpoint",
                str(tmp_path / "run"),
                "--no-ucb",
                "--mcts-simulations",
                "8",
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
        "trajectory.png",
        "energy_vs_t0.png",
        "energy_vs_deadline.png",
        "energy_vs_target.png",
        "energy_heatmap.png",
    ):
        assert (out / name).stat().st_size > 0, name
    rows = list(csv.DictReader((out / "table.csv").open()))
    assert len(rows) == 15 * 5  # bang-bang, mctx, latest-start, ppo, optimum on the 15 points
    bang = {int(r["deadline_steps"]): r for r in rows if r["controller"] == "bang-bang" and r["sweep"] == "deadline"}
    assert float(bang[30]["heat_wh"]) == 4370 and bang[30]["deviation_wh"] == "+0"
    assert float(bang[90]["heat_wh"]) == 10450 and bang[90]["paper_heat_wh"] == "10450"
    assert all(float(r["heat_wh"]) == 3230 for r in rows if r["controller"] == "optimum" and r["sweep"] == "deadline")
    summary = (out / "README.md").read_text()  # names only what did not match
    ppo = [r for r in rows if r["controller"] == "ppo" and r["sweep"] == "deadline"]
    off = [int(r["deadline_steps"]) for r in ppo if abs(float(r["heat_wh"]) - 3230) > 0.5]
    if off:
        assert f"ours differs at D = {', '.join(map(str, off))}" in summary
    else:
        assert "Everything above matched." in summary
    assert "at 0/5" not in summary
    assert "and 5 figures: `trajectory.png`, `energy_vs_t0.png`" in summary


@pytest.mark.slow  # test budget: the reproduce test writes every figure in the fast tier
def test_sweep_figures_mark_missed_targets_and_carry_readable_titles(tmp_path):
    import matplotlib.image as mpimg

    from jaxheat import HeaterParams
    from jaxheat.apps.reproduce.figures import figures, fixed_text, heatmaps
    from jaxheat.controllers import Constant, LatestStart, Optimal
    from jaxheat.evaluation.evaluator import evaluate
    from jaxheat.evaluation.sweeps import TRAJECTORY, paper_points

    assert fixed_text({"t0_c": 20.0, "deadline_steps": 60}, 120.0) == "T0 = 20 °C, D = 60 steps (120 min)"
    tasks, labels = paper_points()
    named = {"latest-start": LatestStart(), "bang-bang": Constant(0), "optimum": Optimal()}  # always off: misses all
    results = {k: evaluate(c, HeaterParams(), tasks) for k, c in named.items()}
    trajectories = {k: evaluate(c, HeaterParams(), TRAJECTORY, trajectory=True) for k, c in named.items()}
    written = figures(tmp_path, results, trajectories, labels) + heatmaps(tmp_path, {"always-off": Constant(0)})
    assert written == [
        "trajectory.png",
        "energy_vs_t0.png",
        "energy_vs_deadline.png",
        "energy_vs_target.png",
        "energy_heatmap.png",
    ]
    assert not results["bang-bang"]["on_target"].any()  # every marker of this controller is drawn hollow
    for name in written:
        assert mpimg.imread(tmp_path / name).std() > 0


@pytest.mark.slow
@pytest.mark.parametrize("name", ["tariff-heat-pump", "daily-stratified", "daily-heat-pump-modes"])
def test_a_plant_scenario_reproduces_its_table_without_regret(tmp_path, name):
    """`jaxheat reproduce --scenario <plant>`: the baseline, PPO, the one-node MPC and MCTS on
    the true plant, with their changes against the baseline and the MPC's mismatch loss."""
    from train import PPOConfig

    config = PPOConfig(
        scenario=name,
        total_timesteps=2 * 16 * 8,
        num_envs=16,
        num_steps=8,
        num_minibatches=2,
        update_epochs=1,
        chunk_updates=1,
        eval_tasks=4,
        eval_every_chunks=1,
        hidden=(8, 8),
    )
    train_run(config, tmp_path / "run", progress=False, params=scenarios.make(name).params())
    out = tmp_path / "results"
    assert (
        main(
            [
                "reproduce",
                "--scenario",
                name,
                "--checkpoint",
                str(tmp_path / "run"),
                "--mcts-simulations",
                "2",
                "--mcts-days",
                "1",
                "--mcts-nights",
                "1",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    rows = list(csv.DictReader((out / "table.csv").open()))
    held = {r["controller"]: r for r in rows if r["tasks"].startswith("held-out")}
    causal = scenarios.make(name).episode.continuing  # continuing days with draws: the causal rows
    extra = {CAUSAL} if causal else set()
    assert set(held) == {"baseline", "ppo", "one-node MPC"} | extra
    assert held["baseline"]["net_heat_vs_baseline_pct"] == "0.0"
    first = {r["controller"] for r in rows if r["tasks"] == "first 1"}
    assert "mcts (true plant)" in first and len(first) == 4 + 2 * causal
    if causal:
        assert CHANCE in first and float(held[CAUSAL]["regret_vs_causal_pct"]) == 0.0
    else:
        assert all(r["regret_vs_causal_pct"] == "" for r in rows)
    summary = json.loads((out / "summary.json").read_text())
    assert "regret_pct" not in (out / "table.csv").read_text() and "mismatch" in summary  # no optimum: no regret
    assert "No exact optimum solves this plant" in (out / "README.md").read_text()


@pytest.mark.slow
def test_a_plant_report_scores_every_seed_and_summarises_them(tmp_path):
    """`jaxheat reproduce --scenario daily-stratified --num-seeds 2`: each seed is a row, and
    the README gives the change against the baseline over the seeds."""
    out = tmp_path / "results"
    argv = ["reproduce", "--scenario", "daily-stratified", "--ppo-steps", "1", "--num-seeds", "2", "--ppo-eval-tasks"]
    argv += [
        "2",
        "--mcts-days",
        "1",
        "--mcts-simulations",
        "2",
        "--runs-dir",
        str(tmp_path / "runs"),
        "--out",
        str(out),
    ]
    assert main(argv) == 0
    seeds = list(csv.DictReader((out / "ppo_seeds.csv").open()))
    assert [r["controller"] for r in seeds] == ["ppo", "ppo seed 1"]
    held = {r["controller"] for r in csv.DictReader((out / "table.csv").open()) if r["tasks"].startswith("held-out")}
    assert {"ppo", "ppo seed 1", "baseline"} <= held
    summary = json.loads((out / "summary.json").read_text())["ppo_seeds"]
    assert summary["elec_kwh"]["n"] == 2 and summary["elec_kwh"]["worst"] == max(
        float(r["elec_vs_baseline_pct"]) for r in seeds
    )
    assert "PPO over its 2 seeds" in (out / "README.md").read_text()


def test_reproduce_refuses_a_ppo_evaluation_of_no_tasks(tmp_path):
    with pytest.raises(SystemExit, match="--ppo-eval-tasks must be a whole number >= 1"):
        main(["reproduce", "--scenario", "home", "--ppo-eval-tasks", "0", "--out", str(tmp_path / "r")])
    assert not (tmp_path / "r").exists()


def test_reproduce_refuses_a_negative_distillation_and_the_demo_keeps_its_own(tmp_path):
    with pytest.raises(SystemExit, match="--distill-iterations must be a whole number >= 0, got -1"):
        main(["reproduce", "--scenario", "home", "--distill-iterations", "-1", "--out", str(tmp_path / "r")])
    assert not (tmp_path / "r").exists()
    with pytest.raises(SystemExit, match="leave out .*--distill-iterations"):
        main(["reproduce", "--demo", "--distill-iterations", "2"])


def test_reproduce_takes_a_number_of_seeds_and_the_demo_keeps_its_own(tmp_path):
    """``--num-seeds`` sets the recipe's seeds (checked before any work); ``--demo`` runs each
    scenario's demo recipe (one tariff seed) and refuses it."""
    with pytest.raises(SystemExit, match="--num-seeds must be a whole number >= 1"):
        main(["reproduce", "--scenario", "tariff", "--num-seeds", "0", "--out", str(tmp_path / "r")])
    with pytest.raises(SystemExit, match="leave out .*--num-seeds"):
        main(["reproduce", "--demo", "--num-seeds", "2"])
    assert not (tmp_path / "r").exists()
    spec = scenarios.make("tariff").reproduce
    assert spec.ppo["num_seeds"] == 5 and spec.demo_args["num_seeds"] == 1
    parser = argparse.ArgumentParser()
    add_reproduce_parser(parser.add_subparsers(), argparse.HelpFormatter)
    args = parser.parse_args(["reproduce", "--scenario", "tariff", "--num-seeds", "3", "--out", str(tmp_path / "t")])
    assert check_options(args)["--ppo-steps"].num_seeds == 3


def test_reports_run_at_once_each_log_whole_and_in_order_and_a_failure_lets_the_others_end(tmp_path, capsys):
    """`jaxheat reproduce --demo --jobs 2`'s runner: every report runs to its end in a process
    of its own; each one's output is printed whole, in the listed order; the first failure's
    exit code is returned."""
    from jaxheat.apps.reproduce import _run_in_processes

    parser = argparse.ArgumentParser()
    add_reproduce_parser(parser.add_subparsers())
    bad = parser.parse_args(["reproduce", "--scenario", "paper", "--ppo-eval-tasks", "0", "--out", str(tmp_path / "a")])
    worse = parser.parse_args(["reproduce", "--scenario", "no-such-scenario", "--out", str(tmp_path / "b")])
    assert _run_in_processes({"paper": bad, "weeks": worse}, jobs=2) == 1
    out = capsys.readouterr().out
    first, second = out.index("== scenario paper =="), out.index("== scenario weeks ==")
    assert first < out.index("--ppo-eval-tasks must be a whole number >= 1") < second
    assert second < out.index("no-such-scenario")
    assert "error: the paper report failed" in out and "error: the weeks report failed" not in out
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


def test_jobs_go_with_the_demo_or_all(tmp_path):
    with pytest.raises(SystemExit, match="--jobs runs the reports of --demo or --all"):
        main(["reproduce", "--scenario", "paper", "--jobs", "2", "--out", str(tmp_path / "r")])
    with pytest.raises(SystemExit, match="--jobs must be a whole number >= 1"):
        main(["reproduce", "--demo", "--jobs", "0"])
