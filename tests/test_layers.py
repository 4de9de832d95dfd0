"""The wings depend one way, and jaxheat.policy.deploy runs on NumPy alone.

The import graph is read from the source with ``ast`` (imports inside functions
included), not from what happens to be imported at run time. So are the string references
that name a module (``"jaxheat.apps.gym:HeaterEnv"`` for Gymnasium, a scenario's lazy
registration, a report, a checkpoint's params class): each must point down or sideways.
"""

import ast
import re
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("jaxheat", "train")

# The wings, bottom (0) to top; a module may import (or name in a string) only modules of its
# own tier or lower ones. Wings of one tier may use each other (without a cycle).
TIERS = {
    "jaxheat.core": 0,  # params, tasks and distributions, checks, reward terms, io
    "jaxheat.plants": 1,  # the plant protocol, the lumped, stratified and heat pump models, identify
    "jaxheat.world": 1,  # draws, price and carbon signals, forecasts, the built-in data
    "jaxheat.episode": 2,  # specs, information modes, the env, the loop, the wrappers, the NumPy reference
    "jaxheat.scenarios": 3,  # one module per scenario, the registry
    "jaxheat.policy": 3,  # features, networks, domain, NumPy deploy
    "jaxheat.controllers": 4,
    "jaxheat.evaluation": 4,
    "jaxheat.fleet": 4,
    "train": 5,
    "jaxheat.apps": 6,  # the command line, reproduce, the home service, the Gymnasium adapters
    "jaxheat": 7,  # the package itself: its lazy top-level names and the Gymnasium ids
}
# Modules whose own names must not load JAX (NumPy-only deployment and the home service).
NUMPY_ONLY = (
    "jaxheat",
    "jaxheat.core",
    "jaxheat.plants",
    "jaxheat.world",
    "jaxheat.episode",
    "jaxheat.policy",
    "jaxheat.controllers",
    "jaxheat.apps",
    "jaxheat.apps.home",
    "jaxheat.apps.home.planner",  # the causal optimum of the home service
    "jaxheat.world.draw_model",
)


def tier(module: str) -> int:
    for wing in sorted(TIERS, key=len, reverse=True):
        if module == wing or module.startswith(wing + "."):
            return TIERS[wing]
    raise AssertionError(f"{module} is in no wing: add its folder to tests/test_layers.py")


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def modules() -> dict[str, Path]:
    return {module_name(p): p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")}


def import_graph() -> dict[str, set[str]]:
    """``{module: modules it imports}``; ``from a import b`` with ``a.b`` a module imports ``a.b``
    (and the package ``a`` only for its own names)."""
    found_modules = modules()
    graph = {}
    for name, path in found_modules.items():
        targets = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                found = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                subs = [f"{node.module}.{alias.name}" for alias in node.names]
                found = [s for s in subs if s in found_modules]
                if len(found) < len(subs):
                    found.append(node.module)
            else:
                continue
            targets |= {t for t in found if t in found_modules}
        graph[name] = targets - {name}
    return graph


REFERENCE = re.compile(r"^((?:jaxheat|train)(?:\.[A-Za-z_]\w*)*)(?::[A-Za-z_][\w.]*)?$")


def string_references() -> list[tuple[str, str, int]]:
    """``(module, the module a string names, line)`` for every string constant that is a
    module path or ``"module:attribute"`` (docstrings and messages are longer text)."""
    found_modules = modules()
    refs = []
    for name, path in found_modules.items():
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Constant) and isinstance(node.value, str):
                match = REFERENCE.match(node.value)
                if match and ":" in node.value or match and match.group(1) in found_modules and "." in node.value:
                    refs.append((name, match.group(1), node.lineno))
    return refs


def test_every_module_is_in_a_wing():
    for name in modules():
        tier(name)


def test_every_import_goes_down_the_wings():
    graph = import_graph()
    upward = [(a, b) for a, targets in graph.items() for b in targets if tier(b) > tier(a)]
    assert not upward, f"imports that go up a wing: {upward}"


def test_every_string_reference_to_a_module_points_down_or_sideways():
    found_modules = modules()
    refs = string_references()
    assert any(target == "jaxheat.apps.gym" for _, target, _ in refs)  # the Gymnasium entry points are read
    assert any(target.startswith("jaxheat.scenarios.") for _, target, _ in refs)  # and the lazy registrations
    missing = [(a, b, line) for a, b, line in refs if b not in found_modules]
    assert not missing, f"strings that name no module: {missing}"
    upward = [(a, b, line) for a, b, line in refs if tier(b) > tier(a)]
    assert not upward, f"string references that point up a wing: {upward}"


def test_the_entry_points_name_modules_that_exist():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    targets = list(project["scripts"].values())
    for group in project.get("entry-points", {}).values():
        targets += list(group.values())
    for target in targets:
        module, _, attribute = target.partition(":")
        assert module in modules(), target
        assert f"def {attribute}" in modules()[module].read_text(), target


def test_the_library_never_imports_train():
    graph = import_graph()
    bad = [
        (a, b)
        for a, targets in graph.items()
        for b in targets
        if a.startswith("jaxheat") and tier(a) < TIERS["train"] and b.split(".")[0] == "train"
    ]
    assert not bad, bad


def test_there_is_no_import_cycle():
    graph = import_graph()
    # A package imports its submodules' names, and every submodule implicitly imports its
    # package; those parent-child edges are not cycles of the code.
    edges = {a: {b for b in targets if not b.startswith(a + ".")} for a, targets in graph.items()}
    state: dict[str, int] = {}
    cycles = []

    def visit(node, path):
        state[node] = 1
        for nxt in sorted(edges.get(node, ())):
            if state.get(nxt) == 1:
                cycles.append(path[path.index(nxt) :] + [nxt])
            elif nxt not in state:
                visit(nxt, path + [nxt])
        state[node] = 2

    for node in sorted(edges):
        if node not in state:
            visit(node, [node])
    assert not cycles, f"import cycles: {cycles}"


BLOCK = """
import sys
class Block:
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in {blocked}:
            raise ImportError(f'{{name}} is blocked for this test')
sys.meta_path.insert(0, Block())
"""


def run_python(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)


def test_the_wings_packages_load_no_jax():
    code = (
        BLOCK.format(blocked={"jax", "jaxlib", "flax", "optax", "mctx"})
        + "\n".join(f"import {name}" for name in NUMPY_ONLY)
        + "\nprint('ok')"
    )
    result = run_python(code)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "ok"


def test_deploy_runs_with_jax_flax_and_gymnasium_unimportable(tmp_path):
    import jax
    import jax.numpy as jnp

    from jaxheat.controllers.ppo import PPOPolicy
    from jaxheat.policy.deploy import export_policy
    from jaxheat.policy.networks import ActorCritic

    net = ActorCritic().init(jax.random.key(0), jnp.zeros((1, 4)))
    path = export_policy(PPOPolicy(network=net), tmp_path / "policy.npz")
    code = (
        BLOCK.format(blocked={"jax", "jaxlib", "flax", "optax", "mctx", "gymnasium"})
        + f"""
from jaxheat.policy.deploy import NumpyPolicy
policy = NumpyPolicy.load({str(path)!r})
print(policy.act([20.0, 60.0, 20.0, 30.0]), sorted(m for m in sys.modules if m.split('.')[0] in ('jax', 'flax')))
"""
    )
    result = run_python(code)
    assert result.returncode == 0, result.stderr
    action, loaded = result.stdout.rsplit(" [", 1)
    assert action.strip() in ("0", "1") and loaded.strip() == "]"


def test_importing_jaxheat_is_cheap_and_still_registers_the_env():
    code = """
import sys, jaxheat, gymnasium
assert 'jax' not in sys.modules and 'jaxheat.apps.gym' not in sys.modules, sorted(sys.modules)
assert 'jaxheat/ImmersionHeater-v0' in gymnasium.registry
env = gymnasium.make('jaxheat/ImmersionHeater-v0', t0_c=20.0, target_c=60.0, deadline_steps=5)
obs, _ = env.reset(seed=0)
print(obs.tolist())
"""
    result = run_python(code)
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("[20.0, 60.0, 20.0, 5.0]")


def test_the_top_level_names_stay_functions_after_every_module_is_loaded():
    code = """
import types, jaxheat, jaxheat.evaluation.evaluator, jaxheat.evaluation.sweeps, jaxheat.controllers.mcts, train.trainer
bad = [n for n in jaxheat.__all__ if isinstance(getattr(jaxheat, n), types.ModuleType)]
print(bad)
"""
    result = run_python(code)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "[]"
