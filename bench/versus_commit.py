"""Time one case on this checkout and on an older commit, alternately, in one run.

    python bench/versus_commit.py [--case mcts] [--baseline bc56f37] [--rounds 3]

The older commit's package is unpacked with ``git archive`` into a temporary folder (nothing
is written to this repository), and each round runs the case in a fresh subprocess on the
baseline and then on this checkout, with the same Python and packages. Each subprocess
compiles first and times after, so compile time is not counted. Prints each round's
numbers and the ratio of the medians (this checkout's speed over the baseline's).

Cases, each through the public API both commits share:

* ``mcts``: ``bench/mcts_speed.py``'s "mctx gumbel | rollout | 1024" row (the paper's task
  T0 20, target 60, D 60, batch 15, replanning every step): simulations per second.
* ``rollout``: ``bench/env_throughput.py``'s "jaxheat.rollout, unroll 1" row (the bang-bang
  rule with every running total, 90-step episodes, ``--argument`` episodes, 16,384 by
  default): tank-steps per second, and a checksum of the returns (equal on both commits when
  the returns are bit for bit the same).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CASES = {
    "mcts": """
import json, sys, time
sys.meta_path = [f for f in sys.meta_path if "Editable" not in repr(f)]  # only PYTHONPATH's jaxheat
import jax, numpy as np
import jaxheat
import importlib.util
if importlib.util.find_spec("jaxheat.evaluation") is not None:
    from jaxheat.evaluation.evaluator import evaluate
else:  # before the wings (bc56f37)
    from jaxheat.evaluate import evaluate
from jaxheat.controllers.mcts import MctsConfig, MctsPlanner
sims, batch = int(sys.argv[1]), 15
params = jaxheat.HeaterParams()
tasks = jaxheat.Task(20.0, 60.0, np.full(batch, 60))
planner = MctsPlanner.create(MctsConfig(num_simulations=sims, leaf="rollout"))
evaluate(planner, params, tasks, with_optimum=False)  # compile
start = time.perf_counter()
ev = evaluate(planner, params, tasks, jax.random.key(1))
seconds = time.perf_counter() - start
print(json.dumps({"rate": sims * 60 * batch / seconds, "unit": "simulations/s",
                  "on_steps": int(np.median(ev["on_steps"])), "package": jaxheat.__file__}))
""",
    "rollout": """
import hashlib, json, sys, time
sys.meta_path = [f for f in sys.meta_path if "Editable" not in repr(f)]  # only PYTHONPATH's jaxheat
import jax, jax.numpy as jnp, numpy as np
import jaxheat
try:
    from jaxheat.episode.wrappers import tally, tally_step
except ImportError:  # before the wings (bc56f37)
    from jaxheat.wrappers import tally, tally_step
n, steps = int(sys.argv[1]), 90
params = jaxheat.HeaterParams()
t0 = jnp.asarray(np.random.default_rng(0).uniform(15.0, 60.0, n), jnp.float32)
states = jaxheat.init_state(jaxheat.Task(t0, 60.0, steps))
def bang_bang(state, key):
    s = state.env_state
    return jnp.where(s.temp_c < s.target_c - 1.0, 1, jnp.where(s.temp_c < s.target_c, s.last_action, 0))
run = jax.jit(lambda s: jaxheat.rollout(params, tally(s), bang_bang, steps, step_fn=tally_step())[0])
final = jax.block_until_ready(run(states))  # compile
calls, start = 0, time.perf_counter()
while time.perf_counter() - start < 2.0:
    jax.block_until_ready(run(states))
    calls += 1
seconds = (time.perf_counter() - start) / calls
digest = hashlib.sha256(np.asarray(final.episode_return).tobytes()).hexdigest()[:16]
print(json.dumps({"rate": n * steps / seconds, "unit": "tank-steps/s", "returns_sha256": digest,
                  "package": jaxheat.__file__}))
""",
}


DEFAULT_ARGUMENT = {"mcts": "1024", "rollout": "16384"}


def unpack(commit: str, into: Path) -> Path:
    """The commit's ``jaxheat`` package, unpacked under ``into``."""
    archive = into / "baseline.tar"
    with open(archive, "wb") as out:
        subprocess.run(["git", "-C", str(ROOT), "archive", commit, "jaxheat"], stdout=out, check=True)
    with tarfile.open(archive) as tar:
        tar.extractall(into, filter="data")
    return into


def run_case(case: str, path: Path, argument: str) -> dict:
    env = {**os.environ, "PYTHONPATH": str(path)}
    done = subprocess.run(
        [sys.executable, "-c", CASES[case], argument],
        env=env,
        cwd=tempfile.gettempdir(),
        capture_output=True,
        text=True,
    )
    if done.returncode:
        raise SystemExit(f"the {case} case failed on {path}:\n{done.stderr[-3000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--case", choices=sorted(CASES), default="mcts")
    parser.add_argument("--baseline", default="bc56f37", help="the commit to compare with (default bc56f37)")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument(
        "--argument",
        default=None,
        help="the case's argument (mcts: simulations per decision, 1024; rollout: episodes, 16384)",
    )
    args = parser.parse_args()
    args.argument = args.argument or DEFAULT_ARGUMENT[args.case]
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    with tempfile.TemporaryDirectory() as tmp:
        baseline = unpack(args.baseline, Path(tmp))
        rates = {args.baseline: [], "this checkout": []}
        digests = {name: set() for name in rates}
        for r in range(args.rounds):
            for name, path in ((args.baseline, baseline), ("this checkout", ROOT)):
                out = run_case(args.case, path, args.argument)
                rates[name].append(out["rate"])
                digests[name].add(out.get("returns_sha256"))
                print(f"round {r + 1}: {name:14s} {out['rate']:.4g} {out['unit']}  {out}", flush=True)
    old, new = (statistics.median(v) for v in rates.values())
    print(
        f"{args.case} ({args.argument}): this checkout ({head.stdout.strip()}) {new:.4g} against {args.baseline} "
        f"{old:.4g} {out['unit']} (medians of {args.rounds} alternating rounds): {new / old:.2f}x"
    )
    if None not in digests["this checkout"]:
        same = len(digests[args.baseline] | digests["this checkout"]) == 1
        print(f"returns on both commits: {'bit for bit the same' if same else 'DIFFERENT'} (sha256 of the returns)")


if __name__ == "__main__":
    main()
