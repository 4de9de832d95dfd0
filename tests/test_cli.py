import json

import pytest

from jaxheat import __version__
from jaxheat.apps.cli import main


def test_version(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["--version"])
    assert exit_info.value.code == 0 and __version__ in capsys.readouterr().out


def test_simulate_prints_the_trajectory_and_the_papers_totals(capsys):
    assert main(["simulate", "--controller", "bang-bang", "--deadline", "30"]) == 0
    out = capsys.readouterr().out
    assert "on_steps        23" in out and "heat_wh         4370.0" in out and out.count("\n") > 30


def test_simulate_with_an_action_string(capsys):
    assert main(["simulate", "--controller", "actions", "--actions", "000111", "--deadline", "6"]) == 0
    assert "on_steps        3" in capsys.readouterr().out


def test_evaluate_writes_csv_and_json(tmp_path, capsys):
    assert main(["evaluate", "--controller", "optimal", "--n-tasks", "20", "--out", str(tmp_path / "m.csv")]) == 0
    lines = (tmp_path / "m.csv").read_text().splitlines()
    assert len(lines) == 21 and "regret" in lines[0]
    assert main(["evaluate", "--controller", "bang-bang", "--n-tasks", "20", "--out", str(tmp_path / "s.json")]) == 0
    summary = json.loads((tmp_path / "s.json").read_text())[0]
    assert summary["episodes"] == 20 and summary["regret_mean"] > 0


@pytest.mark.parametrize("argv, message", [
    (["simulate", "--deadline", "0"], "deadline_steps"),
    (["simulate", "--param", "eta=2"], "eta"),
    (["simulate", "--param", "mass=2"], "NAME=VALUE"),
    (["simulate", "--controller", "mcts", "--simulations", "0"], "num_simulations"),
    (["simulate", "--controller", "ppo"], "--checkpoint"),
    (["evaluate", "--n-tasks", "0"], "--n-tasks"),
    (["evaluate", "--out", "x.txt"], ".csv or .json"),
])
def test_bad_command_lines_exit_with_a_clear_error(argv, message):
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert message in str(exit_info.value)
