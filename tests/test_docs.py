"""Every Python block in the README and in docs/ runs as printed: the blocks are found by their
fence, not by a heading, so a new block is tested the day it is written.

A block runs in a fresh scope, in a temporary folder. Comment lines just above its fence say more:

    <!-- setup: NAME -->        first make the files it reads (SETUPS[NAME])
    <!-- check: NAME -->        then check what it left (CHECKS[NAME](scope, printed))
    <!-- not run: reason -->    it cannot run here, and says why (the SB3 block needs its extra)

A block followed by a paragraph ``prints`` and an indented block must print exactly that. A
shell block marked ``<!-- run: commands -->`` is run line by line, each ``jaxheat ...`` line
through the command's own entry point (in-process), in one folder, so that each command reads
what the one before it wrote.
"""

import contextlib
import io
import json
import re
import shlex
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
FENCE = re.compile(r"((?:<!-- [a-z ]+: [^>]*-->\n)*)```(python|sh)\n(.*?)```(\n\nprints\n\n((?:    [^\n]*\n)+))?", re.S)
MARK = re.compile(r"<!-- ([a-z ]+): ([^>]*?) -->")


def _blocks():
    for page in PAGES:
        text = page.read_text()
        for match in FENCE.finditer(text):
            marks = dict(MARK.findall(match.group(1)))
            line = text[: match.start(2)].count("\n") + 1
            language, code, printed = match.group(2), match.group(3), match.group(5)
            if language == "sh" and "run" not in marks:
                continue  # a shell block is an example unless it is marked to run
            yield pytest.param(page, language, code, marks, printed, id=f"{page.relative_to(ROOT)}:{line}")


BLOCKS = list(_blocks())


def _policy_files(folder: Path) -> None:
    """What the deploy block reads: an exported any-tank policy and an identified tank.json."""
    from jaxheat.core.params import PARAM_FIELDS, HeaterParams
    from jaxheat.policy.deploy import export_policy
    from tests.corpus import cases
    from train.checkpoint import load_policy

    export_policy(load_policy(cases.POLICIES / "wide.msgpack"), folder / "any-tank.npz")
    home = HeaterParams(mass_kg=150.0, h_w_per_m2_k=2.0 / 1.5, power_on_w=3000.0, ambient_c=18.0)
    (folder / "tank.json").write_text(json.dumps({"params": {n: float(getattr(home, n)) for n in PARAM_FIELDS}}))


SETUPS = {"any-tank": _policy_files}


def _check_paper_loop(scope, printed):
    np.testing.assert_array_equal(scope["final"].episode_return, scope["returns"])
    assert np.all(np.asarray(scope["final"].on_steps) == 55)
    assert "[ 4370. 10450.]" in printed


def _check_prices(scope, printed):
    costs = {line.split()[0]: line for line in printed.splitlines()}
    assert set(costs) == {"BangBang", "LatestStart", "CheapestSteps"}
    assert np.all(scope["ev"]["cost"] < scope["optimum"]["cost"] * 1.01)  # CheapestSteps, the last one


def _check_daily(scope, printed):
    lines = {line.split()[0]: line.split() for line in printed.splitlines()}
    assert set(lines) == {"Thermostat", "JustInTime"}
    assert float(lines["JustInTime"][1]) < float(lines["Thermostat"][1])  # net Wh
    assert float(lines["JustInTime"][3]) <= float(lines["Thermostat"][3])  # litres below 45 C
    assert scope["obs"].shape == (19,)


def _check_scenario(scope, printed):
    from jaxheat.apps.cli import main

    with contextlib.redirect_stdout(io.StringIO()) as out:
        code = main(
            ["evaluate", "--scenario", "small", "--controller", "latest-start", "--n-tasks", "16", "--no-progress"]
        )
    assert code == 0 and "16 small-tank tasks" in out.getvalue()


def _check_deploy(scope, printed):
    assert scope["relay"] in (0, 1)


def _check_own_tank(folder: Path, printed: str):
    saved = json.loads((folder / "tank.json").read_text())
    assert saved["params"]["mass_kg"] == pytest.approx(150.0, rel=0.02)  # the example log's tank
    assert "on_target rate" in printed and float(printed.split("on_target rate")[1].split()[0]) >= 0.99


CHECKS = {
    "paper-loop": _check_paper_loop,
    "prices": _check_prices,
    "daily": _check_daily,
    "scenario": _check_scenario,
    "deploy": _check_deploy,
    "own-tank": _check_own_tank,
}


@pytest.mark.parametrize("page, language, code, marks, printed", BLOCKS)
def test_every_block_runs_as_printed(page, language, code, marks, printed, tmp_path, monkeypatch):
    if "not run" in marks:
        assert len(marks["not run"]) > 10, "a block that is not run says why"
        pytest.skip(marks["not run"])
    from jaxheat import scenarios

    monkeypatch.chdir(tmp_path)
    if "setup" in marks:
        SETUPS[marks["setup"]](tmp_path)
    registered = set(scenarios.names())
    try:
        if language == "python":
            scope: dict = {}
            with contextlib.redirect_stdout(io.StringIO()) as out:
                exec(compile(code, str(page), "exec"), scope)
        else:
            scope = tmp_path
            with contextlib.redirect_stdout(io.StringIO()) as out:
                for line in code.splitlines():
                    line = line.split("  #")[0].strip()
                    if line.startswith("jaxheat "):
                        from jaxheat.apps.launch import main

                        assert main(shlex.split(line)[1:]) == 0, line
        if printed is not None:
            assert out.getvalue().splitlines() == [line[4:] for line in printed.splitlines()]
        if "check" in marks:
            CHECKS[marks["check"]](scope, out.getvalue())
    finally:
        for name in set(scenarios.names()) - registered:
            scenarios.unregister(name)


def test_every_marker_names_a_known_setup_or_check_and_each_is_used():
    used = {"setup": set(), "check": set()}
    for param in BLOCKS:
        marks = param.values[3]
        for kind in used:
            if kind in marks:
                assert marks[kind] in (SETUPS if kind == "setup" else CHECKS), f"{param.id}: unknown {kind}"
                used[kind].add(marks[kind])
    assert used["setup"] == set(SETUPS) and used["check"] == set(CHECKS)


def test_the_readme_is_short_and_every_docs_page_is_in_the_site():
    assert len((ROOT / "README.md").read_text().splitlines()) <= 200
    site = (ROOT / "mkdocs.yml").read_text()
    for page in PAGES[1:]:
        assert f": {page.name}" in site, f"{page.name} is not in mkdocs.yml's nav"


def test_the_readme_links_to_pages_that_exist():
    text = (ROOT / "README.md").read_text()
    for target in re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", text):
        if not target.startswith("http"):
            assert (ROOT / target).exists(), target
