"""The README's quick start runs as printed, and prints what its comments say."""

import contextlib
import io
import re
from pathlib import Path

import numpy as np

README = Path(__file__).resolve().parent.parent / "README.md"


def test_the_quick_start_block_runs_and_agrees_with_itself():
    code = re.search(r"## Quick start \(Python\)\n\n```python\n(.*?)```", README.read_text(), re.S).group(1)
    scope: dict = {}
    with contextlib.redirect_stdout(io.StringIO()) as out:
        exec(compile(code, "README.md", "exec"), scope)
    np.testing.assert_array_equal(scope["final"].episode_return, scope["returns"])
    assert np.all(np.asarray(scope["final"].on_steps) == 55)
    assert "[ 4370. 10450.]" in out.getvalue()


def test_the_prices_block_runs_and_the_price_aware_controller_is_cheapest():
    code = re.search(r"## Prices and carbon\n.*?```python\n(.*?)```", README.read_text(), re.S).group(1)
    scope: dict = {}
    with contextlib.redirect_stdout(io.StringIO()) as out:
        exec(compile(code, "README.md", "exec"), scope)
    costs = {line.split()[0]: line for line in out.getvalue().splitlines()}
    assert set(costs) == {"BangBang", "LatestStart", "CheapestSteps"}
    assert np.all(scope["ev"]["cost"] < scope["optimum"]["cost"] * 1.01)  # CheapestSteps, the last one


def test_the_daily_block_runs_and_just_in_time_serves_more_hot_water_on_less_energy():
    code = re.search(r"## A day in a real home\n.*?```python\n(.*?)```", README.read_text(), re.S).group(1)
    scope: dict = {}
    with contextlib.redirect_stdout(io.StringIO()) as out:
        exec(compile(code, "README.md", "exec"), scope)
    lines = {line.split()[0]: line.split() for line in out.getvalue().splitlines()}
    assert set(lines) == {"Thermostat", "JustInTime"}
    assert float(lines["JustInTime"][1]) < float(lines["Thermostat"][1])  # net Wh
    assert float(lines["JustInTime"][3]) <= float(lines["Thermostat"][3])  # litres below 45 C
    assert scope["obs"].shape == (19,)


def test_the_adding_a_scenario_block_registers_a_scenario_the_command_line_evaluates(capsys):
    from jaxheat import scenarios
    from jaxheat.apps.cli import main

    code = re.search(r"## Adding a scenario, a controller, a feature set or a tank model\n.*?```python\n(.*?)```", README.read_text(),
                     re.S).group(1)
    try:
        exec(compile(code, "README.md", "exec"), {})
        assert main(["evaluate", "--scenario", "small", "--controller", "latest-start", "--n-tasks", "16",
                     "--no-progress"]) == 0
        assert "16 small-tank tasks" in capsys.readouterr().out
    finally:
        scenarios.unregister("small")
