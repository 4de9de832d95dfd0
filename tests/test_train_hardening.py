"""Training inputs, run folders and checkpoints: what a careful user hit (issue #14)."""

import json
import subprocess
import sys
import time

import msgpack
import numpy as np
import pytest

from jaxheat.apps.cli import main
from jaxheat.core.io import FolderInUse, folder_lock
from train import checkpoint
from train.config import PPOConfig
from train.loop import TrainingDiverged, train_run

TINY = PPOConfig(
    total_timesteps=3 * 2 * 32 * 8,
    num_envs=32,
    num_steps=8,
    num_minibatches=4,
    update_epochs=2,
    chunk_updates=2,
    eval_tasks=16,
    eval_every_chunks=2,
    hidden=(16, 16),
)
TINY_FLAGS = [
    "--total-timesteps",
    "1536",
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


@pytest.mark.parametrize(
    "field, value",
    [
        ("ent_coef", float("nan")),
        ("vf_coef", float("inf")),
        ("max_grad_norm", -1.0),
        ("reward_scale", 0.0),
        ("num_envs", 2.5),
        ("num_envs", True),
        ("anneal_lr", "maybe"),
        ("anneal_lr", 1.5),
        ("hidden", "64,x"),
        ("hidden", []),
        ("obs_scale", (1.0, 0.0, 1.0, 1.0)),
        ("obs_center", (1.0, 2.0)),
        ("seed", -1),
        ("learning_rate", "fast"),
        ("gae_lambda", 1.5),
        ("features", 3),
        ("total_timesteps", [5]),
    ],
)
def test_config_refuses_values_that_cannot_train_naming_the_field(field, value):
    with pytest.raises(ValueError, match=f"PPOConfig.{field} must be"):
        PPOConfig(**{field: value})


def test_config_parses_flags_and_json_strictly_and_alike():
    assert PPOConfig(anneal_lr="false").anneal_lr is False and PPOConfig(anneal_lr="True").anneal_lr is True
    assert PPOConfig(num_envs="256").num_envs == 256 and PPOConfig(total_timesteps="5e6").total_timesteps == 5_000_000
    assert PPOConfig(hidden="32,32").hidden == (32, 32) == PPOConfig(hidden=[32, 32]).hidden


def test_config_file_values_are_checked_like_flags(tmp_path):
    path = tmp_path / "c.json"
    path.write_text(json.dumps({"anneal_lr": "false"}))
    assert PPOConfig.from_file(path).anneal_lr is False  # not "truthy, so it anneals"
    for bad, field in (({"num_envs": "abc"}, "num_envs"), ({"hidden": 64}, "hidden"), ({"ent_coef": None}, "ent_coef")):
        path.write_text(json.dumps(bad))
        with pytest.raises(ValueError, match=f"{path}.*PPOConfig.{field}"):
            PPOConfig.from_file(path)
    path.write_text("[1, 2]")
    with pytest.raises(ValueError, match="JSON object"):
        PPOConfig.from_file(path)


@pytest.mark.parametrize(
    "flags, message",
    [
        (["--ent-coef", "nan"], "--ent-coef (PPOConfig.ent_coef) must be a finite number >= 0, got 'nan'"),
        (["--vf-coef", "inf"], "--vf-coef"),
        (["--max-grad-norm", "-1"], "--max-grad-norm"),
        (["--reward-scale", "0"], "--reward-scale"),
        (["--num-envs", "2.5"], "--num-envs (PPOConfig.num_envs) must be an integer"),
        (["--anneal-lr", "maybe"], "--anneal-lr (PPOConfig.anneal_lr) must be true or false"),
    ],
)
def test_train_flags_that_cannot_train_exit_before_training(tmp_path, flags, message):
    with pytest.raises(SystemExit) as exit_info:
        main(["train", "--runs-dir", str(tmp_path), *flags])
    assert str(exit_info.value) == f"error: {message}" or message in str(exit_info.value)
    assert not any(tmp_path.iterdir())  # nothing created


def test_training_stops_at_the_first_non_finite_loss_and_keeps_the_last_good_checkpoint(tmp_path):
    # lr 1 with gradients left unclipped and rewards scaled by 1e19: the value loss overflows
    # in the third chunk (deterministic for this seed).
    config = PPOConfig(**{**TINY.to_dict(), "reward_scale": 1e19, "learning_rate": 1.0, "max_grad_norm": 1e30})
    with pytest.raises(
        TrainingDiverged,
        match=r"value_loss \(seed index 0\) became non-finite at update 6; "
        r"the last good checkpoint \(update 4\) is kept",
    ):
        train_run(config, tmp_path / "run", progress=False)
    meta, state = checkpoint.read(tmp_path / "run")
    assert meta["update"] == 4 and not meta["finished"]
    leaves = [np.asarray(x) for x in __import__("jax").tree.leaves(state["network"])]
    assert all(np.isfinite(x).all() for x in leaves)
    assert not (tmp_path / "run" / "final_eval.json").exists()


def test_a_locked_run_folder_is_refused_by_another_process(tmp_path):
    run = tmp_path / "runs" / "same"
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            f"""
import time
from jaxheat.core.io import folder_lock
with folder_lock({str(run)!r}):
    print("locked", flush=True)
    time.sleep(60)
""",
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "locked"
        with pytest.raises(
            SystemExit, match=f"error: run folder {run} is in use by another process \\(pid {holder.pid}\\)"
        ):
            main(["train", *TINY_FLAGS, "--runs-dir", str(tmp_path / "runs"), "--name", "same"])
    finally:
        holder.kill()
        holder.wait()
    assert not (run / "checkpoint.msgpack").exists() and not (run / "config.json").exists()
    with folder_lock(run):  # released when its holder died
        with pytest.raises(FolderInUse):
            with folder_lock(run):
                pass


def test_resume_is_refused_while_the_run_trains(tmp_path):
    train_run(TINY, tmp_path / "run", progress=False, stop_after_chunks=1)
    with folder_lock(tmp_path / "run"):
        with pytest.raises(FolderInUse, match="in use"):
            train_run(TINY, tmp_path / "run", resume=True, progress=False)
        with pytest.raises(SystemExit, match="error: run folder .* is in use"):
            main(["train", "--resume", str(tmp_path / "run"), "--no-progress"])


def _flip(path, position: int) -> None:
    data = bytearray(path.read_bytes())
    data[position] ^= 0x01
    path.write_bytes(bytes(data))


def test_checkpoint_checksum_covers_the_metadata_too(tmp_path):
    train_run(TINY, tmp_path / "run", progress=False, stop_after_chunks=1)
    file = tmp_path / "run" / checkpoint.CHECKPOINT_NAME
    original = file.read_bytes()
    where = original.index(b'"mass_kg": 50.0') + len(b'"mass_kg": 5')  # 50.0 -> 51.0: another tank
    _flip(file, where)
    with pytest.raises(checkpoint.CheckpointError, match="corrupted"):
        checkpoint.load_policy(file)
    rng = np.random.default_rng(0)
    for position in rng.choice(len(original), 40, replace=False):  # any one bit, anywhere
        file.write_bytes(original)
        _flip(file, int(position))
        with pytest.raises(checkpoint.CheckpointError):
            checkpoint.read(file)


def test_format_1_checkpoints_still_load(tmp_path):
    import hashlib

    train_run(TINY, tmp_path / "run", progress=False, stop_after_chunks=1)
    file = tmp_path / "run" / checkpoint.CHECKPOINT_NAME
    payload = msgpack.unpackb(file.read_bytes(), raw=False)
    meta = json.loads(payload["meta"])
    meta.update(format="jaxheat-ppo-checkpoint/1", sha256=hashlib.sha256(payload["state"]).hexdigest())
    old = tmp_path / "old.msgpack"
    old.write_bytes(msgpack.packb({"meta": json.dumps(meta), "state": payload["state"]}, use_bin_type=True))
    new_policy, old_policy = checkpoint.load_policy(file), checkpoint.load_policy(old)
    for x, y in zip(
        __import__("jax").tree.leaves(new_policy.network), __import__("jax").tree.leaves(old_policy.network)
    ):
        np.testing.assert_array_equal(x, y)


def test_no_temp_files_are_left_and_stale_ones_are_cleared(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / ".checkpoint.msgpack.abc123.tmp").write_bytes(b"half a checkpoint from a killed process")
    train_run(TINY, run, progress=False)
    assert not list(run.glob("*.tmp")) and not list(run.glob(".*.tmp"))


@pytest.mark.slow  # test budget
def test_resume_refuses_flags_that_differ_from_the_run_naming_them(tmp_path, capsys):
    run = tmp_path / "runs" / "a"
    train_run(TINY, run, progress=False, stop_after_chunks=1)
    with pytest.raises(
        SystemExit, match=r"--num-envs '64' \(the run has 32\).*--learning-rate '0.01' \(the run has 0.001\) differ"
    ):
        main(["train", "--resume", str(run), "--num-envs", "64", "--learning-rate", "0.01"])
    with pytest.raises(SystemExit, match="--param and --param-file cannot change the tank"):
        main(["train", "--resume", str(run), "--param", "mass_kg=80"])
    with pytest.raises(ValueError, match="num_envs differ"):  # the API refuses too
        train_run(PPOConfig(**{**TINY.to_dict(), "num_envs": 64}), run, resume=True, progress=False)
    # Flags that agree with the run, and the checkpoint file instead of the folder, are fine.
    assert main(["train", "--resume", str(run / "checkpoint.msgpack"), "--num-envs", "32", "--no-progress"]) == 0
    assert checkpoint.read(run)[0]["finished"]
    other = tmp_path / "other.msgpack"
    other.write_bytes((run / "checkpoint.msgpack").read_bytes())
    with pytest.raises(SystemExit, match="--resume takes a run folder or its checkpoint.msgpack"):
        main(["train", "--resume", str(other)])


@pytest.mark.slow  # 24 s: three trainings
def test_the_real_step_count_is_printed_and_wall_time_adds_up_over_resumes(tmp_path, capsys):
    runs = tmp_path / "runs"
    flags = [f if f != "1536" else "1100" for f in TINY_FLAGS]  # 1100 asked: 3 chunks of 512 run
    train_run(PPOConfig(**{**TINY.to_dict(), "total_timesteps": 1100}), runs / "a", progress=False, stop_after_chunks=2)
    first_wall = max(float(r.split(",")[3]) for r in (runs / "a" / "metrics.csv").read_text().splitlines()[1:])
    time.sleep(0.01)
    assert main(["train", "--resume", str(runs / "a"), "--no-progress"]) == 0
    final = json.loads((runs / "a" / "final_eval.json").read_text())
    assert final["env_steps"] == 1536 and final["total_timesteps_asked"] == 1100
    assert final["wall_s"] > first_wall
    walls = [float(r.split(",")[3]) for r in (runs / "a" / "metrics.csv").read_text().splitlines()[1:]]
    assert walls == sorted(walls) and walls[-1] > first_wall
    capsys.readouterr()
    assert main(["train", *flags, "--runs-dir", str(runs), "--name", "b"]) == 0
    out = capsys.readouterr().out
    assert "training 1,536 env steps per seed (1,100 asked, rounded up to whole chunks of 512)" in out
    optimum_s = json.loads((runs / "b" / "final_eval.json").read_text())["optimum_s"]
    assert optimum_s > 0 and f"and {optimum_s:.1f} s scoring the exact optimum on the held-out tasks" in out
    rows = (runs / "b" / "metrics.csv").read_text().splitlines()
    assert len(rows) == 1 + 6  # one row per update (every 256 steps here), not one per chunk


@pytest.mark.slow  # test budget: test_train.py trains several seeds in the fast tier
def test_multi_seed_results_are_labelled_by_seed_index_and_evaluate_picks_one(tmp_path, capsys):
    runs = tmp_path / "runs"
    assert main(["train", *TINY_FLAGS, "--runs-dir", str(runs), "--name", "m", "--num-seeds", "2"]) == 0
    out = capsys.readouterr().out
    assert "seed 0, seed index 0:" in out and "seed 0, seed index 1:" in out and "--seed-index 0..1" in out
    assert (
        main(
            ["evaluate", "--controller", "ppo", "--checkpoint", str(runs / "m"), "--seed-index", "1", "--n-tasks", "4"]
        )
        == 0
    )
    with pytest.raises(SystemExit, match="seed_index must be in \\[0, 2\\)"):
        main(
            ["evaluate", "--controller", "ppo", "--checkpoint", str(runs / "m"), "--seed-index", "2", "--n-tasks", "4"]
        )


def test_an_absurd_step_count_is_a_range_error_and_leaves_no_run_folder(tmp_path):
    with pytest.raises(SystemExit, match=r"--total-timesteps \(PPOConfig.total_timesteps\) must be an integer in"):
        main(["train", "--runs-dir", str(tmp_path), "--total-timesteps", "1e20"])
    with pytest.raises(SystemExit, match="more than the 2,147,483,647 the optimiser counts"):
        main(
            [
                "train",
                "--runs-dir",
                str(tmp_path),
                "--total-timesteps",
                "1e12",
                "--num-envs",
                "1",
                "--num-steps",
                "1",
                "--num-minibatches",
                "1",
            ]
        )
    assert not any(tmp_path.iterdir())


def test_a_run_name_cannot_leave_the_runs_folder(tmp_path):
    for name in ("x/../../../tmp/y", "..", "a/b"):
        with pytest.raises(SystemExit, match="--name must be a plain folder name"):
            main(["train", "--runs-dir", str(tmp_path / "runs"), "--name", name, *TINY_FLAGS])
    assert not (tmp_path / "runs").exists()


def test_ctrl_c_before_the_first_chunk_says_there_is_nothing_to_resume(tmp_path, capsys, monkeypatch):
    from train import loop

    built = loop.Trainer.__init__

    def interrupted_at_the_first_chunk(self, *args, **kwargs):
        built(self, *args, **kwargs)
        self.chunk = lambda runner: (_ for _ in ()).throw(KeyboardInterrupt())  # Ctrl-C inside the first chunk

    monkeypatch.setattr(loop.Trainer, "__init__", interrupted_at_the_first_chunk)
    with pytest.raises(KeyboardInterrupt):
        train_run(TINY, tmp_path / "run", progress=False)
    out = capsys.readouterr().out
    assert "nothing to resume" in out and "--resume" not in out
    assert not (tmp_path / "run").exists()  # no half-made run folder


@pytest.mark.slow  # test budget
def test_the_progress_bar_never_shows_nan_for_chunks_without_a_finished_episode(tmp_path, capsys):
    config = PPOConfig(**{**TINY.to_dict(), "scenario": "tariff", "features": "tariff", "shaping": "none"})
    from train.trainer import scenario_params

    train_run(config, tmp_path / "run", progress=True, params=scenario_params(config))
    err = capsys.readouterr().err
    assert "sps=" in err and "nan" not in err  # 360-step nights end in no 24-step chunk here: no ret is shown
