"""Any tank: one general PPO policy on tanks it never saw, and controllers on identified params.

    python bench/any_tank.py [--pairs 2000] [--identify-tanks 40] [--num-seeds 5]

1. Trains the general policy as the README shows (`jaxheat train --tanks wide`: the tank
   set's recipe, 15M steps at lr 3e-3, here through train.loop.Trainer) and the
   paper-tank specialist (the default config), ``--num-seeds`` (5) seeds of each trained
   together, timing each. Every PPO row is over the seeds: the mean, its 95% interval and
   the worst seed (jaxheat.evaluation.seeds), then each seed.
2. Scores on held-out (tank, task) pairs from jaxheat.TankDistribution() (a key neither
   training uses): general PPO, the specialist, latest-start, MCTS 256 and bang-bang,
   against the exact optimum (computed once, `evaluate(..., optimum=...)`).
3. On the paper's tank: general vs specialist on the 1,000 held-out tasks.
4. Identification: one day (720 steps) of a thermostat (on below 55, off above 60 degC) on
   the reference env per random tank, logged with 0.3 degC noise, 0.5 degC steps and 5%
   missing rows; jaxheat.plants.identify with the ambient measured and unknown.
5. End to end: optimum, latest-start, general PPO and MCTS driven by the identified params
   (controllers.PlanWith) on the true tanks, beside the same driven by the true params.
"""

import argparse
import dataclasses
import time

import jax
import numpy as np
from common import train_seeds_timed

import jaxheat
from jaxheat.controllers import BangBang, LatestStart, Optimal, PlanWith
from jaxheat.controllers.mcts import MctsConfig, MctsPlanner
from jaxheat.episode.reference import thermostat_log
from jaxheat.evaluation.evaluator import evaluate
from jaxheat.evaluation.seeds import summarize_seeds
from jaxheat.plants.identify import identify
from train import PPOConfig
from train.loop import held_out_tasks

GENERAL = PPOConfig(tanks="wide")  # the tank set's recipe (15M steps, lr 3e-3): what `jaxheat train --tanks wide` runs
TANK_FIELDS = ("mass_kg", "h_w_per_m2_k", "power_on_w", "ambient_c", "eta")


def scores(ev, optimum):
    regret = np.asarray(ev["regret"], np.float64)
    best = np.abs(np.asarray(optimum["episode_return"], np.float64))
    return dict(
        regret=regret.mean() / best.mean(),
        p95=np.percentile(regret / np.maximum(best, 1e-9), 95),
        on_target=float(np.mean(ev["on_target"])),
    )


def seed_cells(values: list[float], higher_is_better: bool = False, percent: bool = True) -> str:
    """A table cell over seeds: the mean (95% CI, worst) of ``values`` (shares, printed in %)."""
    scale, unit, digits = (100.0, "%", 2) if percent else (1.0, "", 3)
    return summarize_seeds([scale * v for v in values], higher_is_better).text(unit, digits)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--pairs", type=int, default=2000)
    parser.add_argument("--identify-tanks", type=int, default=40)
    parser.add_argument("--num-seeds", type=int, default=5, help="seeds of each PPO, trained together")
    parser.add_argument("--total-timesteps", type=int, default=None, help="both trainings (a smoke test)")
    args = parser.parse_args()

    steps = {} if args.total_timesteps is None else dict(total_timesteps=args.total_timesteps)
    general_config = dataclasses.replace(GENERAL, num_seeds=args.num_seeds, **steps)
    specialist_config = PPOConfig(num_seeds=args.num_seeds, **steps)
    paper = jaxheat.HeaterParams()
    generals, general_s = train_seeds_timed(general_config, paper)
    specialists, specialist_s = train_seeds_timed(specialist_config, paper)
    print(
        f"general policy: {args.num_seeds} seeds of {general_config.env_steps / 1e6:.1f}M steps in {general_s:.0f} s "
        f"together (target for one seed <= 180 s); specialist (paper tank, default config): {args.num_seeds} seeds "
        f"of {specialist_config.env_steps / 1e6:.1f}M steps in {specialist_s:.0f} s",
        flush=True,
    )

    k_tank, k_task = jax.random.split(jax.random.key(2024))
    tanks = jaxheat.TankDistribution().sample(k_tank, (args.pairs,))
    tasks = jaxheat.TaskDistribution().sample(k_task, (args.pairs,))
    start = time.perf_counter()
    optimum = evaluate(Optimal(), tanks, tasks, with_optimum=False)
    print(
        f"\n{args.pairs:,} held-out (tank, task) pairs; optimum in {time.perf_counter() - start:.0f} s, "
        f"mean |R*| {np.mean(np.abs(optimum['episode_return'])):.4f}, its on_target {np.mean(optimum['on_target']):.3f}"
    )
    print(
        "targets: regret <= 0.5% of mean |R*| and below latest-start; per-pair p95 <= 3%; on_target within 0.01 "
        f"of the optimum's. PPO rows: over {args.num_seeds} seeds, the mean (95% CI, worst)\n"
    )
    print("| controller | regret / mean abs R* | p95 of regret / abs R* | on_target |")
    print("|---|---|---|---|")
    per_seed = []
    for name, policies in (
        ("general PPO (tank features)", generals),
        ("specialist PPO (paper tank's features)", specialists),
    ):
        # the specialist runs outside the one tank it was trained on, on purpose: that is its row
        s = [
            scores(evaluate(p, tanks, tasks, optimum=optimum, allow_outside_domain=policies is specialists), optimum)
            for p in policies
        ]
        print(
            f"| {name} | {seed_cells([x['regret'] for x in s])} | {seed_cells([x['p95'] for x in s])} | "
            f"{seed_cells([x['on_target'] for x in s], True, False)} |"
        )
        per_seed.append(f"- {name}, regret per seed: " + ", ".join(f"{x['regret']:.2%}" for x in s))
    for name, controller in (
        ("latest-start (true constants)", LatestStart()),
        ("MCTS 256 (true model)", MctsPlanner.create(MctsConfig(num_simulations=256))),
        ("bang-bang", BangBang()),
    ):
        s = scores(evaluate(controller, tanks, tasks, optimum=optimum), optimum)
        print(f"| {name} | {s['regret']:.2%} | {s['p95']:.2%} | {s['on_target']:.3f} |")
    print("\n" + "\n".join(per_seed))

    paper_tasks = held_out_tasks(1000)
    paper_opt = evaluate(Optimal(), paper, paper_tasks, with_optimum=False)
    print("\nOn the paper's tank (1,000 held-out tasks; target: general <= 0.3% and no worse than the specialist):")
    for name, policies in (("general", generals), ("specialist", specialists)):
        s = [scores(evaluate(p, paper, paper_tasks, optimum=paper_opt), paper_opt) for p in policies]
        print(
            f"- {name}: regret {seed_cells([x['regret'] for x in s])} of mean |R*| (per seed "
            + ", ".join(f"{x['regret']:.3%}" for x in s)
            + f"), on_target {seed_cells([x['on_target'] for x in s], True, False)}"
        )
    # Identification on random tanks, then controllers driven by the identified params.
    n = args.identify_tanks
    id_tanks = jaxheat.TankDistribution().sample(jax.random.key(99), (n,))
    id_tasks = jaxheat.TaskDistribution().sample(jax.random.key(98), (n,))
    errors = {True: [], False: []}
    fitted = []
    start = time.perf_counter()
    for i in range(n):
        tank = {f: float(getattr(id_tanks, f)[i]) for f in TANK_FIELDS}
        true = jaxheat.HeaterParams(**tank)
        log = thermostat_log(tank, seed=i)
        y, u = log["temp_c"], log["relay"]
        for known in (True, False):
            try:
                fit = identify(y, u, dt_s=120.0, ambient_c=tank["ambient_c"] if known else None)
            except ValueError:
                errors[known].append((np.nan, np.nan))
                continue
            errors[known].append(
                (fit.loss_factor / float(true.loss_factor) - 1, fit.heat_rise_c / float(true.heat_rise_c) - 1)
            )
            if known:
                fitted.append((i, fit.params(true)))  # the heater's rated power and eta are known
    print(f"\nIdentification, one day of thermostat per tank, {n} tanks ({time.perf_counter() - start:.0f} s):")
    for known, label in ((True, "ambient measured"), (False, "ambient unknown")):
        e = np.array(errors[known])
        ok = ~np.isnan(e[:, 0])
        within = ok & (np.abs(e[:, 0]) <= 0.05) & (np.abs(e[:, 1]) <= 0.05)
        print(
            f"- {label}: identified {ok.sum()}/{n} (the rest refused with a reason); loss factor and heat rise "
            f"both within 5% for {within.sum()}/{n}; median |error| loss factor {np.nanmedian(np.abs(e[:, 0])):.1%}, "
            f"heat rise {np.nanmedian(np.abs(e[:, 1])):.1%}"
        )

    print(
        f"\nEnd to end on the {len(fitted)} tanks identified with the ambient measured (one task each); "
        f"target: regret with identified params <= 1.5x that with the true ones"
    )
    print("| controller | regret / mean abs R*, true params | identified params | ratio |")
    print("|---|---|---|---|")
    mcts = MctsPlanner.create(MctsConfig(num_simulations=256))
    named = {
        "optimum": Optimal(),
        "latest-start": LatestStart(),
        **{f"general PPO seed {i}": p for i, p in enumerate(generals)},
        "MCTS 256": mcts,
    }
    rows = {name: ([], []) for name in named}
    best = []
    for i, believed in fitted:
        true = jax.tree.map(lambda x: x[i], id_tanks)
        task = jaxheat.Task(float(id_tasks.t0_c[i]), float(id_tasks.target_c[i]), int(id_tasks.deadline_steps[i]))
        opt = evaluate(Optimal(), true, task, with_optimum=False)
        best.append(abs(float(opt["episode_return"])))
        for name, controller in named.items():
            for k, params in enumerate((true, believed)):
                ev = evaluate(controller if k == 0 else PlanWith(controller, params), true, task, optimum=opt)
                rows[name][k].append(float(ev["regret"]))
    mean_best = np.mean(best)
    ratios = []
    for name, (with_true, with_fit) in rows.items():
        a, b = np.mean(with_true) / mean_best, np.mean(with_fit) / mean_best
        ratio = "-" if a == 0 else f"{b / a:.2f}x"
        if name.startswith("general PPO") and a > 0:
            ratios.append(b / a)
        print(f"| {name} | {a:.3%} | {b:.3%} | {ratio} |")
    if ratios:
        print(f"\ngeneral PPO's ratio over its seeds: {summarize_seeds(ratios, False).text('x', 2)}")


if __name__ == "__main__":
    main()
