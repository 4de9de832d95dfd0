"""The daily scenario on a stratified tank and on a heat pump: what a controller that knows
the plant saves, and what a one-node model of it loses.

    python bench/stratified_daily.py [--plants daily-stratified daily-heat-pump] [--mcts-days 8]

For each plant (a registered scenario, ``jaxheat.scenarios.daily``), on the 150 held-out real
VDI 4655 days, with comfort counted at the tank's outlet (litres served below 45 degC):

* the 60 degC thermostat (5 K deadband), reading the plant's own sensor;
* the comfort-matched thermostat: the lowest setpoint (a sweep in 0.5 K) whose cold litres
  are at most PPO's;
* PPO, trained on the plant with the daily recipe (train.loop.Trainer, as ``jaxheat train
  --scenario daily-stratified`` trains it);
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
from common import train_timed

from jaxheat import controllers, scenarios
from jaxheat.controllers.mcts import MctsConfig, MctsPlanner
from jaxheat.core.params import HeaterParams
from jaxheat.core.tasks import Task
from jaxheat.evaluation import evaluator
from jaxheat.plants.heatpump import HeatPumpParams
from jaxheat.plants.identify import identify
from jaxheat.scenarios import daily
from jaxheat.world.signals import two_rate_night
from train import PPOConfig

# every run here is a day of the daily scenario on a plant: its episode and observation
evaluate = partial(evaluator.evaluate, episode=daily.EPISODE, observation=daily.OBSERVATION)

SETPOINTS_C = np.arange(45.0, 75.01, 0.5)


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


def comfort_matched(params, tasks, cold_l_target: float) -> tuple[float, dict, bool]:
    """The lowest thermostat setpoint whose cold litres a day are at most ``cold_l_target``;
    ``(setpoint, row, reached)``, the sweep's fewest cold litres when none reaches it."""
    best = None
    for setpoint in SETPOINTS_C:
        row = means(evaluate(controllers.Thermostat(float(setpoint), 5.0), params, tasks, with_optimum=False))
        if row["cold_l"] <= cold_l_target:
            return float(setpoint), row, True
        if best is None or row["cold_l"] < best[1]["cold_l"]:
            best = (float(setpoint), row)
    return best[0], best[1], False


def run_plant(name: str, mcts_days: int, mcts_simulations: int) -> None:
    scenario = scenarios.make(name)
    params = scenario.params()
    tasks = daily.held_out_tasks()
    energy = "elec_kwh" if isinstance(params, HeatPumpParams) else "net_heat_kwh"
    print(f"## {name}: {type(params).__name__}, {params.nodes} nodes, on {len(tasks.t0_c)} real days\n")
    config = PPOConfig(scenario=name)
    ppo, seconds = train_timed(config, params)
    print(f"PPO: {config.env_steps:,} steps in {seconds:.0f} s\n")
    rows = {
        "thermostat 60": means(evaluate(controllers.Thermostat(60.0, 5.0), params, tasks, with_optimum=False)),
        "ppo": means(evaluate(ppo, params, tasks, with_optimum=False)),
    }
    setpoint, rows["thermostat, comfort-matched"], reached = comfort_matched(params, tasks, rows["ppo"]["cold_l"])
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
        f"comfort-matched thermostat: {setpoint:.1f} C (the lowest setpoint with at most PPO's cold litres)\n"
        if reached
        else f"comfort-matched thermostat: NOT reached: no setpoint of {SETPOINTS_C[0]:g}-"
        f"{SETPOINTS_C[-1]:g} C serves as few cold litres as PPO; the row is the sweep's fewest ({setpoint:.1f} C)\n"
    )
    header = f"| controller | net heat kWh/day | heat kWh/day | electricity kWh/day | litres below 45 C | {energy} vs comfort-matched |"
    print(header + "\n|---|---|---|---|---|---|")
    base = rows["thermostat, comfort-matched"][energy]
    for label, r in rows.items():
        print(
            f"| {label} | {r['net_heat_kwh']:.3f} | {r['heat_kwh']:.3f} | {r['elec_kwh']:.3f} | {r['cold_l']:.2f} | "
            f"{100 * (1 - r[energy] / base):+.1f}% |"
        )
    subset = jax.tree.map(lambda x: x[:mcts_days], tasks)
    mcts = MctsPlanner.create(
        MctsConfig(num_simulations=mcts_simulations), rollout_controller=controllers.Thermostat(60.0, 5.0)
    )
    started = time.time()
    small = {
        "mcts (true plant)": means(evaluate(mcts, params, subset, with_optimum=False)),
        "ppo": means(evaluate(ppo, params, subset, with_optimum=False)),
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
            r
            for key, r in small.items()
            if key != "one-node MPC" and r["cold_l"] <= small["one-node MPC"]["cold_l"] + 0.5
        ),
        key=lambda r: r[energy],
        default=None,
    )
    if aware is not None:
        loss = 100 * (small["one-node MPC"][energy] / aware[energy] - 1)
        print(
            f"\nmismatch: the one-node MPC uses {loss:+.1f}% {energy} against the best stratified-aware controller "
            f"at no more cold litres (+0.5 L) on these days"
        )
    goal_saving = 100 * (1 - rows["ppo"][energy] / base)
    met = reached and goal_saving >= 10.0 and rows["ppo"]["cold_l"] <= rows["thermostat 60"]["cold_l"]
    verdict = "met" if met else "NOT met" if reached else "not measured (no comfort-matched thermostat in the sweep)"
    print(
        f"\nPPO target ({energy} >= 10% below the comfort-matched thermostat, no more cold litres than the 60 C "
        f"thermostat): {verdict} ({goal_saving:.1f}% below the {setpoint:.1f} C row, {rows['ppo']['cold_l']:.2f} L "
        f"against the 60 C thermostat's {rows['thermostat 60']['cold_l']:.2f} L)\n"
    )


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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--plants", nargs="+", default=["daily-stratified", "daily-heat-pump"])
    parser.add_argument("--mcts-days", type=int, default=8)
    parser.add_argument("--mcts-simulations", type=int, default=16)
    args = parser.parse_args()
    for name in args.plants:
        run_plant(name, args.mcts_days, args.mcts_simulations)
    heat_pump_tariff(args.mcts_days, args.mcts_simulations)


if __name__ == "__main__":
    main()
