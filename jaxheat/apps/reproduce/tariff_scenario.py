"""``jaxheat reproduce --scenario tariff``: cost and carbon overnight, against the exact optimum.

The scenario is :mod:`jaxheat.scenarios.tariff` (the home tank, 19:00 to 07:00, German 2018
day-ahead prices plus a flat retail adder). Every controller runs through the one
evaluator on the 73 held-out nights (MCTS on the first ``--mcts-nights`` of them), on
the two synthetic tariffs, and the price-blind and price-aware ones on all 364 nights
of the year. It writes ``table.md``/``table.csv`` (cost, carbon, energy, peak, regret
and the savings against bang-bang and latest-start), three figures and a README.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import jax
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from jaxheat import controllers  # noqa: E402
from jaxheat.apps.reproduce import seed_policies  # noqa: E402
from jaxheat.apps.reproduce.report import stage  # noqa: E402
from jaxheat.controllers.mcts import MctsConfig, MctsPlanner  # noqa: E402
from jaxheat.core.io import atomic_write_text, write_table  # noqa: E402
from jaxheat.core.tasks import Task  # noqa: E402
from jaxheat.evaluation.evaluator import Evaluation, evaluate  # noqa: E402
from jaxheat.evaluation.seeds import summarize_seeds  # noqa: E402
from jaxheat.scenarios import tariff
from jaxheat.world.signals import SignalBank  # noqa: E402

PPO = "ppo"  # PPO's row (its first seed's, when it has several): the figures draw it
STYLE = {
    "bang-bang": "tab:red",
    "latest-start": "tab:gray",
    "cheapest-steps": "tab:green",
    PPO: "tab:blue",
    "mcts-mctx": "tab:purple",
    "optimum": "black",
}
COLUMNS = (
    "tariff",
    "objective",
    "controller",
    "tasks",
    "cost_eur",
    "carbon_g",
    "elec_wh",
    "peak_w",
    "on_target",
    "regret_pct",
    "cost_saving_vs_bang_bang_pct",
    "cost_saving_vs_latest_start_pct",
    "carbon_saving_vs_bang_bang_pct",
    "carbon_saving_vs_latest_start_pct",
)


def _rows(tasks: Task, start: int, stop: int) -> Task:
    return jax.tree.map(lambda x: x[start:stop], tasks)


def score(named: dict, params, tasks: Task, seed: int, optimum: Evaluation | None = None, **specs) -> dict:
    """Every controller on ``tasks`` against one run of the optimum (``optimum``, or computed
    here); ``specs``: the scenario's ``episode`` and ``observation`` (default the paper's)."""
    optimum = optimum or evaluate(controllers.Optimal(), params, tasks, with_optimum=False, **specs)
    return {
        name: (
            optimum
            if isinstance(c, controllers.Optimal)
            else evaluate(c, params, tasks, jax.random.key(seed), optimum=optimum, **specs)
        )
        for name, c in named.items()
    }


def first_episodes(ev: Evaluation, n: int) -> Evaluation:
    """The first ``n`` episodes of a 1-D evaluation (the optimum of a subset, without rerunning it)."""
    return Evaluation(metrics={k: np.asarray(v)[:n] for k, v in ev.metrics.items()})


def rows_of(results: dict, tariff_name: str, objective: str) -> list[dict]:
    """One table row per controller: means over the nights, regret as a share of the mean
    |optimal return|, and savings in % of the baseline's mean cost or carbon (on the same
    nights; a controller run on fewer nights is compared on those)."""
    rows = []
    for name, ev in results.items():
        n = np.size(ev["cost"])
        base = {b: results[b] for b in ("bang-bang", "latest-start") if b in results}

        def saving(metric, b):  # "" where there is no baseline or it spent nothing (no carbon signal)
            if b not in base:
                return ""
            reference = float(np.asarray(base[b][metric]).ravel()[:n].mean())
            return round(100.0 * (1.0 - float(np.mean(ev[metric])) / reference), 2) if reference else ""

        rows.append(
            dict(
                tariff=tariff_name,
                objective=objective,
                controller=name,
                tasks=int(n),
                cost_eur=round(float(np.mean(ev["cost"])), 4),
                carbon_g=round(float(np.mean(ev["carbon_g"])), 1),
                elec_wh=round(float(np.mean(ev["elec_wh"])), 1),
                peak_w=round(float(np.max(ev["peak_w"])), 1),
                on_target=round(float(np.mean(ev["on_target"])), 3),
                regret_pct=round(100.0 * float(np.mean(ev["regret"])) / abs(float(np.mean(ev["optimal_return"]))), 3)
                if "regret" in ev.metrics
                else 0.0,
                cost_saving_vs_bang_bang_pct=saving("cost", "bang-bang"),
                cost_saving_vs_latest_start_pct=saving("cost", "latest-start"),
                carbon_saving_vs_bang_bang_pct=saving("carbon_g", "bang-bang"),
                carbon_saving_vs_latest_start_pct=saving("carbon_g", "latest-start"),
            )
        )
    return rows


def day_figure(path: Path, named: dict, params, task: Task, seed: int) -> None:
    """One night: its price, and each controller's temperature and relay."""
    runs = {
        name: evaluate(c, params, task, jax.random.key(seed), trajectory=True, with_optimum=False)
        for name, c in named.items()
    }
    hours = 19 + np.arange(np.shape(task.price)[-1] + 1) * float(params.dt_s) / 3600.0
    fig, axes = plt.subplots(
        2 + len(runs),
        1,
        figsize=(9, 2.0 + 1.1 * (2 + len(runs))),
        sharex=True,
        gridspec_kw=dict(height_ratios=[2, 3] + [0.6] * len(runs)),
    )
    axes[0].step(hours[:-1], np.ravel(task.price), where="post", color="tab:orange")
    axes[0].set_ylabel("price\n(EUR/kWh)")
    for name, run in runs.items():
        axes[1].plot(hours, np.ravel(run.trajectory["temp_c"]), color=STYLE.get(name), label=name, lw=1.4)
    axes[1].axhline(float(np.ravel(task.target_c)[0]), color="green", ls="--", lw=1, label="target at 07:00")
    axes[1].set_ylabel("water (°C)")
    axes[1].legend(fontsize=7, ncol=3, loc="upper left")
    for ax, (name, run) in zip(axes[2:], runs.items()):
        ax.fill_between(hours[:-1], np.ravel(run.trajectory["action"]), step="post", color=STYLE.get(name), alpha=0.7)
        ax.set_yticks([])
        ax.set_ylabel(name, rotation=0, ha="right", va="center", fontsize=8)
        cost = float(np.ravel(run["cost"])[0])
        ax.text(1.0, 0.5, f" {cost:.3f} EUR", transform=ax.transAxes, fontsize=8, va="center")
    axes[-1].set_xlabel("hour (19:00 to 07:00)")
    axes[-1].set_xticks(np.arange(19, 32, 2), [f"{h % 24:02d}:00" for h in range(19, 32, 2)])
    fig.suptitle("One held-out night of 2018: day-ahead price + adder, and when each controller heats", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def savings_figure(path: Path, year: dict, held_out: dict) -> None:
    """Cost saving against bang-bang, night by night over 2018 (PPO: its held-out nights)."""
    fig, ax = plt.subplots(figsize=(8, 4))
    base = np.asarray(year["bang-bang"]["cost"])
    bins = np.linspace(-5, 40, 46)
    for name in ("latest-start", "cheapest-steps", "optimum"):
        ax.hist(
            100 * (1 - np.asarray(year[name]["cost"]) / base),
            bins=bins,
            histtype="step",
            lw=1.6,
            color=STYLE[name],
            label=f"{name} (364 nights)",
        )
    if PPO in held_out:
        ppo = 100 * (1 - np.asarray(held_out[PPO]["cost"]) / np.asarray(held_out["bang-bang"]["cost"]))
        ax.hist(
            ppo,
            bins=bins,
            histtype="stepfilled",
            alpha=0.35,
            color=STYLE[PPO],
            label=f"ppo ({ppo.size} held-out nights)",
        )
    ax.set_xlabel("cost saving against bang-bang, per night (%)")
    ax.set_ylabel("nights")
    ax.legend(fontsize=8)
    ax.set_title("Savings over the nights of 2018 (19:00 to 07:00, DE day-ahead + 0.20 EUR/kWh)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def regret_figure(path: Path, held_out: dict) -> None:
    """Regret per night as a share of |R*|, one box per controller."""
    names = [n for n in held_out if n != "optimum"]
    shares = [
        100 * np.asarray(held_out[n]["regret"]) / np.abs(np.asarray(held_out[n]["optimal_return"])) for n in names
    ]
    fig, ax = plt.subplots(figsize=(8, 4))
    box = ax.boxplot(shares, patch_artist=True, showfliers=True)
    ax.set_xticks(range(1, len(names) + 1), names)
    for patch, name in zip(box["boxes"], names):
        patch.set_facecolor(STYLE.get(name, "white"))
        patch.set_alpha(0.5)
    ax.set_yscale("symlog", linthresh=1.0)
    ax.set_ylim(bottom=0.0)  # no controller beats the optimum
    ax.set_ylabel("regret / |optimal return| per night (%)")
    ax.axhline(2.0, color="k", ls=":", lw=1)
    ax.text(0.55, 2.1, "2% (the PPO target)", fontsize=8)
    ax.set_title("Regret on the 73 held-out nights (MCTS: its subset)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


TARGET_REGRET_PCT = 2.0  # the worst seed's regret on the held-out nights, and below cheapest-steps'


def held_out_cost_rows(rows: list[dict]) -> list[dict]:
    """The table's rows of the held-out nights under the cost objective."""
    return [r for r in rows if (r["tariff"], r["objective"]) == ("de-2018-held-out", "cost")]


def seed_target(rows: list[dict], seeds: list[str]) -> dict:
    """PPO's regret on the held-out nights over its seeds (lower is better), against
    cheapest-steps' on the same nights: met when the worst seed is at most 2% and below it."""
    held = {r["controller"]: r for r in held_out_cost_rows(rows)}
    summary = summarize_seeds([held[s]["regret_pct"] for s in seeds], higher_is_better=False)
    cheapest = held["cheapest-steps"]["regret_pct"]
    return dict(
        seeds=summary.n,
        mean_pct=round(summary.mean, 3),
        ci95_pct=[round(summary.low, 3), round(summary.high, 3)],
        worst_pct=round(summary.worst, 3),
        cheapest_steps_pct=cheapest,
        met=bool(summary.worst <= TARGET_REGRET_PCT and summary.worst < cheapest),
        text=summary.text(digits=2),
    )


SEED_COLUMNS = ("controller", "regret_pct", "cost_eur", "on_target", "cost_saving_vs_bang_bang_pct")


def run_tariff(args, ppo, ppo_note: str, built: dict | None = None) -> int:
    """The scenario's stages after PPO: score, tables, figures, README (into ``args.out``)."""
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    start = time.time()
    params = tariff.scenario_params()
    bank = tariff.real_nights()
    held_tasks = tariff.night_tasks(tariff.night_split(bank)[1])
    n_stages = 5
    price_blind = {"bang-bang": controllers.BangBang(), "latest-start": controllers.LatestStart()}
    planners = {"cheapest-steps": controllers.CheapestSteps(), "optimum": controllers.Optimal()}
    policies = seed_policies(args, built, ppo, tariff.scenario_params(), PPO)
    seeds = list(policies)

    t = stage(
        2,
        n_stages,
        f"held-out nights ({len(held_tasks.t0_c)}): every controller ({len(seeds)} PPO seed"
        f"{'s' if len(seeds) > 1 else ''}), cost objective; MCTS on {args.mcts_nights} of them",
    )
    held = score({**price_blind, **planners, **policies}, params, held_tasks, args.seed)
    mcts_tasks = _rows(held_tasks, 0, args.mcts_nights)
    mcts = MctsPlanner.create(
        MctsConfig(num_simulations=args.mcts_simulations), rollout_controller=controllers.CheapestSteps()
    )
    mcts_run = score(
        {"mcts-mctx": mcts}, params, mcts_tasks, args.seed, optimum=first_episodes(held["optimum"], args.mcts_nights)
    )["mcts-mctx"]
    held_with_mcts = {**held, "mcts-mctx": mcts_run}
    rows = rows_of(held_with_mcts, "de-2018-held-out", "cost")
    print(f"      done ({time.time() - t:.1f} s)")

    t = stage(
        3,
        n_stages,
        "carbon objective (100 EUR/t CO2, no price) on the held-out nights; synthetic tariffs; all 364 nights",
    )
    carbon_params = tariff.scenario_params("carbon")
    rows += rows_of(
        score({**price_blind, **planners}, carbon_params, held_tasks, args.seed), "de-2018-held-out", "carbon"
    )
    for preset in ("two_rate_night", "peak_window"):
        rows += rows_of(
            score({**price_blind, **planners}, params, tariff.preset_tasks(preset), args.seed), preset, "cost"
        )
    year = score(
        {**price_blind, **planners}, params, tariff.night_tasks(SignalBank(bank.price, bank.carbon)), args.seed
    )
    rows += rows_of(year, "de-2018-all-nights", "cost")
    print(f"      done ({time.time() - t:.1f} s)")

    t = stage(4, n_stages, f"table -> {out / 'table.md'}, {out / 'table.csv'}")
    write_table(out / "table.csv", rows, COLUMNS)
    write_table(out / "table.md", rows, COLUMNS)
    goal = seed_target(rows, seeds)
    write_table(
        out / "ppo_seeds.csv",
        [{k: r[k] for k in SEED_COLUMNS} for r in held_out_cost_rows(rows) if r["controller"] in seeds],
        SEED_COLUMNS,
    )
    t = stage(5, n_stages, f"figures -> {out}/*.png")
    day = int(np.argmax(np.ptp(held_tasks.price, axis=1)))  # the held-out night with the widest prices
    day_figure(
        out / "tariff_day.png",
        {**price_blind, "cheapest-steps": planners["cheapest-steps"], PPO: ppo, "optimum": planners["optimum"]},
        params,
        _rows(held_tasks, day, day + 1),
        args.seed,
    )
    savings_figure(out / "tariff_savings.png", year, held)
    regret_figure(out / "tariff_regret.png", {k: v for k, v in held_with_mcts.items() if k == PPO or k not in seeds})
    written = ["tariff_day.png", "tariff_savings.png", "tariff_regret.png"]
    write_readme(out, rows, ppo_note, args, time.time() - start, written, goal)
    print(f"wrote {out}/ in {time.time() - start:.1f} s")
    return 0


def write_readme(
    out: Path, rows: list[dict], ppo_note: str, args, wall_s: float, figures: list[str], goal: dict
) -> None:
    def row(tariff_name, objective, controller):
        return next(
            r for r in rows if (r["tariff"], r["objective"], r["controller"]) == (tariff_name, objective, controller)
        )

    held = "de-2018-held-out"
    ppo, opt, cheap = (row(held, "cost", c) for c in (PPO, "optimum", "cheapest-steps"))
    mcts = row(held, "cost", "mcts-mctx")
    met = "met" if goal["met"] else "NOT met"
    seeds_line = (
        f"- PPO's regret on the held-out nights over its seeds: {goal['text']}; the target is the worst seed at "
        f"most {TARGET_REGRET_PCT:g}% and below cheapest-steps' {goal['cheapest_steps_pct']:.2f}%: {met}. Per seed: "
        "`ppo_seeds.csv`."
        if goal["seeds"] > 1
        else f"- One PPO policy here (a demo-size run, or a --checkpoint): its regret is a sample, not a "
        f"distribution (the target: the worst of 5 seeds at most {TARGET_REGRET_PCT:g}% and below cheapest-steps; "
        f"{met} for this one)."
    )
    lines = [
        "# Tariff scenario: heating overnight at time-varying prices",
        "",
        f"Made by `jaxheat reproduce --scenario tariff` in {wall_s:.0f} s (after PPO: {ppo_note}).",
        "",
        "The home tank (150 L, h*A 2 W/K, 3 kW) is heated from 19:00 to be at its target (55-60 °C, from 25-45 °C) "
        "at 07:00: 360 steps of 120 s. Prices are the German day-ahead prices of 2018 (SMARD, CC BY 4.0) plus "
        f"{tariff.RETAIL_ADDER_EUR_PER_KWH:.2f} EUR/kWh of network charges, levies and taxes; carbon is the grid "
        "mix's intensity (ENTSO-E x Tranberg et al. 2019). The reward is money: -(price x kWh) per step and "
        "-0.1 EUR per °C missed at 07:00. Regret is the exact optimum's return minus the controller's, as a "
        "share of the optimum's mean |return|. Every 5th night (73) is held out from PPO's training.",
        "",
        "## Results",
        "",
        seeds_line,
        f"- PPO (its first seed) on the held-out nights: regret {ppo['regret_pct']:.2f}%, cost saving "
        f"{ppo['cost_saving_vs_bang_bang_pct']:.1f}% against bang-bang and {ppo['cost_saving_vs_latest_start_pct']:.1f}% "
        f"against latest-start; carbon {ppo['carbon_saving_vs_bang_bang_pct']:.1f}% and "
        f"{ppo['carbon_saving_vs_latest_start_pct']:.1f}%.",
        f"- The optimum (the ceiling): cost saving {opt['cost_saving_vs_bang_bang_pct']:.1f}% against bang-bang, "
        f"{opt['cost_saving_vs_latest_start_pct']:.1f}% against latest-start.",
        f"- Cheapest-steps heuristic (perfect forecast): regret {cheap['regret_pct']:.2f}%; mctx MCTS "
        f"({args.mcts_simulations} simulations, cheapest-steps rollouts, {mcts['tasks']} nights): "
        f"regret {mcts['regret_pct']:.2f}%.",
    ]
    for preset in ("two_rate_night", "peak_window"):
        o = row(preset, "cost", "optimum")
        lines.append(
            f"- {preset} tariff: the optimum saves {o['cost_saving_vs_bang_bang_pct']:.1f}% of bang-bang's cost "
            f"({o['cost_saving_vs_latest_start_pct']:.1f}% of latest-start's)."
        )
    oc = row(held, "carbon", "optimum")
    lines.append(
        f"- Carbon objective (100 EUR/t, no price): the optimum cuts carbon by "
        f"{oc['carbon_saving_vs_bang_bang_pct']:.1f}% against bang-bang "
        f"({oc['carbon_saving_vs_latest_start_pct']:.1f}% against latest-start)."
    )
    lines += [
        "",
        "Files: `table.md`, `table.csv` (every tariff, objective and controller) and "
        + ", ".join(f"`{f}`" for f in figures)
        + ".",
        "",
    ]
    atomic_write_text(out / "README.md", "\n".join(lines))
    atomic_write_text(out / "summary.json", json.dumps(rows, indent=1))
    atomic_write_text(out / "targets.json", json.dumps(goal, indent=1))
