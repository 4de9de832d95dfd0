"""Parts, not switches: outside the modules that own them, the code never compares a part's
registered name, keys a dict literal by one, or asks an object what it is with ``getattr``
or ``hasattr`` and a literal name (read from the source with ``ast``)."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

# The modules that own a kind of name, and other allowed places, each with its reason.
ALLOWED = {
    "jaxheat/scenarios/__init__.py": "the scenario and tank-set registry registers them by name",
    "jaxheat/scenarios/base.py": "a scenario says which tank set and feature set are its own",
    "jaxheat/scenarios/paper.py": "the paper scenario names its own recipe",
    "jaxheat/scenarios/tariff.py": "the tariff scenario names its objectives and recipe",
    "jaxheat/scenarios/daily.py": "the daily scenarios name their recipe and task specs",
    "jaxheat/scenarios/home.py": "the home scenario names its tank set and recipe",
    "jaxheat/scenarios/tanks.py": "the built-in tank sets register their names",
    "jaxheat/episode/information.py": "the information modes' registry",
    "jaxheat/policy/features.py": "the feature sets' registry and their variants",
    "train/shaping.py": "the shapings' registry",
    "train/config.py": "the config resolves the 'auto' of features and shaping from the scenario's recipe",
    "jaxheat/fleet/registry.py": "the fleet controllers' registry",
    "jaxheat/apps/registry.py": "the command line's controller registry",
    "jaxheat/apps/home/controllers.py": "the home service's controller registry",
    "jaxheat/evaluation/versus_ochre.py": "the OCHRE set-ups' table",
    "jaxheat/policy/deploy.py": "an export's JSON spec has a 'history' entry (the file format)",
    # The reports label their table rows with the command-line names of the controllers they score.
    "jaxheat/apps/reproduce/__init__.py": "the paper report's rows",
    "jaxheat/apps/reproduce/figures.py": "the paper figures' curves",
    "jaxheat/apps/reproduce/report.py": "the paper report's summary reads its rows",
    "jaxheat/apps/reproduce/tariff_scenario.py": "the tariff report's rows",
    "jaxheat/apps/reproduce/daily_scenario.py": "the daily report's rows",
    "jaxheat/apps/reproduce/weeks_scenario.py": "the weeks report's rows",
    "jaxheat/apps/reproduce/home_scenario.py": "the home report's rows",
    "jaxheat/apps/reproduce/plant_scenario.py": "the plant reports' rows",
}
# getattr/hasattr with a literal name, where it reads an object this code does not own.
DUCK_TYPED = {
    "jaxheat/evaluation/evaluator.py": "check_controller says what a user's object lacks (act, prepare, predict)",
    "jaxheat/controllers/host.py": "from_sb3 checks a Stable-Baselines3 model's predict",
    "jaxheat/controllers/mcts.py": "a critic given as a bound method (value_fn.__self__)",
    "jaxheat/core/tasks.py": "a TaskDistribution's banks are user objects with horizon and sample",
    "jaxheat/apps/gym.py": "os.register_at_fork exists on POSIX only",
    "jaxheat/apps/home/service.py": "paho's reason codes (is_failure) differ between its versions",
    "jaxheat/apps/cli.py": "argparse namespaces: the subcommands share helpers, each sets its own flags",
    "jaxheat/apps/reproduce/__init__.py": "argparse namespaces of the reproduce subcommand and its --demo runs",
    "jaxheat/core/io.py": "an OSError's optional filename2",
    "jaxheat/policy/deploy.py": "an OSError's optional strerror",
    "train/config.py": "an OSError's optional strerror",
}


def registered_names() -> set[str]:
    from jaxheat import scenarios
    from jaxheat.apps.home.controllers import home_controller_names
    from jaxheat.apps.registry import CONTROLLERS
    from jaxheat.episode.information import information_names
    from jaxheat.evaluation.versus_ochre import MODELS
    from jaxheat.fleet.registry import fleet_controller_names
    from jaxheat.policy.features import feature_set_names
    from train.shaping import shaping_names

    names = set(scenarios.names()) | set(scenarios.tank_set_names()) | set(feature_set_names())
    names |= set(information_names()) | set(shaping_names()) | set(CONTROLLERS) | set(fleet_controller_names())
    names |= set(home_controller_names())
    names |= set(MODELS) | {"stratified", "heat-pump", "lumped"}  # the plants, as the scenarios and OCHRE name them
    return names


def _strings(node) -> list[str]:
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return [node.value]
    if isinstance(node, (ast.Tuple, ast.List, ast.Set)):
        return [e.value for e in node.elts if isinstance(e, ast.Constant) and isinstance(e.value, str)]
    return []


def findings() -> tuple[list[str], list[str]]:
    names = registered_names()
    compared, sniffed = [], []
    for path in sorted(list((ROOT / "jaxheat").rglob("*.py")) + list((ROOT / "train").rglob("*.py"))):
        rel = path.relative_to(ROOT).as_posix()
        for node in ast.walk(ast.parse(path.read_text(), rel)):
            if isinstance(node, ast.Compare):
                found = [s for part in (node.left, *node.comparators) for s in _strings(part) if s in names]
                if found and rel not in ALLOWED:
                    compared.append(f"{rel}:{node.lineno} compares {found}")
            elif isinstance(node, ast.Dict):
                found = [s for key in node.keys if key is not None for s in _strings(key) if s in names]
                if found and rel not in ALLOWED:
                    compared.append(f"{rel}:{node.lineno} keys a dict by {found}")
            elif (
                isinstance(node, ast.Call)
                and isinstance(node.func, ast.Name)
                and node.func.id in ("getattr", "hasattr")
            ):
                literal = len(node.args) >= 2 and isinstance(node.args[1], ast.Constant)
                defaulted = node.func.id == "hasattr" or len(node.args) == 3
                if literal and defaulted and rel not in DUCK_TYPED:
                    sniffed.append(f"{rel}:{node.lineno} {node.func.id}(..., {node.args[1].value!r}, ...)")
    return compared, sniffed


def test_no_module_compares_a_registered_name_it_does_not_own():
    compared, _ = findings()
    assert not compared, "a part's name compared or keyed outside its owner:\n" + "\n".join(compared)


def test_no_module_asks_an_object_what_it_is():
    _, sniffed = findings()
    assert not sniffed, "getattr/hasattr with a literal name (declare a hook instead):\n" + "\n".join(sniffed)


def test_the_allow_lists_name_modules_that_exist():
    for rel in (*ALLOWED, *DUCK_TYPED):
        assert (ROOT / rel).is_file(), rel
