"""``jaxheat reproduce --scenario daily-stratified`` (and ``daily-heat-pump``, ``tariff-stratified``,
``tariff-heat-pump``): the daily or tariff scenario on a plant that no optimum solves.

Every controller runs through the one evaluator on the scenario's held-out tasks (the 150
real VDI 4655 days, or the 73 held-out 2018 nights), reading the plant's own sensor:

* the baseline that homes run (daily: the 60 degC thermostat with a 5 K deadband; tariff:
  bang-bang on the sensor to the target);
* PPO, trained on the plant with the scenario's recipe, 5 seeds together (each seed a row; the
  README gives the mean over seeds, its 95% interval and the worst seed, ``ppo_seeds.csv`` each);
* the one-node MPC: the one-node tank that :func:`jaxheat.plants.identify.identify` fits to the
  plant's own thermostat log of a day without draws, planned by the exact optimum (daily,
  the day's draws known) or by cheapest-steps (tariff) through ``PlanWith``;
* MCTS on the true plant (the baseline as its rollout), on the first ``--mcts-days`` days or
  ``--mcts-nights`` nights, beside the others on those tasks.

There is no regret (no optimum solves these plants): the table gives each controller's net
heat, metered electricity, cost and cold litres (at the outlet), its change against the
baseline, and the one-node MPC's mismatch loss against the best controller that knows the
plant (PPO or MCTS) on the MCTS subset. It writes ``table.md``/``table.csv``, ``ppo_seeds.csv``,
``summary.json`` and a README.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path
from typing import Callable

import jax
import numpy as np

from jaxheat import controllers, scenarios
from jaxheat.apps.reproduce import seed_policies
from jaxheat.apps.reproduce.report import stage
from jaxheat.controllers.mcts import MctsConfig, MctsPlanner
from jaxheat.core.io import atomic_write_text, write_table
from jaxheat.core.tasks import Task
from jaxheat.episode.specs import CONTINUING
from jaxheat.evaluation.evaluator import evaluate
from jaxheat.evaluation.seeds import summarize_seeds
from jaxheat.plants.base import one_node_params
from jaxheat.plants.identify import identify

COLUMNS = (
    "tasks",
    "controller",
    "count",
    "heat_kwh",
    "net_heat_kwh",
    "elec_kwh",
    "cost",
    "cold_l",
    "on_target",
    "net_heat_vs_baseline_pct",
    "elec_vs_baseline_pct",
    "cost_vs_baseline_pct",
    "episode_return",
    "regret_vs_causal_pct",
)
CAUSAL = "causal optimum (one-node)"  # the row every controller's regret is measured against
CHANCE = "chance mcts (true plant)"
CHANCE_SIMULATIONS = 16  # bench/chance_mcts.py's budget


@dataclasses.dataclass(frozen=True)
class Report:
    """What one kind of plant report runs: its baseline, the planner of its one-node MPC, the
    flag that says on how many tasks MCTS runs, and how the mismatch is measured: in
    ``metrics``, against controllers that serve as well (``serves_as_well(row, mpc_row)``)."""

    baseline: controllers.ControllerBase
    baseline_text: str
    planner: controllers.ControllerBase
    mcts_flag: str  # "mcts_days" or "mcts_nights"
    metrics: tuple[str, ...]
    serves_as_well: Callable[[dict, dict], bool]
    fairness_text: str
    shown: tuple[str, ...]  # what the README says of each controller (the table has every column)
    causal: bool = False  # continuing days with draws: the causal optimum and the chance MCTS run there


DAILY = Report(
    controllers.Thermostat(60.0, 5.0),
    "the 60 °C thermostat, 5 K deadband",
    controllers.Optimal(),
    "mcts_days",
    ("net_heat_kwh", "elec_kwh"),
    lambda row, mpc: row["cold_l"] <= mpc["cold_l"] + 0.5,
    "at no more cold litres than the MPC's + 0.5 L",
    ("net_heat_kwh", "elec_kwh", "cold_l"),
    causal=True,
)
TARIFF = Report(
    controllers.BangBang(),
    "on until the target",
    controllers.CheapestSteps(),
    "mcts_nights",
    ("cost",),
    lambda row, mpc: row["on_target"] >= mpc["on_target"],
    "on target on at least as many nights",
    ("cost", "elec_kwh", "on_target"),
)


# Each metric's words in the README: its name, its format and its change column against the baseline.
WORDS = {
    "net_heat_kwh": ("net heat", "{:.3f} kWh", "net_heat_vs_baseline_pct"),
    "elec_kwh": ("electricity", "{:.3f} kWh", "elec_vs_baseline_pct"),
    "cost": ("cost", "{:.4f}", "cost_vs_baseline_pct"),
    "cold_l": ("below t_min_c", "{:.2f} L", None),
    "on_target": ("on target", "{:.3f}", None),
}


def thermostat_log(params, steps: int = 720, episode=CONTINUING) -> tuple[np.ndarray, np.ndarray]:
    """The plant's sensor and relay under a thermostat (55-60 degC) for a day without draws, from 15 degC."""
    task = Task(t0_c=15.0, target_c=60.0, deadline_steps=steps)
    ev = evaluate(controllers.Thermostat(60.0, 5.0), params, task, trajectory=True, with_optimum=False, episode=episode)
    return np.asarray(ev.trajectory["temp_c"])[:-1], np.asarray(ev.trajectory["action"], np.float64)


def one_node_model(params, episode=CONTINUING):
    """``(model, fit)``: the one-node tank identified from the plant's thermostat log, with the
    plant's element, reward and observation. The simulated sensor has no noise, so the fit
    check (which refuses model error) is off: the model error is what the MPC measures."""
    temp_c, relay = thermostat_log(params, episode=episode)
    fit = identify(temp_c, relay, dt_s=float(params.dt_s), ambient_c=float(params.ambient_c), check_fit=False)
    return fit.params(one_node_params(params)), fit


def means(ev, n: int | None = None) -> dict:
    """Per-task means (kWh, currency, litres) of an evaluation's first ``n`` tasks."""
    m = {k: np.asarray(v)[slice(None) if n is None else slice(0, n)] for k, v in ev.metrics.items()}
    return dict(
        count=int(m["heat_wh"].size),
        heat_kwh=round(float(m["heat_wh"].mean()) / 1000, 3),
        net_heat_kwh=round(float(m["net_heat_wh"].mean()) / 1000, 3),
        elec_kwh=round(float(m["elec_wh"].mean()) / 1000, 3),
        cost=round(float(m["cost"].mean()), 4),
        cold_l=round(float(m["cold_l"].mean()), 2),
        on_target=round(float(m["on_target"].mean()), 3),
        episode_return=round(float(m["episode_return"].mean()), 4),
    )


def rows_of(results: dict, tasks: str) -> list[dict]:
    """One row per controller, with its change in % against the baseline's on the same tasks,
    and its regret against the causal optimum's mean return, as a share of its size (where
    the causal optimum ran: ``(R_causal - R) / |R_causal|``)."""
    base = results["baseline"]
    reference = results[CAUSAL]["episode_return"] if CAUSAL in results else None
    rows = []
    for name, row in results.items():

        def change(metric):
            return round(100.0 * (row[metric] / base[metric] - 1.0), 2) if base[metric] else ""

        regret = round(100.0 * (reference - row["episode_return"]) / abs(reference), 2) if reference else ""

        rows.append(
            dict(
                tasks=tasks,
                controller=name,
                **row,
                net_heat_vs_baseline_pct=change("net_heat_kwh"),
                elec_vs_baseline_pct=change("elec_kwh"),
                cost_vs_baseline_pct=change("cost"),
                regret_vs_causal_pct=regret,
            )
        )
    return rows


def run_plant(args, ppo, ppo_note: str, built: dict, report: Report) -> int:
    """The report's stages after PPO (into ``args.out``)."""
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    start = time.time()
    scenario = scenarios.make(args.scenario)
    params = scenario.params()
    tasks = scenario.held_out_tasks(None)
    n_mcts = int(getattr(args, report.mcts_flag))
    n_stages = 5

    t = stage(2, n_stages, "the one-node model, identified from the plant's own thermostat log")
    specs = dict(episode=scenario.episode, observation=scenario.observation)
    model, fit = one_node_model(params, scenario.episode)
    mpc = controllers.PlanWith(report.planner, model)
    print(
        f"      {float(model.mass_kg):.1f} kg, UA {float(model.h_w_per_m2_k * model.area_m2):.2f} W/K, "
        f"residual {fit.residual_std_c:.3f} C ({time.time() - t:.1f} s)"
    )

    seeds = seed_policies(args, built, ppo, params)
    named = {"baseline": report.baseline, **seeds, "one-node MPC": mpc}
    if report.causal:  # the past draws alone, planned on the same one-node tank (history: a day from the prior)
        named[CAUSAL] = controllers.PlanWith(controllers.CausalOptimum(), model)
    count = int(np.size(tasks.t0_c))
    t = stage(3, n_stages, f"{count} held-out tasks: {', '.join(named)}")
    runs = {
        name: evaluate(c, params, tasks, jax.random.key(args.seed), with_optimum=False, **specs)
        for name, c in named.items()
    }
    rows = rows_of({name: means(ev) for name, ev in runs.items()}, f"held-out ({count})")
    print(f"      done ({time.time() - t:.1f} s)")

    t = stage(
        4,
        n_stages,
        f"MCTS on the true plant ({args.mcts_simulations} simulations, the baseline's "
        f"rollouts) on the first {n_mcts} tasks",
    )
    mcts = MctsPlanner.create(MctsConfig(num_simulations=args.mcts_simulations), rollout_controller=report.baseline)
    subset = jax.tree.map(lambda x: x[:n_mcts], tasks)
    small = {name: means(ev, n_mcts) for name, ev in runs.items()}
    small["mcts (true plant)"] = means(
        evaluate(mcts, params, subset, jax.random.key(args.seed), with_optimum=False, **specs)
    )
    if report.causal:  # mctx's Stochastic MuZero on the plant, the draws as chance from the past alone
        chance = controllers.ChanceMcts(num_simulations=CHANCE_SIMULATIONS, leaf_params=model)
        small[CHANCE] = means(evaluate(chance, params, subset, jax.random.key(args.seed), with_optimum=False, **specs))
    rows += rows_of(small, f"first {n_mcts}")
    print(f"      done ({time.time() - t:.1f} s)")

    stage(5, n_stages, f"table -> {out / 'table.md'}, {out / 'table.csv'}, {out / 'ppo_seeds.csv'}; README")
    write_table(out / "table.csv", rows, COLUMNS)
    write_table(out / "table.md", rows, COLUMNS)
    summary = mismatch(small, report, list(seeds))
    held_rows = [r for r in rows if r["tasks"].startswith("held-out") and r["controller"] in seeds]
    write_table(out / "ppo_seeds.csv", held_rows, COLUMNS)
    over_seeds = seed_summaries(held_rows, report)
    write_readme(out, rows, summary, report, scenario, ppo_note, model, fit, time.time() - start, over_seeds)
    atomic_write_text(
        out / "summary.json",
        json.dumps(
            {"rows": rows, "mismatch": summary, "ppo_seeds": {k: v.to_dict() for k, v in over_seeds.items()}}, indent=1
        ),
    )
    print(f"wrote {out}/ in {time.time() - start:.1f} s")
    return 0


def seed_summaries(seed_rows: list[dict], report: Report) -> dict:
    """PPO's change against the baseline over its seeds (lower is better), per metric of the report."""
    return {
        m: summarize_seeds([r[WORDS[m][2]] for r in seed_rows], higher_is_better=False)
        for m in report.metrics
        if all(r[WORDS[m][2]] != "" for r in seed_rows)
    }


def mismatch(small: dict, report: Report, seeds: list[str] = ("ppo",)) -> dict:
    """The one-node MPC against the best controller that knows the plant (a PPO seed or MCTS)
    on the MCTS subset, in the report's ``metrics``, among those that serve as well as the MPC."""
    mpc = small["one-node MPC"]
    fair = {name: small[name] for name in (*seeds, "mcts (true plant)") if report.serves_as_well(small[name], mpc)}
    if not fair:
        return {"against": None, "note": f"no controller that knows the plant is {report.fairness_text}"}
    best = min(fair, key=lambda n: fair[n][report.metrics[0]])
    return {
        "against": best,
        **{f"{m}_loss_pct": round(100.0 * (mpc[m] / fair[best][m] - 1.0), 2) for m in report.metrics if fair[best][m]},
    }


def write_readme(out: Path, rows, summary, report: Report, scenario, ppo_note, model, fit, wall_s, over_seeds) -> None:
    held = {r["controller"]: r for r in rows if r["tasks"].startswith("held-out")}
    lines = [
        f"# {scenario.name}: {scenario.summary}",
        "",
        f"Made by `jaxheat reproduce --scenario {scenario.name}` in {wall_s:.0f} s (after PPO: {ppo_note}).",
        "",
        "No exact optimum solves this plant, so there is no regret. Every controller reads the plant's own "
        f"sensor. The baseline is {type(report.baseline).__name__} ({report.baseline_text}). "
        f"The one-node MPC plans with {type(report.planner).__name__} on the one-node tank identified from "
        f"the plant's own thermostat log ({float(model.mass_kg):.1f} kg, UA "
        f"{float(model.h_w_per_m2_k * model.area_m2):.2f} W/K, fit residual {fit.residual_std_c:.3f} °C).",
        "",
        "## On the held-out tasks",
        "",
    ]
    if report.causal:
        lines[-2:-2] = [
            f"The {CAUSAL} plans on the past draws alone (controllers.CausalOptimum through PlanWith on the "
            "identified tank; a task is one day, so its draw model is the prior), and "
            f"`regret_vs_causal_pct` is each controller's mean return below its, as a share of its size; "
            f"the {CHANCE} (controllers.ChanceMcts, {CHANCE_SIMULATIONS} simulations) searches the plant with "
            "the same draw model's outcomes as chance, on the MCTS subset. PPO and the MPC read the draws ahead.",
            "",
        ]
    for name, r in held.items():
        said = ", ".join(f"{WORDS[m][0]} {WORDS[m][1].format(r[m])}" for m in report.shown)
        changes = ", ".join(
            f"{WORDS[m][0]} {r[WORDS[m][2]]:+.1f}%" for m in report.shown if WORDS[m][2] and r[WORDS[m][2]] != ""
        )
        lines.append(
            f"- {name}: {said}" + ("" if name == "baseline" or not changes else f" ({changes} against the baseline)")
        )
    n_seeds = next(iter(over_seeds.values())).n if over_seeds else 1
    if n_seeds > 1:
        lines += ["", f"PPO over its {n_seeds} seeds (per seed: `ppo_seeds.csv`), against the baseline:"] + [
            f"- {WORDS[m][0]}: {s.text()}" for m, s in over_seeds.items()
        ]
    lines += ["", "## Plant-model mismatch", ""]
    if summary.get("against") is None:
        lines.append(f"- {summary['note']}, so the mismatch is not measured.")
    else:
        losses = ", ".join(
            f"{WORDS[key.removesuffix('_loss_pct')][0]} {value:+.1f}%"
            for key, value in summary.items()
            if key.endswith("_loss_pct")
        )
        lines.append(
            f"- On the MCTS subset, against {summary['against']} ({report.fairness_text}), the one-node "
            f"MPC uses: {losses}."
        )
    lines += ["", "Files: `table.md`, `table.csv`, `ppo_seeds.csv`, `summary.json`.", ""]
    atomic_write_text(out / "README.md", "\n".join(lines))


def run_daily_plant(args, ppo, ppo_note: str, built: dict) -> int:
    return run_plant(args, ppo, ppo_note, built, DAILY)


def run_tariff_plant(args, ppo, ppo_note: str, built: dict) -> int:
    return run_plant(args, ppo, ppo_note, built, TARIFF)
