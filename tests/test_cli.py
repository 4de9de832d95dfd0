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


@pytest.mark.parametrize(
    "argv, message",
    [
        (["simulate", "--deadline", "0"], "deadline_steps"),
        (["simulate", "--param", "eta=2"], "eta"),
        (["simulate", "--param", "mass=2"], "NAME=VALUE"),
        (["simulate", "--controller", "mcts", "--simulations", "0"], "num_simulations"),
        (["simulate", "--controller", "ppo"], "--checkpoint"),
        (["evaluate", "--n-tasks", "0"], "--n-tasks"),
        (["evaluate", "--out", "x.txt"], ".csv or .json"),
        (["evaluate", "--tasks", "week:4:W"], "scenario 'paper' names no tasks"),
        (["evaluate", "--scenario", "daily", "--tasks", "week:16:W"], "region 1-15"),
        (["evaluate", "--scenario", "daily", "--tasks", "month:1"], "draws:FILE.csv"),
        (["evaluate", "--scenario", "daily", "--tasks", "draws:/no/such.csv"], "cannot read draws /no/such.csv"),
        (["evaluate", "--scenario", "daily", "--tasks", "week:4:W", "--n-tasks", "3"], "not both"),
        (["evaluate", "--controller", "exported"], "--policy"),
    ],
)
def test_bad_command_lines_exit_with_a_clear_error(argv, message):
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert message in str(exit_info.value)


def test_evaluate_runs_your_own_draws_as_one_continuing_task(tmp_path, capsys):
    """``--tasks draws:FILE.csv``: a CSV of litres per step is one task, as long as the file;
    the totals line sums it (what ``jaxheat control --replay-week`` prints too)."""
    litres = [0.0] * 30
    litres[5], litres[20] = 12.0, 30.0
    (tmp_path / "mine.csv").write_text("litres\n" + "".join(f"{v}\n" for v in litres))
    assert (
        main(
            [
                "evaluate",
                "--scenario",
                "daily",
                "--controller",
                "thermostat",
                "--tasks",
                f"draws:{tmp_path / 'mine.csv'}",
                "--no-optimum",
                "--no-progress",
            ]
        )
        == 0
    )
    out = capsys.readouterr().out.splitlines()
    assert "1 task(s) of 30 steps" in out[0] and ", 42.0 L drawn, " in out[1]
    cold = "".join(f"{v},-5.0\n" for v in litres)  # an ambient_c column: the task's conditions, step by step
    (tmp_path / "cold.csv").write_text("litres,ambient_c\n" + cold)
    for name in ("mine", "cold"):
        assert (
            main(
                [
                    "evaluate",
                    "--scenario",
                    "daily",
                    "--controller",
                    "thermostat",
                    "--tasks",
                    f"draws:{tmp_path / f'{name}.csv'}",
                    "--no-progress",
                    "--no-optimum",
                    "--out",
                    str(tmp_path / f"{name}.json"),
                ]
            )
            == 0
        )
    ends = {
        name: json.loads((tmp_path / f"{name}.json").read_text())[0]["net_heat_wh_mean"] for name in ("mine", "cold")
    }
    assert ends["cold"] > ends["mine"]  # at -5 C the tank loses more: less of its heat is still in it
    with pytest.raises(SystemExit, match="its one-node closed form plans with the params' constant ambient_c"):
        main(
            [
                "evaluate",
                "--scenario",
                "daily",
                "--controller",
                "latest-start",
                "--tasks",
                f"draws:{tmp_path / 'cold.csv'}",
            ]
        )
    (tmp_path / "bad.csv").write_text("litres\n1\n-2\n")
    with pytest.raises(SystemExit, match=r"bad.csv:3: litres must be a finite number >= 0"):
        main(["evaluate", "--scenario", "daily", "--tasks", f"draws:{tmp_path / 'bad.csv'}"])
