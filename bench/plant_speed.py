"""Heater-years per second: the 12-node tank under a thermostat at 60 s steps, with draws,
against OCHRE's one process on the same machine, in one run.

    python bench/plant_speed.py [--heaters 4096] [--days 7] [--ochre-python .venv-ochre/bin/python]

A year runs as days back to back with the state carried: each heater draws its own day from
the VDI 4655 bank every day (a day index per heater, not a year of draws per heater). The
one-node tank (the lumped tank's path) runs the same work beside it. OCHRE runs one heater
for ``--ochre-days`` days of the same draws in its own venv (``make ochre``); its time per
heater-year is scaled from those days. Prints tank-steps per second of both of ours, their
heater-years per second, OCHRE's, and the ratio (target: at least 2,000x OCHRE's one process).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import jaxheat
from jaxheat.core.tasks import Task
from jaxheat.episode.env import init_state
from jaxheat.episode.wrappers import tally, tally_step
from jaxheat.evaluation import versus_ochre as vs
from jaxheat.world.draws import load_vdi_4655

ROOT = Path(__file__).resolve().parents[1]
STEPS_PER_DAY = 1440
STEPS_PER_YEAR = 365 * STEPS_PER_DAY


def day_bank() -> np.ndarray:
    """The 150 VDI days at 60 s: each 2-minute volume split over its two minutes, [150, 1440]."""
    draws, _ = load_vdi_4655()
    return np.repeat(draws / 2.0, 2, axis=-1).astype(np.float32)


def throughput(nodes: int, heaters: int, days: int, bank: jax.Array) -> float:
    """Tank-steps per second of ``heaters`` tanks for ``days`` days back to back."""
    params, thermostat = vs.our_setup("resistance", nodes, None)  # OCHRE's tank and thermostat

    def policy(state, key):  # the README's pattern: jaxheat.rollout with totals, a controller's act
        return thermostat.act(params, state.env_state, key)

    @jax.jit
    def run_day(plant, last_action, day_index):
        task = Task(
            t0_c=jnp.full(heaters, vs.SETPOINT_C),
            target_c=vs.SETPOINT_C,
            deadline_steps=STEPS_PER_DAY,
            draw_l=bank[day_index],
        )
        state = init_state(task, params).replace(plant=plant, last_action=last_action)
        final, _ = jaxheat.rollout(
            params, tally(state), policy, STEPS_PER_DAY, step_fn=tally_step(episode=jaxheat.CONTINUING)
        )
        return final.env_state.plant, final.env_state.last_action

    start_state = init_state(
        Task(
            t0_c=jnp.full(heaters, vs.SETPOINT_C - 0.5),
            target_c=vs.SETPOINT_C,
            deadline_steps=STEPS_PER_DAY,
            draw_l=bank[jnp.zeros(heaters, jnp.int32)],
        ),
        params,
    )
    rng = np.random.default_rng(0)
    indices = [jnp.asarray(rng.integers(0, bank.shape[0], heaters), jnp.int32) for _ in range(days + 1)]
    plant, last = run_day(start_state.plant, start_state.last_action, indices[0])  # compile
    jax.block_until_ready(plant)
    began = time.perf_counter()
    for day in range(days):
        plant, last = run_day(plant, last, indices[day + 1])
    jax.block_until_ready(plant)
    elapsed = time.perf_counter() - began
    assert np.all(np.isfinite(np.asarray(plant.node_c)))
    return heaters * days * STEPS_PER_DAY / elapsed


def ochre_seconds_per_year(python: Path, days: int, bank: np.ndarray) -> float:
    """OCHRE's wall time for one heater-year (12 nodes, the same set-up), from ``days`` days in one run."""
    case = vs.Case("speed", np.concatenate([bank[i % bank.shape[0]] for i in range(days)]).astype(np.float64))
    with tempfile.TemporaryDirectory() as tmp:
        spec, out = Path(tmp) / "spec.json", Path(tmp) / "out.npz"
        spec.write_text(json.dumps(vs.ochre_spec(case, "resistance", 12)))
        code = (
            "import sys, time; sys.argv = ['ochre_side', sys.argv[1], sys.argv[2]]; "
            f"sys.path.insert(0, {str(ROOT / 'bench')!r}); import ochre_side; t = time.perf_counter(); "
            "ochre_side.main(sys.argv[1], sys.argv[2]); print(time.perf_counter() - t)"
        )
        done = subprocess.run([str(python), "-c", code, str(spec), str(out)], capture_output=True, text=True)
        if done.returncode != 0:
            raise SystemExit(f"OCHRE failed:\n{done.stderr[-2000:]}")
        seconds = float(done.stdout.strip().splitlines()[-1])
    return seconds * 365.0 / days


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--heaters", type=int, default=4096)
    parser.add_argument("--days", type=int, default=7)
    parser.add_argument("--ochre-days", type=int, default=7)
    parser.add_argument("--ochre-python", type=Path, default=ROOT / ".venv-ochre" / "bin" / "python")
    args = parser.parse_args(argv)
    for name in ("heaters", "days", "ochre_days"):
        if getattr(args, name) < 1:
            raise SystemExit(f"--{name.replace('_', '-')} must be >= 1")
    bank_np = day_bank()
    bank = jnp.asarray(bank_np)
    print(f"{jax.devices()[0].platform}, {args.heaters} heaters x {args.days} days at 60 s, VDI draws, thermostat")
    rates = {nodes: throughput(nodes, args.heaters, args.days, bank) for nodes in (12, 1)}
    for nodes, rate in rates.items():
        print(f"  {nodes:2d}-node tank: {rate / 1e6:8.2f} M tank-steps/s = {rate / STEPS_PER_YEAR:8.1f} heater-years/s")
    print(f"  12-node / 1-node: {rates[12] / rates[1]:.3f}")
    if not args.ochre_python.exists():
        print(f"OCHRE: {args.ochre_python} not found (make ochre); no ratio")
        return 0
    ochre_year_s = ochre_seconds_per_year(args.ochre_python, args.ochre_days, bank_np)
    ratio = rates[12] / STEPS_PER_YEAR * ochre_year_s
    print(f"  OCHRE, one process: {ochre_year_s:.1f} s per heater-year ({args.ochre_days} days timed)")
    print(
        f"12-node tank vs OCHRE's one process: {ratio:,.0f}x (target 2,000x): {'met' if ratio >= 2000 else 'NOT met'}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
