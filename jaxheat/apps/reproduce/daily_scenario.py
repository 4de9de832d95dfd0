"""``jaxheat reproduce --scenario daily``: a day in a real home, against the thermostat and the optimum.

The scenario is :mod:`jaxheat.scenarios.daily` (the home tank run from midnight, with hot-water
draws it does not choose). Every controller runs through the one evaluator on the 150
real VDI 4655 days (held out: PPO trains on the stochastic generator), on generated
days (150), and on one real winter week. It writes ``table.md``/``table.csv`` (energy, the
energy net of the heat left in the tank, peak, unmet demand, comfort, legionella, regret
and the savings against the thermostat), the week figure and a README.
"""

from __future__ import annotations

import json
import time
from functools import partial
from pathlib import Path

import jax
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from jaxheat import controllers  # noqa: E402
from jaxheat.apps.reproduce import seed_policies  # noqa: E402
from jaxheat.apps.reproduce.report import stage  # noqa: E402
from jaxheat.apps.reproduce.tariff_scenario import first_episodes  # noqa: E402
from jaxheat.apps.reproduce.tariff_scenario import score as score_any  # noqa: E402
from jaxheat.controllers.mcts import MctsConfig, MctsPlanner  # noqa: E402
from jaxheat.core.io import atomic_write_text, write_table  # noqa: E402
from jaxheat.evaluation.comfort import thermostat_frontier  # noqa: E402
from jaxheat.evaluation.evaluator import evaluate as evaluate_any  # noqa: E402
from jaxheat.evaluation.seeds import summarize_seeds  # noqa: E402
from jaxheat.scenarios import daily  # noqa: E402

# Every run of this report is a day of the daily scenario: its episode and observation.
SPECS = dict(episode=daily.EPISODE, observation=daily.OBSERVATION)
evaluate = partial(evaluate_any, **SPECS)
score = partial(score_any, **SPECS)

MATCHED = "thermostat-matched"  # the comfort-matched thermostat's row (jaxheat.evaluation.comfort)
STYLE = {
    "thermostat": "tab:red",
    "thermostat-50": "tab:orange",
    "just-in-time": "tab:green",
    "ppo": "tab:blue",
    "mcts-mctx": "tab:purple",
    "optimum": "black",
}
COLUMNS = (
    "days",
    "controller",
    "tasks",
    "heat_kwh",
    "net_heat_kwh",
    "elec_kwh",
    "peak_w",
    "drawn_l",
    "cold_l",
    "deficit_cl",
    "served_hot_pct",
    "legionella_ok",
    "regret_pct",
    "net_saving_vs_thermostat_pct",
    "heat_saving_vs_thermostat_pct",
)
TARGET_SAVING_PCT = 10.0
GENERATED_DAYS = 150  # as many as the real days: the same shapes, so nothing compiles again
WEEK_CONTROLLERS = ("thermostat", "ppo", "optimum")  # the week's rows and figure


def baselines() -> dict:
    """What homes run: a thermostat at 60 degC with a 5 K deadband, and one set down to 50 degC."""
    return {"thermostat": controllers.Thermostat(60.0, 5.0), "thermostat-50": controllers.Thermostat(50.0, 5.0)}


def rows_of(results: dict, days: str) -> list[dict]:
    """One row per controller: per-day means (per-episode for the week), regret as a share of
    the optimum's mean |return|, savings in % of the thermostat's on the same tasks."""
    base = results.get("thermostat")
    rows = []
    for name, ev in results.items():
        n = np.size(ev["heat_wh"])

        def saving(metric):
            if base is None:
                return ""
            reference = float(np.asarray(base[metric]).ravel()[:n].mean())
            return round(100.0 * (1.0 - float(np.mean(ev[metric])) / reference), 2) if reference else ""

        drawn = float(np.mean(ev["draw_l"]))
        rows.append(
            dict(
                days=days,
                controller=name,
                tasks=int(n),
                heat_kwh=round(float(np.mean(ev["heat_wh"])) / 1000, 3),
                net_heat_kwh=round(float(np.mean(ev["net_heat_wh"])) / 1000, 3),
                elec_kwh=round(float(np.mean(ev["elec_wh"])) / 1000, 3),
                peak_w=round(float(np.max(ev["peak_w"])), 1),
                drawn_l=round(drawn, 1),
                cold_l=round(float(np.mean(ev["cold_l"])), 2),
                deficit_cl=round(float(np.mean(ev["deficit_cl"])), 2),
                served_hot_pct=round(100.0 * (1.0 - float(np.mean(ev["cold_l"])) / drawn), 2) if drawn else 100.0,
                legionella_ok=round(float(np.mean(ev["legionella_ok"])), 3),
                regret_pct=round(100.0 * float(np.mean(ev["regret"])) / abs(float(np.mean(ev["optimal_return"]))), 2)
                if "regret" in ev.metrics
                else 0.0,
                net_saving_vs_thermostat_pct=saving("net_heat_wh"),
                heat_saving_vs_thermostat_pct=saving("heat_wh"),
            )
        )
    return rows


def week_runs(named: dict, params, task, seed: int) -> dict:
    """Every controller on one week, with trajectories, against the optimum's run of it."""
    optimum = evaluate(controllers.Optimal(), params, task, trajectory=True, with_optimum=False)
    return {
        name: optimum
        if isinstance(c, controllers.Optimal)
        else evaluate(c, params, task, jax.random.key(seed), trajectory=True, optimum=optimum)
        for name, c in named.items()
    }


def week_figure(path: Path, runs: dict, params, task) -> None:
    """The week of ``task``: draws, then per controller (``runs``: their evaluations with
    trajectories) the temperature with the 45 and 60 degC lines, and the relay."""
    hours = np.arange(task.draw_l.shape[-1]) * float(params.dt_s) / 3600.0
    fig, axes = plt.subplots(1 + len(runs), 1, figsize=(12, 2.0 + 1.9 * len(runs)), sharex=True)
    axes[0].bar(hours, task.draw_l[0], width=float(params.dt_s) / 3600.0, color="tab:cyan")
    axes[0].set_ylabel("draw (L/step)")
    axes[0].set_title("A real winter week (VDI 4655, single-family house, region 4): draws, tank temperature, relay")
    for ax, (name, ev) in zip(axes[1:], runs.items()):
        temp = ev.trajectory["temp_c"][0]
        ax.plot(np.append(hours, hours[-1] + hours[1]), temp, color=STYLE.get(name, "tab:gray"), lw=1.0)
        ax.axhline(float(params.t_min_c), color="tab:blue", ls="--", lw=0.8)
        ax.axhline(float(params.legionella_c), color="tab:red", ls=":", lw=0.8)
        relay = ax.twinx()
        relay.fill_between(hours, 0, ev.trajectory["action"][0], step="post", color="tab:gray", alpha=0.25, lw=0)
        relay.set_ylim(0, 4)
        relay.set_yticks([])
        ax.set_ylabel("°C")
        ax.set_title(
            f"{name}: {float(ev['heat_wh'][0]) / 1000:.1f} kWh, {float(ev['cold_l'][0]):.0f} L below "
            f"{float(params.t_min_c):.0f} °C",
            fontsize=9,
            loc="left",
        )
    for day in range(1, 7):
        for ax in axes:
            ax.axvline(24 * day, color="k", lw=0.4, alpha=0.3)
    axes[-1].set_xlabel("hours from Monday 00:00")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def run_daily(args, ppo, ppo_note: str, built: dict | None = None) -> int:
    """The scenario's stages after PPO: score, tables, figure, README (into ``args.out``).
    Every PPO seed of the run is scored; the week and its figure show the first."""
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    start = time.time()
    params = daily.scenario_params()
    n_stages = 5
    seeds = seed_policies(args, built, ppo, params)
    named = {**baselines(), "just-in-time": controllers.JustInTime(), **seeds, "optimum": controllers.Optimal()}

    real = daily.held_out_tasks()
    t = stage(
        2,
        n_stages,
        f"{len(real.t0_c)} real VDI 4655 days (held out): every controller ({len(seeds)} PPO seed"
        f"{'s' if len(seeds) > 1 else ''}); MCTS on {args.mcts_days} of them",
    )
    held = score(named, params, real, args.seed)
    mcts = MctsPlanner.create(
        MctsConfig(num_simulations=args.mcts_simulations), rollout_controller=controllers.JustInTime()
    )
    mcts_tasks = jax.tree.map(lambda x: x[: args.mcts_days], real)
    held["mcts-mctx"] = score(
        {"mcts-mctx": mcts}, params, mcts_tasks, args.seed, optimum=first_episodes(held["optimum"], args.mcts_days)
    )["mcts-mctx"]
    frontier = thermostat_frontier(params, real, key=jax.random.key(args.seed), episode=daily.EPISODE)
    matches = {name: frontier.match(float(np.mean(held[name]["cold_l"]))) for name in seeds}
    match = matches[PPO]
    held[MATCHED] = evaluate(
        controllers.Thermostat(match.setpoint_c, 5.0), params, real, jax.random.key(args.seed), optimum=held["optimum"]
    )  # the baseline of a fair saving: PPO's (first seed's) comfort, with regret
    rows = rows_of(held, "vdi-4655-real")
    print(f"      done ({time.time() - t:.1f} s)")

    t = stage(3, n_stages, f"{GENERATED_DAYS} generated days (never trained on); a real week")
    rows += rows_of(score(named, params, daily.generated_tasks(GENERATED_DAYS), args.seed), "generated")
    week_task = daily.week_task()
    week = week_runs({name: named[name] for name in WEEK_CONTROLLERS}, params, week_task, args.seed)
    rows += rows_of(week, "vdi-4655-week")
    print(f"      done ({time.time() - t:.1f} s)")

    t = stage(4, n_stages, f"table -> {out / 'table.md'}, {out / 'table.csv'}, {out / 'ppo_seeds.csv'}")
    write_table(out / "table.csv", rows, COLUMNS)
    write_table(out / "table.md", rows, COLUMNS)
    seed_rows = seed_table(rows, matches)
    write_table(out / "ppo_seeds.csv", seed_rows, SEED_COLUMNS)
    t = stage(5, n_stages, f"figure -> {out}/daily_week.png")
    week_figure(out / "daily_week.png", week, params, week_task)
    write_readme(out, rows, seed_rows, ppo_note, args, time.time() - start, match)
    print(f"wrote {out}/ in {time.time() - start:.1f} s")
    return 0


PPO = "ppo"  # PPO's row (its first seed's, when it has several): the week and its figure show it
SEED_COLUMNS = (
    "controller",
    "net_heat_kwh",
    "cold_l",
    "regret_pct",
    "net_saving_vs_thermostat_pct",
    "matched_setpoint_c",
    "net_saving_vs_matched_pct",
)


def seed_table(rows: list[dict], matches: dict, days: str = "vdi-4655-real") -> list[dict]:
    """``ppo_seeds.csv``: each PPO seed on ``days``, with its own comfort-matched thermostat
    (``matches``: seed row name -> :class:`~jaxheat.evaluation.comfort.ComfortMatch`)."""
    row = {r["controller"]: r for r in rows if r["days"] == days}
    table = []
    for name, match in matches.items():
        matched_kwh = float(np.mean(match.evaluation["net_heat_wh"])) / 1000
        table.append(
            {
                **{k: row[name][k] for k in SEED_COLUMNS if k in row[name]},
                "matched_setpoint_c": match.setpoint_c,
                "net_saving_vs_matched_pct": round(100.0 * (1.0 - row[name]["net_heat_kwh"] / matched_kwh), 2),
            }
        )
    return table


def targets(rows: list[dict], seeds: list[str], days: str = "vdi-4655-real") -> dict:
    """The issue's targets on ``days`` over PPO's ``seeds`` (row names): the mean seed's
    net-energy saving against the thermostat (>= 10%), with no seed serving more litres below
    45 degC; the optimum's saving as the ceiling."""
    row = {r["controller"]: r for r in rows if r["days"] == days}
    thermostat, optimum = row["thermostat"], row["optimum"]
    saving = summarize_seeds([row[s]["net_saving_vs_thermostat_pct"] for s in seeds])
    cold = max(row[s]["cold_l"] for s in seeds)
    return dict(
        seeds=saving.n,
        saving_pct=round(saving.mean, 3),
        ci95_pct=[round(saving.low, 3), round(saving.high, 3)],
        worst_saving_pct=round(saving.worst, 3),
        text=saving.text(),
        cold_l=cold,
        thermostat_cold_l=thermostat["cold_l"],
        ceiling_pct=optimum["net_saving_vs_thermostat_pct"],
        regret_pct=round(float(np.mean([row[s]["regret_pct"] for s in seeds])), 2),
        met=bool(saving.mean >= TARGET_SAVING_PCT and cold <= thermostat["cold_l"]),
    )


def write_readme(out: Path, rows: list[dict], seed_rows: list[dict], ppo_note: str, args, wall_s: float, match) -> None:
    seeds = [r["controller"] for r in seed_rows]
    goal = targets(rows, seeds)
    goal["matched_setpoint_c"], goal["matched"] = match.setpoint_c, match.matched
    matched = summarize_seeds([r["net_saving_vs_matched_pct"] for r in seed_rows])
    goal["saving_vs_matched_pct"] = round(matched.mean, 3)
    mcts = next(r for r in rows if r["days"] == "vdi-4655-real" and r["controller"] == "mcts-mctx")
    week = {r["controller"]: r for r in rows if r["days"] == "vdi-4655-week"}
    over = "" if len(seeds) > 1 else " (one seed: a demo-size or loaded run)"
    lines = [
        "# Daily scenario: a day in a real home",
        "",
        f"Made by `jaxheat reproduce --scenario daily` in {wall_s:.0f} s (after PPO: {ppo_note}).",
        "",
        "The home tank (150 L, h*A 2 W/K, 3 kW, mains at 10 °C) runs from midnight for a day of 720 steps of "
        "120 s, truncated at midnight. Hot water is drawn at times the controller does not choose; a draw is "
        "served at the tank's temperature and replaced by mains water. The reward is the energy term "
        "(alpha per J delivered) and 0.01 per degree-litre served below 45 °C. The held-out days are the "
        "150 VDI 4655 typical days of a single-family house with 4 persons (15 climate regions x 10 day "
        "types; VDI 4655 via demandlib, MIT); PPO trains on the stochastic, DHWcalc-like generator only. "
        "Every day starts at 55 °C. `net_heat` is the heat delivered minus the heat left in the tank "
        "against its start (a controller that ends the day colder has borrowed that heat).",
        "",
        "## Targets",
        "",
        f"- PPO on the held-out real days{over}: net energy {goal['text']} below the thermostat (target: the "
        f"mean >= {TARGET_SAVING_PCT:.0f}%); at worst a seed serves {goal['cold_l']:.2f} L a day below 45 °C "
        f"against the thermostat's {goal['thermostat_cold_l']:.2f} L (target: no seed more): "
        f"**{'met' if goal['met'] else 'NOT met'}**. Regret against the optimum, the mean seed: "
        f"{goal['regret_pct']:.1f}% of its mean |return|. Per seed: `ppo_seeds.csv`.",
        f"- Against each seed's comfort-matched thermostat (the lowest setpoint on a 0.5 °C grid, deadband 5 K, "
        f"that serves no more litres below 45 °C than the seed; the table's `{MATCHED}` row is the first seed's, "
        f"{match.label}): PPO's net energy is {matched.text()} below it. PPO reads the day's own draws ahead (a "
        "perfect forecast).",
        f"- The optimum (known draws; the ceiling): {goal['ceiling_pct']:.1f}% below the thermostat.",
        f"- mctx MCTS on the known model ({args.mcts_simulations} simulations, just-in-time rollouts, {mcts['tasks']} days): "
        f"regret {mcts['regret_pct']:.1f}%, {mcts['cold_l']:.2f} L below 45 °C.",
        f"- The winter week: thermostat {week['thermostat']['heat_kwh']:.1f} kWh, PPO {week['ppo']['heat_kwh']:.1f} "
        f"kWh, optimum {week['optimum']['heat_kwh']:.1f} kWh (`daily_week.png`).",
        "- Legionella (>= 60 °C held for an hour once in 7 days) is reported (`legionella_ok`) but not rewarded.",
        "",
        "Files: `table.md`, `table.csv`, `ppo_seeds.csv`, `daily_week.png`.",
        "",
    ]
    atomic_write_text(out / "README.md", "\n".join(lines))
    atomic_write_text(out / "summary.json", json.dumps({"rows": rows, "targets": goal}, indent=1))
