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

    code = re.search(
        r"## Adding a scenario, a controller, a feature set or a tank model\n.*?```python\n(.*?)```",
        README.read_text(),
        re.S,
    ).group(1)
    try:
        exec(compile(code, "README.md", "exec"), {})
        assert (
            main(
                ["evaluate", "--scenario", "small", "--controller", "latest-start", "--n-tasks", "16", "--no-progress"]
            )
            == 0
        )
        assert "16 small-tank tasks" in capsys.readouterr().out
    finally:
        scenarios.unregister("small")


def test_the_deploy_block_runs_as_printed(tmp_path, monkeypatch):
    """'Your own tank' step 5: an exported any-tank policy and an identified tank.json."""
    import json

    from jaxheat.core.params import PARAM_FIELDS, HeaterParams
    from jaxheat.policy.deploy import export_policy
    from tests.corpus import cases
    from train.checkpoint import load_policy

    code = re.search(r"5\. \*\*Deploy\*\*.*?```python\n(.*?)```", README.read_text(), re.S).group(1)
    export_policy(load_policy(cases.POLICIES / "wide.msgpack"), tmp_path / "any-tank.npz")
    home = HeaterParams(mass_kg=150.0, h_w_per_m2_k=2.0 / 1.5, power_on_w=3000.0, ambient_c=18.0)
    (tmp_path / "tank.json").write_text(json.dumps({"params": {n: float(getattr(home, n)) for n in PARAM_FIELDS}}))
    monkeypatch.chdir(tmp_path)
    scope: dict = {}
    exec(compile(code, "README.md", "exec"), scope)
    assert scope["relay"] in (0, 1)


def test_the_export_examples_write_distinct_files():
    outs = re.findall(r"jaxheat export --checkpoint \S+ --out (\S+?)`?\s", README.read_text())
    assert len(outs) >= 2 and len(set(outs)) == len(outs), outs


def test_your_own_tank_step_3_scores_a_home_tank_on_home_tasks(tmp_path, capsys):
    import json

    from jaxheat.apps.cli import main
    from jaxheat.core.params import PARAM_FIELDS, HeaterParams

    home = HeaterParams(mass_kg=150.0, h_w_per_m2_k=2.0 / 1.5, power_on_w=3000.0, ambient_c=18.0)
    (tmp_path / "tank.json").write_text(json.dumps({"params": {n: float(getattr(home, n)) for n in PARAM_FIELDS}}))
    command = re.search(r"3\. \*\*Evaluate\*\*.*?`(jaxheat evaluate [^`]+)`", README.read_text(), re.S).group(1)
    args = command.split()[1:] + ["--n-tasks", "100", "--no-progress"]
    args[args.index("tank.json")] = str(tmp_path / "tank.json")
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "tariff scenario" in out and float(out.split("on_target rate")[1].split()[0]) >= 0.99


def test_the_stratified_block_runs_and_prints_what_the_readme_says():
    text = README.read_text()
    code = re.search(r"## Tanks that stratify, and heat pumps\n.*?```python\n(.*?)```", text, re.S).group(1)
    printed = re.search(
        r"## Tanks that stratify, and heat pumps\n.*?```\n\nprints\n\n((?:    [^\n]*\n)+)", text, re.S
    ).group(1)
    with contextlib.redirect_stdout(io.StringIO()) as out:
        exec(compile(code, "README.md", "exec"), {})
    assert out.getvalue().splitlines() == [line[4:] for line in printed.splitlines()]
