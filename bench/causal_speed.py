"""The causal optimum's speed: 150 home pairs (the weeks scenario's held-out households) over two
weeks, 256 temperatures and 12 draw outcomes, compile included, through the one evaluator.

    python bench/causal_speed.py [--households 150]

Target (issue 37): at most 60 s on 2 cores. A second run of the same shapes (compiled) is
timed beside it, and the first household's day plan on NumPy alone (the home service's loop of
the same backward step, ``controllers.expected_step.values_loop``), on one core.
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np

from jaxheat import controllers
from jaxheat.controllers import causal, expected_step
from jaxheat.controllers.temperature_dp import end_value, temperature_grid
from jaxheat.episode.env import reset
from jaxheat.evaluation.evaluator import evaluate
from jaxheat.scenarios import daily
from jaxheat.world.draw_model import generator_days

TARGET_S = 60.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--households", type=int, default=150)
    args = parser.parse_args()
    params, tasks = daily.scenario_params(), daily.held_out_households(args.households)
    controller = controllers.CausalOptimum(grid_size=256, model=daily.CAUSAL_MODEL)
    assert controller.model.outcomes >= 12
    specs = dict(episode=daily.EPISODE, observation=daily.WEEKS_OBSERVATION)
    times = []
    for _ in range(2):
        start = time.time()
        ev = evaluate(controller, params, tasks, jax.random.key(0), with_optimum=False, **specs)
        np.asarray(ev["net_heat_wh"])
        times.append(time.time() - start)
    print(
        f"causal optimum, {args.households} households x 2 weeks, {controller.grid_size} temperatures, "
        f"{controller.model.outcomes} outcomes: {times[0]:.1f} s with compile, {times[1]:.1f} s compiled "
        f"({'met' if times[0] <= TARGET_S else 'NOT met'}: target <= {TARGET_S:.0f} s with compile)"
    )

    # one day's plan on NumPy: the home service's loop
    task = jax.tree.map(lambda x: None if x is None else x[0], tasks)
    state, _ = reset(jax.random.key(0), params, task, episode=daily.EPISODE)
    grid = temperature_grid(params, state, controller.grid_size, daily.EPISODE)
    model = controller.model
    prior = model.prior_from_days(generator_days())
    steps = controller.horizon_steps
    outcomes, probs = (
        np.asarray(x)
        for x in causal.step_distributions(model, model.init(jnp), 0, steps // 15, 15, prior, spread=False)
    )
    v_end = np.asarray(end_value(params, state, grid.temps, steps, daily.EPISODE))
    temps = np.asarray(grid.temps)
    start = time.time()
    expected_step.values_loop(
        params,
        float(grid.lo),
        float(grid.spacing),
        temps,
        np.full(steps, 0.0064, np.float32),
        outcomes,
        probs,
        np.ones(steps, bool),
        temps < params.max_temp_c,
        v_end,
        0.05,
        pieces=controller.draw_pieces,
    )
    print(f"one plan of {steps} steps ({steps * 2 / 60:.0f} h) on NumPy: {time.time() - start:.1f} s")


if __name__ == "__main__":
    main()
