"""Command-line inputs: work too large to run, paths that cannot be written, help (issue #14)."""

import errno
import subprocess
import sys
import time
from pathlib import Path

import jax
import numpy as np
import pytest

import jaxheat
from jaxheat.apps.cli import main
from jaxheat.controllers import BangBang, Optimal
from jaxheat.controllers.mcts import MctsConfig, MctsPlanner
from jaxheat.core.io import atomic_write, write_table
from jaxheat.evaluation.evaluator import evaluate, memory_plan


def _error(argv, capsys) -> str:
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    return str(exit_info.value) + capsys.readouterr().err


@pytest.mark.parametrize(
    "argv, message",
    [
        (["simulate", "--deadline", "100000"], "the optimum's table for 100,000 steps needs 78.6 GB"),
        (["evaluate", "--n-tasks", str(10**9)], "1,000,000,000 episodes' inputs and results need 256 GB"),
        (["evaluate", "--n-tasks", str(10**13)], "does not fit in memory"),
        (
            ["evaluate", "--controller", "mcts", "--simulations", str(10**7)],
            "MctsConfig.num_simulations must be an integer in [1, 1,000,000]",
        ),
        (["evaluate", "--controller", "ucb-mcts", "--simulations", "0"], "UcbMcts.num_simulations"),
        (["simulate", "--band", "nan"], "BangBang.band_c: HeaterParams.band_c must be finite"),
        (["simulate", "--band", "-1"], "BangBang.band_c: HeaterParams.band_c must be >= 0"),
    ],
)
def test_work_that_cannot_run_is_refused_up_front_with_the_estimate(argv, message, capsys, monkeypatch):
    monkeypatch.setenv("JAXHEAT_MEMORY_BYTES", str(12 * 10**9))  # the same budget on every machine
    text = _error(argv, capsys)
    assert text.startswith("error: ") and message in text


def test_a_long_deadline_runs_without_the_optimum(capsys):
    assert main(["simulate", "--deadline", "20000", "--no-optimum"]) == 0
    out = capsys.readouterr().out
    assert "final_temp_c" in out and "regret" not in out and out.count("\n") > 20000


def _chunks_equal_one_batch(controller, params, tasks, with_optimum: bool) -> None:
    whole = evaluate(controller, params, tasks, jax.random.key(3), with_optimum=with_optimum)
    chunked = evaluate(controller, params, tasks, jax.random.key(3), chunk_size=64, with_optimum=with_optimum)
    for name in whole.metrics:
        np.testing.assert_array_equal(whole[name], chunked[name], err_msg=f"{type(controller).__name__} {name}")


@pytest.mark.slow  # test budget: the planner's chunks
def test_chunked_mcts_evaluation_equals_one_batch_bit_for_bit():
    tasks = jaxheat.TaskDistribution().sample(jax.random.key(0), (257,))
    _chunks_equal_one_batch(MctsPlanner.create(MctsConfig(num_simulations=8)), jaxheat.HeaterParams(), tasks, False)


@pytest.mark.slow  # test budget: the blocked rollout's equality (test_loop.py) is in the fast tier
def test_chunked_evaluation_equals_one_batch_bit_for_bit():
    params = jaxheat.HeaterParams()
    tasks = jaxheat.TaskDistribution().sample(jax.random.key(0), (257,))
    many_tanks = params.replace(mass_kg=np.round(np.linspace(40, 60, 257) / 2.5).astype(np.float32) * 2.5)  # 9 tanks
    # the regret's reference is chunked with bang-bang's run; MCTS is scored without it
    for controller, p, optimum in (
        (BangBang(), params, True),
        (Optimal(), params, False),
        (Optimal(), many_tanks, False),
    ):
        _chunks_equal_one_batch(controller, p, tasks, optimum)
    traj = evaluate(BangBang(), params, tasks, trajectory=True).trajectory
    traj_chunked = evaluate(BangBang(), params, tasks, trajectory=True, chunk_size=100).trajectory
    for name in traj:
        np.testing.assert_array_equal(traj[name], traj_chunked[name])


def test_memory_plan_chunks_to_fit_the_budget(monkeypatch):
    monkeypatch.setenv("JAXHEAT_MEMORY_BYTES", str(2 * 10**9))
    plan = memory_plan(MctsPlanner.create(MctsConfig(num_simulations=100_000)), 10_000, 90)
    assert 1 <= plan.chunk_size < 10_000 and plan.peak_bytes <= 2 * 10**9
    assert memory_plan(BangBang(), 10, 90).chunk_size == 10
    assert memory_plan(BangBang(), 10**6, 90).chunk_size == 62_512  # 16 equal chunks of at most 65,536
    with pytest.raises(ValueError, match="chunk_size must be an integer >= 1"):
        memory_plan(BangBang(), 10, 90, chunk_size=0)


def test_evaluate_shows_progress_when_asked(capsys):
    tasks = jaxheat.TaskDistribution().sample(jax.random.key(0), (100,))
    evaluate(BangBang(), jaxheat.HeaterParams(), tasks, chunk_size=50, progress=True)
    err = capsys.readouterr().err
    assert "evaluate BangBang" in err and "/200 " in err  # the controller's 100 episodes, then the optimum's


def test_paths_that_cannot_be_written_are_error_lines_naming_the_path(tmp_path, capsys):
    (tmp_path / "a_file").write_text("x")
    (tmp_path / "dir.csv").mkdir()
    text = _error(["evaluate", "--n-tasks", "4", "--out", str(tmp_path / "dir.csv")], capsys)
    assert text == f"error: {tmp_path / 'dir.csv'}: is a directory, not a file name"
    text = _error(["simulate", "--out", str(tmp_path / "a_file" / "t.csv")], capsys)
    assert text == f"error: {tmp_path / 'a_file' / 't.csv'}: {tmp_path / 'a_file'} is a file, not a folder"
    text = _error(["export", "--checkpoint", str(tmp_path), "--out", str(tmp_path / "p.npz")], capsys)
    assert text.startswith("error: no checkpoint at")
    text = _error(["reproduce", "--out", str(tmp_path / "a_file")], capsys)
    assert text == f"error: --out {tmp_path / 'a_file'} is a file; give a folder"


def test_a_full_disk_keeps_the_old_file_and_names_it(tmp_path):
    path = tmp_path / "table.csv"
    write_table(path, [{"a": 1}])

    def full_disk(fh):
        fh.write(b"half")
        raise OSError(errno.ENOSPC, "No space left on device")

    with pytest.raises(OSError, match="No space left on device") as err:
        atomic_write(path, full_disk)
    assert err.value.filename == str(path)
    assert path.read_text() == "a\n1\n" and list(tmp_path.iterdir()) == [path]


@pytest.mark.parametrize(
    "argv, message",
    [
        (
            ["reproduce", "--ppo-steps", "0", "--out", "{tmp}/r"],
            "--ppo-steps: PPOConfig.total_timesteps must be an integer in [1, 10,000,000,000,000], got 0",
        ),
        (
            ["reproduce", "--mcts-simulations", "0", "--out", "{tmp}/r"],
            "--mcts-simulations: MctsConfig.num_simulations",
        ),
        (["reproduce", "--ucb-simulations", "-5", "--out", "{tmp}/r"], "--ucb-simulations: UcbMcts.num_simulations"),
        (["reproduce", "--checkpoint", "{tmp}/nope", "--out", "{tmp}/r"], "--checkpoint: no checkpoint at"),
    ],
)
def test_reproduce_checks_every_option_before_it_starts(argv, message, tmp_path, capsys):
    text = _error([a.replace("{tmp}", str(tmp_path)) for a in argv], capsys)
    assert message in text
    assert "[1/5]" not in capsys.readouterr().out and not (tmp_path / "r").exists()


def test_every_flag_has_help_and_shows_its_default(capsys):
    for command in ("simulate", "evaluate", "train", "export", "reproduce"):
        with pytest.raises(SystemExit):
            main([command, "--help"])
        text = capsys.readouterr().out
        assert "show this help message" in text
        if command == "train":
            for flag, default in (
                ("--num-envs", "256"),
                ("--anneal-lr", "true"),
                ("--hidden", "64,64"),
                ("--learning-rate", "0.001"),
                ("--features", "physics"),
            ):
                line = text[text.index("\n  " + flag + " ") :]
                assert f"(default {default}" in " ".join(line[:400].split()), flag
        if command == "evaluate":
            assert "(default: 1000)" in text and "(default: bang-bang)" in text and "(default: 0)" in text


def test_action_strings_of_another_length_warn_and_simulate_writes_the_trajectory(tmp_path, capsys):
    out = tmp_path / "traj.csv"
    assert main(["simulate", "--controller", "actions", "--actions", "0011", "--deadline", "6", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "warning: --actions has 4 actions but --deadline is 6; the heater is off for the last 2 steps" in err
    rows = out.read_text().strip().splitlines()
    assert rows[0] == "step,steps_left,temp_c,action,reward" and len(rows) == 1 + 7
    assert [r.split(",")[3] for r in rows[1:7]] == ["0", "0", "1", "1", "0", "0"]


def test_every_flag_of_every_command_has_a_description():
    import argparse

    from jaxheat.apps.cli import build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    assert set(sub.choices) == {
        "simulate",
        "evaluate",
        "identify",
        "example-log",
        "train",
        "export",
        "reproduce",
        "scenarios",
        "control",
        "fleet",
    }
    from jaxheat.apps.home.cli import build_parser as control_parser

    for command, parser in {**sub.choices, "control": control_parser()}.items():
        for action in parser._actions:
            assert action.help, f"jaxheat {command} {action.option_strings} has no help"


def test_an_output_file_in_a_missing_folder_is_an_error_and_no_folder_is_made(tmp_path, capsys):
    missing = tmp_path / "no" / "such"
    for argv in (
        ["evaluate", "--n-tasks", "4", "--out", str(missing / "e.csv")],
        ["simulate", "--out", str(missing / "s.csv")],
        ["export", "--checkpoint", str(tmp_path), "--out", str(missing / "p.npz")],
        ["identify", str(tmp_path / "trace.csv"), "--out", str(missing / "tank.json")],
    ):
        text = _error(argv, capsys)
        assert text.startswith(f"error: {missing}") and "does not exist (create it first)" in text, text
    assert not (tmp_path / "no").exists()


def _limited(kib: int, code: str) -> subprocess.CompletedProcess:
    """``code`` run by this Python under ``ulimit -v kib`` (address space, KiB)."""
    return subprocess.run(
        ["bash", "-c", f'ulimit -v {kib}; exec {sys.executable} -c "$0"', code],
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_the_memory_budget_honours_the_address_space_limit():
    free = _limited(
        3_000_000,
        "from jaxheat.core.memory import memory_limits, memory_budget_bytes; "
        "print(memory_budget_bytes()); print(memory_limits())",
    )
    assert free.returncode == 0, free.stderr
    budget, limits = free.stdout.splitlines()
    assert int(budget) < 1.5e9 and "ulimit -v" in limits


def test_a_limit_too_tight_for_jax_is_one_error_line_before_jax_loads():
    run = _limited(
        300_000,
        "import sys; from jaxheat.apps.launch import main; sys.argv=['jaxheat']; main(['evaluate', '--n-tasks', '4'])",
    )
    assert run.returncode == 1
    assert (
        run.stderr.strip().startswith("error: the address-space limit (ulimit -v) is 293 MiB")
        and "Traceback" not in run.stderr
    )


# -- round three ------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "argv, message",
    [
        (["evaluate", "--scenario", "os:path"], "scenario 'os:path' is a module, not a jaxheat.scenarios.Scenario"),
        (["evaluate", "--scenario", "daily", "--tasks", "week:²:W"], "need a region 1-15 and a season W, U or S"),
        (["evaluate", "--scenario", "home", "--tasks", "two-rate:1000000000"], "is 1.01e+13 task-steps, more than"),
        (["evaluate", "--scenario", "home", "--tasks", "households:10000000"], "for their arrays alone, more than"),
    ],
)
def test_specs_that_name_no_scenario_or_too_much_work_are_refused_in_words(argv, message, capsys, monkeypatch):
    monkeypatch.setenv("JAXHEAT_MEMORY_BYTES", str(12 * 10**9))
    text = _error(argv, capsys)
    assert text.startswith("error: ") and message in text and "Traceback" not in text


def test_a_day_whose_optimum_needs_nothing_has_no_regret_share(tmp_path, capsys):
    """A one-row draws file: the optimum's mean return is 0 (a ZeroDivisionError before)."""
    (tmp_path / "one.csv").write_text("litres\n5\n")
    argv = ["evaluate", "--scenario", "daily", "--controller", "thermostat", "--no-progress"]
    assert main([*argv, "--tasks", f"draws:{tmp_path / 'one.csv'}"]) == 0
    assert "regret / mean |optimal return|: n/a (the optimum's mean return is 0)" in capsys.readouterr().out


def test_an_export_given_as_a_checkpoint_is_named_as_an_export(tmp_path, capsys):
    from jaxheat.policy.deploy import export_policy
    from tests.corpus import cases
    from train.checkpoint import load_policy

    npz = export_policy(load_policy(cases.POLICIES / "paper.msgpack"), tmp_path / "p.npz")
    text = _error(["evaluate", "--controller", "ppo", "--checkpoint", str(npz), "--n-tasks", "4"], capsys)
    assert "is a policy export (the policy.npz of `jaxheat export`), not a training checkpoint" in text
    assert f"--controller exported --policy {npz}" in text


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="a folder no one can write: Linux's /proc")
@pytest.mark.parametrize(
    "argv",
    [
        ["evaluate", "--n-tasks", "4", "--out", "/proc/x.csv"],
        ["identify", "trace.csv", "--out", "/proc/t.json"],
        ["fleet", "--homes", "10", "--out", "/proc/fleet"],
        ["reproduce", "--out", "/proc/results"],
        ["train", "--runs-dir", "/proc/runs"],
    ],
    ids=["evaluate", "identify", "fleet", "reproduce", "train"],
)
def test_an_output_folder_that_cannot_be_written_is_found_before_the_work(argv, capsys):
    started = time.monotonic()
    text = _error(argv, capsys)
    assert "its folder /proc cannot be written" in text and time.monotonic() - started < 20


def test_the_scenarios_list_aligns_its_names_and_says_each_task_spec_once(capsys):
    assert main(["scenarios"]) == 0
    out = capsys.readouterr().out
    names = jaxheat.scenarios.names()
    width = max(len(n) for n in names)
    for name in names:
        assert any(line.startswith(f"{name:<{width}} ") for line in out.splitlines()), name
    assert out.count("week:REGION:SEASON (a real VDI 4655 week") == 1
