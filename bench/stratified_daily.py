"""The daily scenario on a stratified tank and on a heat pump: what a controller that knows
the plant saves, and what a one-node model of it loses.

    python bench/stratified_daily.py [--plants daily-stratified daily-heat-pump] [--mcts-days 8] [--num-seeds 5]

For each plant (a registered scenario, ``jaxheat.scenarios.daily``), on the 150 held-out real
VDI 4655 days, with comfort counted at the tank's outlet (litres served below 45 degC):

* the 60 degC thermostat (5 K deadband), reading the plant's own sensor;
* PPO, trained on the plant with the daily recipe (train.loop.Trainer, as ``jaxheat train
  --scenario daily-stratified --num-seeds 5`` trains it): ``--num-seeds`` (5) seeds together,
  each scored on its own, and the target read over them (the mean, its 95% interval and the
  worst seed: jaxheat.evaluation.seeds);
* each seed's comfort-matched thermostat: the lowest setpoint (45-80 degC in 0.5 K,
  jaxheat.evaluation.comfort) whose cold litres are at most that seed's;
* MCTS on the true plant (thermostat rollouts), on the first ``--mcts-days`` days, beside
  PPO and the thermostat on those days (MCTS is too slow for 150 days);
* the one-node MPC: the exact optimum with the day's draws known, planning on the one-node
  tank that ``jaxheat.plants.identify`` fits to the plant's own thermostat log of a day without
  draws (``PlanWith``; the plant's sensor is the one-node model's temperature). Its loss
  against the best stratified-aware controller is the plant-model mismatch.

Then the heat pump on a two-rate tariff: the thermostat's cost against MCTS on the true plant.

No exact optimum solves these plants, so there is no regret: the best controller known on a
subset is named instead. Savings: net heat (delivered less stored) for the resistance tank,
metered electricity for the heat pump.
"""

from __future__ import annotations

import argparse
import time
from functools import partial

import jax
import numpy as np
from common import train_seeds_timed

from jaxheat import controllers, scenarios
from jaxheat.controllers.mcts import MctsConfig, MctsPlanner
from jaxheat.core.params import HeaterParams
from jaxheat.core.tasks import Task
from jaxheat.evaluation import evaluator
from jaxheat.evaluation.comfort import thermostat_frontier
from jaxheat.evaluation.seeds import summarize_seeds
from jaxheat.plants.heatpump import HeatPumpParams
from jaxheat.plants.identify import identify
from jaxheat.scenarios import daily
from jaxheat.world.signals import two_rate_night
from train import PPOConfig

# every run here is a day of the daily scenario on a plant: its episode and observation
evaluate = partial(evaluator.evaluate, episode=daily.EPISODE, observation=daily.OBSERVATION)


def means(ev, days: int | None = None) -> dict:
    """Per-day means (kWh, litres) of an evaluation, over its first ``days`` episodes."""
    pick = slice(None) if days is None else slice(0, days)
    m = {k: np.asarray(v)[pick] for k, v in ev.metrics.items()}
    return dict(
        net_heat_kwh=m["net_heat_wh"].mean() / 1000,
        heat_kwh=m["heat_wh"].mean() / 1000,
        elec_kwh=m["elec_wh"].mean() / 1000,
        cold_l=m["cold_l"].mean(),
    )


def thermostat_log(params, steps: int = 720) -> tuple[np.ndarray, np.ndarray]:
    """The plant's sensor and relay under a thermostat (55-60 degC) for a day without draws, from 15 degC."""
    task = Task(t0_c=15.0, target_c=60.0, deadline_steps=steps)
    ev = evaluate(controllers.Thermostat(60.0, 5.0), params, task, trajectory=True, with_optimum=False)
    return np.asarray(ev.trajectory["temp_c"])[:-1], np.asarray(ev.trajectory["action"], np.float64)


def one_node_model(params) -> HeaterParams:
    """The one-node tank identified from the plant's thermostat log, with the plant's reward and day."""
    temp_c, relay = thermostat_log(params)
    # a noise-free simulated sensor: the fit check would refuse any model error at all, and the
    # model error is what this measures (its residual is printed)
    fit = identify(temp_c, relay, dt_s=float(params.dt_s), ambient_c=float(params.ambient_c), check_fit=False)
    lumped = daily.scenario_params()  # the daily scenario's lumped tank: its reward weights and observation
    return fit.params(lumped.replace(power_on_w=params.power_on_w, eta=params.eta, dt_s=params.dt_s)), fit


def run_plant(name: str, mcts_days: int, mcts_simulations: int, num_seeds: int, steps: dict) -> dict:
    """The plant's section; returns each PPO seed's row on the held-out days (by seed label)."""
    scenario = scenarios.make(name)
    params = scenario.params()
    tasks = daily.held_out_tasks()
    energy = "elec_kwh" if isinstance(params, HeatPumpParams) else "net_heat_kwh"
    print(f"## {name}: {type(params).__name__}, {params.nodes} nodes, on {len(tasks.t0_c)} real days\n")
    config = PPOConfig(scenario=name, num_seeds=num_seeds, **steps)
    policies, seconds = train_seeds_timed(config, params)
    seeds = {f"ppo seed {i}": p for i, p in enumerate(policies)}
    print(f"PPO: {num_seeds} seeds of {config.env_steps:,} steps in {seconds:.0f} s together\n")
    rows = {
        "thermostat 60": means(evaluate(controllers.Thermostat(60.0, 5.0), params, tasks, with_optimum=False)),
        **{label: means(evaluate(p, params, tasks, with_optimum=False)) for label, p in seeds.items()},
    }
    frontier = thermostat_frontier(params, tasks, episode=daily.EPISODE)
    matches = {label: frontier.match(float(rows[label]["cold_l"])) for label in seeds}
    model, fit = one_node_model(params)
    started = time.time()
    rows["one-node MPC"] = means(
        evaluate(controllers.PlanWith(controllers.Optimal(), model), params, tasks, with_optimum=False)
    )
    mpc_s = time.time() - started
    print(
        f"one-node model identified from the plant's thermostat log: {float(model.mass_kg):.1f} kg, "
        f"UA {float(model.h_w_per_m2_k * model.area_m2):.2f} W/K, ambient {float(model.ambient_c):.1f} C, "
        f"residual {fit.residual_std_c:.3f} C; "
        f"the MPC took {mpc_s:.1f} s\n"
    )
    print(
        "each seed's comfort-matched thermostat (the lowest setpoint with at most its cold litres): "
        + ", ".join(f"{label} {m.label}" for label, m in matches.items())
        + "\n"
    )
    header = (
        f"| controller | net heat kWh/day | heat kWh/day | electricity kWh/day | litres below 45 C | "
        f"{energy} saved against its comfort-matched thermostat |"
    )
    print(header + "\n|---|---|---|---|---|---|")
    savings = {}
    for label, r in rows.items():
        cell = ""
        if label in matches:
            base = means(matches[label].evaluation)[energy]
            savings[label] = 100 * (1 - r[energy] / base)
            cell = f"{savings[label]:+.1f}% ({matches[label].setpoint_c:g} C: {base:.3f})"
        print(
            f"| {label} | {r['net_heat_kwh']:.3f} | {r['heat_kwh']:.3f} | {r['elec_kwh']:.3f} | {r['cold_l']:.2f} | "
            f"{cell} |"
        )
    subset = jax.tree.map(lambda x: x[:mcts_days], tasks)
    mcts = MctsPlanner.create(
        MctsConfig(num_simulations=mcts_simulations), rollout_controller=controllers.Thermostat(60.0, 5.0)
    )
    started = time.time()
    small = {
        "mcts (true plant)": means(evaluate(mcts, params, subset, with_optimum=False)),
        **{label: means(evaluate(p, params, subset, with_optimum=False)) for label, p in seeds.items()},
        "one-node MPC": means(
            evaluate(controllers.PlanWith(controllers.Optimal(), model), params, subset, with_optimum=False)
        ),
        "thermostat 60": means(evaluate(controllers.Thermostat(60.0, 5.0), params, subset, with_optimum=False)),
    }
    print(
        f"\nOn the first {mcts_days} days (MCTS, {mcts_simulations} simulations a step, {time.time() - started:.0f} s):\n"
    )
    print("| controller | net heat kWh/day | electricity kWh/day | litres below 45 C |\n|---|---|---|---|")
    for label, r in small.items():
        print(f"| {label} | {r['net_heat_kwh']:.3f} | {r['elec_kwh']:.3f} | {r['cold_l']:.2f} |")
    aware = min(
        (
            (key, r)
            for key, r in small.items()
            if key != "one-node MPC" and r["cold_l"] <= small["one-node MPC"]["cold_l"] + 0.5
        ),
        key=lambda item: item[1][energy],
        default=None,
    )
    if aware is not None:
        loss = 100 * (small["one-node MPC"][energy] / aware[1][energy] - 1)
        print(
            f"\nmismatch: the one-node MPC uses {loss:+.1f}% {energy} against the best stratified-aware controller "
            f"({aware[0]}) at no more cold litres (+0.5 L) on these days"
        )
    reached = all(m.matched for m in matches.values())
    saving = summarize_seeds(list(savings.values()))
    cold = max(rows[label]["cold_l"] for label in seeds)
    met = reached and saving.mean >= 10.0 and cold <= rows["thermostat 60"]["cold_l"]
    verdict = "met" if met else "NOT met" if reached else "not measured (a seed has no comfort-matched thermostat)"
    print(
        f"\nPPO target ({energy} >= 10% below each seed's comfort-matched thermostat, the mean over seeds; no seed "
        f"serving more cold litres than the 60 C thermostat): {verdict} ({saving.text()}; {cold:.2f} L at worst "
        f"against the 60 C thermostat's {rows['thermostat 60']['cold_l']:.2f} L)\n"
    )
    return {label: rows[label] for label in seeds}


def heat_pump_tariff(days: int, simulations: int) -> None:
    """The heat pump on a two-rate tariff (0.22 a kWh 23:00-06:00, 0.34 otherwise): the
    thermostat's cost against MCTS on the true plant, which sees the prices in its rewards.
    The reward is the daily scenario's with its energy term priced: ``w_energy = 0`` and
    ``w_cost`` = 0.24 per currency unit, what a kWh at 0.28 weighs in the alpha term."""
    params = scenarios.make("daily-heat-pump").params().replace(w_energy=0.0, w_cost=0.24)
    price = two_rate_night(daily.DAY_STEPS, float(params.dt_s), start_hour=0)
    tasks = jax.tree.map(lambda x: x[:days], daily.held_out_tasks())
    tasks = tasks.replace(price=np.broadcast_to(price, (days, daily.DAY_STEPS)).astype(np.float32))
    named = {
        "thermostat 60": controllers.Thermostat(60.0, 5.0),
        "thermostat 55": controllers.Thermostat(55.0, 5.0),
        "mcts (true plant)": MctsPlanner.create(
            MctsConfig(num_simulations=simulations), rollout_controller=controllers.Thermostat(60.0, 5.0)
        ),
    }
    print(f"## daily-heat-pump on a two-rate tariff: {days} real days\n")
    print("| controller | cost a day | electricity kWh/day | litres below 45 C |\n|---|---|---|---|")
    costs = {}
    for label, controller in named.items():
        ev = evaluate(controller, params, tasks, with_optimum=False)
        costs[label] = float(np.mean(ev["cost"]))
        print(
            f"| {label} | {costs[label]:.3f} | {float(np.mean(ev['elec_wh'])) / 1000:.3f} | "
            f"{float(np.mean(ev['cold_l'])):.2f} |"
        )
    best = min(costs, key=costs.get)
    print(
        f"\nthe cheapest ({best}) costs {100 * (1 - costs[best] / costs['thermostat 60']):.1f}% less than the 60 C "
        f"thermostat\n"
    )


def three_actions(three: dict, two: dict) -> None:
    """The three-action heat pump's target: its mean seed meters less than the two-action
    PPO's mean seed, and no three-action seed serves more cold litres than the two-action's worst."""
    elec = {n: summarize_seeds([r["elec_kwh"] for r in rows.values()], False) for n, rows in (("3", three), ("2", two))}
    cold3, cold2 = (max(r["cold_l"] for r in rows.values()) for rows in (three, two))
    met = elec["3"].mean < elec["2"].mean and cold3 <= cold2
    print(
        "## The heat pump's three actions against its two (the same recipe, the 150 held-out days)\n\n"
        f"- three actions (daily-heat-pump-modes): {elec['3'].text(' kWh', 3)} a day, at most {cold3:.2f} L cold\n"
        f"- two actions (daily-heat-pump): {elec['2'].text(' kWh', 3)} a day, at most {cold2:.2f} L cold\n\n"
        f"target (the mean seed meters less, at no more cold litres): {'met' if met else 'NOT met'} "
        f"({elec['3'].mean - elec['2'].mean:+.3f} kWh a day)\n"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--plants", nargs="+", default=["daily-stratified", "daily-heat-pump", "daily-heat-pump-modes"])
    parser.add_argument("--mcts-days", type=int, default=8)
    parser.add_argument("--mcts-simulations", type=int, default=16)
    parser.add_argument("--num-seeds", type=int, default=5, help="PPO seeds trained together per plant")
    parser.add_argument("--total-timesteps", type=int, default=None, help="each PPO's steps (a smoke test)")
    args = parser.parse_args()
    steps = {} if args.total_timesteps is None else dict(total_timesteps=args.total_timesteps)
    seeds = {
        name: run_plant(name, args.mcts_days, args.mcts_simulations, args.num_seeds, steps) for name in args.plants
    }
    if {"daily-heat-pump", "daily-heat-pump-modes"} <= set(seeds):
        three_actions(seeds["daily-heat-pump-modes"], seeds["daily-heat-pump"])
    heat_pump_tariff(args.mcts_days, args.mcts_simulations)


if __name__ == "__main__":
    main()
