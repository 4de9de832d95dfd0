import json

import numpy as np
import pytest

from jaxheat.apps.cli import main
from jaxheat.policy.deploy import NumpyPolicy
from train import checkpoint

TINY_FLAGS = [
    "--total-timesteps",
    "384",
    "--num-envs",
    "32",
    "--num-steps",
    "8",
    "--num-minibatches",
    "4",
    "--update-epochs",
    "2",
    "--chunk-updates",
    "2",
    "--eval-tasks",
    "16",
    "--eval-every-chunks",
    "2",
    "--hidden",
    "16,16",
    "--no-progress",
]


def test_train_export_and_evaluate_from_the_command_line(tmp_path, capsys):
    runs = str(tmp_path / "runs")
    assert (
        main(
            [
                "train",
                *TINY_FLAGS,
                "--runs-dir",
                runs,
                "--name",
                "a",
                "--seed",
                "3",
                "--param",
                "mass_kg=80",
                "--features",
                "raw",
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert "seed 3: held-out regret" in out
    meta, _ = checkpoint.read(tmp_path / "runs" / "a")
    assert meta["params"]["mass_kg"] == 80.0 and meta["config"]["features"] == "raw" and meta["finished"]
    assert json.loads((tmp_path / "runs" / "a" / "final_eval.json").read_text())["seeds"][0]["on_target_rate"] >= 0

    assert main(["train", "--resume", str(tmp_path / "runs" / "a")]) == 0
    assert "already finished" in capsys.readouterr().out

    npz = tmp_path / "p.npz"
    assert main(["export", "--checkpoint", str(tmp_path / "runs" / "a"), "--out", str(npz)]) == 0
    policy = NumpyPolicy.load(npz)
    assert policy.features == "raw" and policy.act(np.array([20.0, 60.0, 20.0, 30.0], np.float32)) in (0, 1)

    evaluate = ["evaluate", "--controller", "ppo", "--checkpoint", str(tmp_path / "runs" / "a"), "--n-tasks", "8"]
    assert main(evaluate + ["--param", "mass_kg=80"]) == 0  # on the tank it was trained for
    with pytest.raises(SystemExit, match="outside its training domain"):
        main(evaluate)  # the paper's tank is not it


@pytest.mark.slow  # test budget: resuming is tested in the fast tier (test_train.py)
def test_resume_keeps_the_tank_it_started_with(tmp_path):
    import jaxheat
    from train.config import PPOConfig
    from train.loop import train_run

    config = PPOConfig(
        total_timesteps=384,
        num_envs=32,
        num_steps=8,
        num_minibatches=4,
        update_epochs=2,
        chunk_updates=2,
        eval_tasks=16,
        eval_every_chunks=2,
        hidden=(16, 16),
    )
    train_run(config, tmp_path / "run", progress=False, params=jaxheat.HeaterParams(mass_kg=80.0), stop_after_chunks=1)
    assert main(["train", "--resume", str(tmp_path / "run"), "--no-progress"]) == 0
    meta, _ = checkpoint.read(tmp_path / "run")
    assert meta["finished"] and meta["params"]["mass_kg"] == 80.0
    with pytest.raises(SystemExit, match="--param and --param-file cannot change the tank"):
        main(["train", "--resume", str(tmp_path / "run"), "--param", "mass_kg=50"])


@pytest.mark.parametrize(
    "argv, message",
    [
        (["train", "--features", "fourier"], "--features (PPOConfig.features) must be one of raw, physics"),
        (["train", "--num-envs", "0"], "num_envs"),
        (["train", "--param", "eta=2"], "eta"),
        (["train", "--resume", "no/such/run"], "no/such/run"),
        (["train", "--distill", "--resume", "no/such/run"], "a distilled run is not resumed"),
        (["train", "--distill", "--comfort-scale", "0"], "--comfort-scale (PPOConfig.comfort_scale) must be a finite"),
    ],
)
def test_bad_train_command_lines_exit_with_a_clear_error(argv, message, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert message in str(exit_info.value) + capsys.readouterr().err


def test_the_daily_scenario_trains_on_the_history_information_as_the_readme_says(tmp_path, capsys):
    """`jaxheat train --scenario daily --information history` used to fail with an internal
    message ("needs the state's history: start the episode with jaxheat.reset")."""
    runs = tmp_path / "runs"
    flags = [*TINY_FLAGS, "--scenario", "daily", "--information", "history", "--runs-dir", str(runs), "--name", "h"]
    assert main(["train", *flags]) == 0
    assert "seed 0: held-out regret" in capsys.readouterr().out
    meta, _ = checkpoint.read(runs / "h")
    assert meta["observation"]["information"] == "history" and meta["finished"]
