"""The layers depend one way, and jaxheat.deploy runs on NumPy alone.

The import graph is read from the source with ``ast`` (imports inside functions
included), not from what happens to be imported at run time.
"""

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("jaxheat", "train")

# Layer of each library module, bottom (0) to top; a module may import only its own
# layer or lower ones. train/ sits above the library; the apps above everything.
CORE = ("jaxheat", "jaxheat.params", "jaxheat.physics", "jaxheat.env", "jaxheat.loop", "jaxheat.wrappers",
        "jaxheat.reference", "jaxheat.features", "jaxheat.networks", "jaxheat.gym", "jaxheat.io", "jaxheat.deploy", "jaxheat.identify", "jaxheat.pytrees",
        "jaxheat.signals", "jaxheat.tariff", "jaxheat.data.derive_de_signals", "jaxheat.draws", "jaxheat.daily", "jaxheat.home",
        "jaxheat.data.derive_vdi_draws", "jaxheat.reward", "jaxheat.plant", "jaxheat.stratified", "jaxheat.heatpump", "jaxheat.domain", "jaxheat.scenarios", "jaxheat.scenarios.base",
        "jaxheat.scenarios.tanks", "jaxheat.scenarios.paper", "jaxheat.scenarios.tariff", "jaxheat.scenarios.daily",
        "jaxheat.scenarios.home", "jaxheat.fleet", "jaxheat.fleet_reference", "jaxheat.forecast")


def layer(module: str) -> int:
    if module.startswith("jaxheat.apps"):
        return 4
    if module == "train" or module.startswith("train."):
        return 3
    if module in ("jaxheat.evaluate", "jaxheat.sweeps", "jaxheat.versus_ochre", "jaxheat.comfort"):
        return 2
    if module.startswith("jaxheat.controllers"):
        return 1
    assert module in CORE, f"{module} has no layer: add it to tests/test_layers.py"
    return 0


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def import_graph() -> dict[str, set[str]]:
    modules = {module_name(p): p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")}
    graph = {}
    for name, path in modules.items():
        targets = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                found = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                found = [node.module] + [f"{node.module}.{alias.name}" for alias in node.names]
            else:
                continue
            targets |= {t for t in found if t in modules}
        graph[name] = targets - {name}
    return graph


def test_every_import_goes_down_the_layers():
    graph = import_graph()
    upward = [(a, b) for a, targets in graph.items() for b in targets if layer(b) > layer(a)]
    assert not upward, f"imports that go up a layer: {upward}"


def test_the_library_never_imports_train():
    graph = import_graph()
    bad = [(a, b) for a, targets in graph.items() for b in targets
           if a.startswith("jaxheat") and not a.startswith("jaxheat.apps") and b.split(".")[0] == "train"]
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
                cycles.append(path[path.index(nxt):] + [nxt])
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


def test_deploy_runs_with_jax_flax_and_gymnasium_unimportable(tmp_path):
    from jaxheat.controllers.ppo import PPOPolicy
    from jaxheat.deploy import export_policy
    from jaxheat.networks import ActorCritic
    import jax
    import jax.numpy as jnp

    net = ActorCritic().init(jax.random.key(0), jnp.zeros((1, 4)))
    path = export_policy(PPOPolicy(network=net), tmp_path / "policy.npz")
    code = BLOCK.format(blocked={"jax", "jaxlib", "flax", "optax", "mctx", "gymnasium"}) + f"""
from jaxheat.deploy import NumpyPolicy
policy = NumpyPolicy.load({str(path)!r})
print(policy.act([20.0, 60.0, 20.0, 30.0]), sorted(m for m in sys.modules if m.split('.')[0] in ('jax', 'flax')))
"""
    result = run_python(code)
    assert result.returncode == 0, result.stderr
    action, loaded = result.stdout.rsplit(" [", 1)
    assert action.strip() in ("0", "1") and loaded.strip() == "]"


def test_importing_jaxheat_is_cheap_and_still_registers_the_env():
    code = """
import sys, jaxheat, gymnasium
assert 'jax' not in sys.modules and 'jaxheat.gym' not in sys.modules, sorted(sys.modules)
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
import types, jaxheat, jaxheat.evaluate, jaxheat.sweeps, jaxheat.controllers.mcts, train.trainer
bad = [n for n in jaxheat.__all__ if isinstance(getattr(jaxheat, n), types.ModuleType)]
print(bad)
"""
    result = run_python(code)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "[]"
