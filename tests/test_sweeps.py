import os
import subprocess
import sys

import numpy as np
import pytest

from jaxheat import HeaterParams
from jaxheat.controllers import BangBang, Optimal
from jaxheat.evaluation.evaluator import evaluate
from jaxheat.evaluation.sweeps import grid, paper_points, parse_range


def test_paper_presets_hold_the_papers_fifteen_points():
    tasks, labels = paper_points()
    assert len(labels) == 15
    t0 = [float(tasks.t0_c[i]) for i, label in enumerate(labels) if label["sweep"] == "t0"]
    d = [int(tasks.deadline_steps[i]) for i, label in enumerate(labels) if label["sweep"] == "deadline"]
    target = [float(tasks.target_c[i]) for i, label in enumerate(labels) if label["sweep"] == "target"]
    assert t0 == [10, 15, 20, 25, 30] and d == [30, 45, 60, 75, 90] and target == [40, 50, 60, 70, 80]
    assert set(tasks.target_c[:5]) == {60.0} and set(tasks.deadline_steps[:5]) == {60}


def test_parse_range_is_inclusive_and_rejects_nonsense():
    np.testing.assert_allclose(parse_range("30:300:10"), np.arange(30, 301, 10))
    np.testing.assert_allclose(parse_range("1,2,5"), [1, 2, 5])
    with pytest.raises(ValueError, match="START:STOP:STEP"):
        parse_range("3:1:1")
    with pytest.raises(ValueError, match="START:STOP:STEP"):
        parse_range("a:b")


def test_grid_over_task_and_params_fields_evaluates_in_one_call():
    tasks, params, coords = grid(t0_c="10:30:10", mass_kg=[40.0, 80.0])
    ev = evaluate(Optimal(), params, tasks)
    assert ev["heat_wh"].shape == (3, 2)
    assert (
        np.all(ev["heat_wh"][0] >= ev["heat_wh"][2]) and ev["heat_wh"][0, 1] > ev["heat_wh"][2, 1]
    )  # colder start: more heat
    assert np.all(ev["heat_wh"][:, 1] > ev["heat_wh"][:, 0])  # a heavier tank needs more heat
    with pytest.raises(ValueError, match="unknown sweep field"):
        grid(masss=[1.0])


def test_table_figures_equal_design_numbers():
    tasks, labels = paper_points()
    bb = evaluate(BangBang(), HeaterParams(), tasks)
    opt = evaluate(Optimal(), HeaterParams(), tasks)
    d = {int(tasks.deadline_steps[i]): i for i, label in enumerate(labels) if label["sweep"] == "deadline"}
    assert bb["heat_wh"][d[30]] == 4370 and bb["heat_wh"][d[90]] == 10450
    assert all(opt["heat_wh"][i] == 3230 for i in d.values())


SHARDED = """
import jax, numpy as np, jaxheat
from jaxheat.controllers import BangBang, Optimal
from jaxheat.evaluation.evaluator import evaluate
assert jax.device_count() == 2, jax.devices()
tasks = jaxheat.TaskDistribution().sample(jax.random.key(0), (37,))
masses = jaxheat.HeaterParams(mass_kg=np.linspace(30, 300, 41).astype(np.float32))  # a tank per episode
for c in (BangBang(), Optimal()):  # bang-bang: trajectories, with the optimum as its regret's reference
    ev = evaluate(c, jaxheat.HeaterParams(), tasks, trajectory=isinstance(c, BangBang), with_optimum=isinstance(c, BangBang))
    sweep = evaluate(c, masses, jaxheat.Task(20.0, 60.0, 60), trajectory=isinstance(c, BangBang), with_optimum=False)
    np.savez(f"{OUT}/{type(c).__name__}.npz", **ev.metrics, **(ev.trajectory or {}),
             **{"sweep_" + k: v for k, v in {**sweep.metrics, **(sweep.trajectory or {})}.items()})
"""


@pytest.mark.slow  # test budget: 13 s of subprocesses; the sweeps on one device are in the fast tier
def test_sharded_evaluation_equals_the_single_device_run_bit_for_bit(tmp_path):
    # Including per-episode params (a 41-tank mass sweep, 41 = a block of 32 and a remainder) and per-step trajectories: each
    # device runs whole blocks of episodes, so no episode takes XLA's scalar remainder path.
    runs = []
    for devices in (1, 2):  # the two runs side by side (each process is mostly compiling)
        out = tmp_path / str(devices)
        out.mkdir()
        env = dict(os.environ, XLA_FLAGS=f"--xla_force_host_platform_device_count={devices}", JAX_PLATFORMS="cpu")
        code = SHARDED.replace("{OUT}", str(out)).replace("== 2", f"== {devices}")
        runs.append(subprocess.Popen([sys.executable, "-c", code], env=env))
    assert [run.wait(timeout=300) for run in runs] == [0, 0]
    for name in ("BangBang", "Optimal"):
        a, b = np.load(tmp_path / "1" / f"{name}.npz"), np.load(tmp_path / "2" / f"{name}.npz")
        for k in a.files:
            np.testing.assert_array_equal(a[k], b[k], err_msg=f"{name} {k}")
