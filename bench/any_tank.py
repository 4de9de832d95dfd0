"""Any tank: one general PPO policy on tanks it never saw, and controllers on identified params.

    python bench/any_tank.py [--pairs 2000] [--identify-tanks 40]

1. Trains the general policy as the README shows (`jaxheat train --tanks wide`: the tank
   set's recipe, 15M steps at lr 3e-3, here through train.loop.Trainer) and the
   paper-tank specialist (the default config), timing each.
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

import jaxheat
from jaxheat.controllers import BangBang, LatestStart, Optimal, PlanWith
from jaxheat.controllers.mcts import MctsConfig, MctsPlanner
from jaxheat.controllers.ppo import PPOPolicy
from jaxheat.episode.reference import thermostat_log
from jaxheat.evaluation.evaluator import evaluate
from jaxheat.plants.identify import identify
from train import PPOConfig
from train.loop import Trainer, held_out_tasks

GENERAL = PPOConfig(tanks="wide")  # the tank set's recipe (15M steps, lr 3e-3): what `jaxheat train --tanks wide` runs
TANK_FIELDS = ("mass_kg", "h_w_per_m2_k", "power_on_w", "ambient_c", "eta")


def train(config):
    trainer = Trainer(config, jaxheat.HeaterParams())
    start = time.perf_counter()
    runner = trainer.init()
    for _ in range(config.num_chunks):
        runner, _ = trainer.chunk(runner)
    jax.block_until_ready(runner)
    return PPOPolicy.from_config(runner.network, config), time.perf_counter() - start


def scores(ev, optimum):
    regret = np.asarray(ev["regret"], np.float64)
    best = np.abs(np.asarray(optimum["episode_return"], np.float64))
    return dict(
        regret=regret.mean() / best.mean(),
        p95=np.percentile(regret / np.maximum(best, 1e-9), 95),
        on_target=float(np.mean(ev["on_target"])),
    )


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--pairs", type=int, default=2000)
    parser.add_argument("--identify-tanks", type=int, default=40)
    parser.add_argument("--total-timesteps", type=int, default=None, help="both trainings (a smoke test)")
    args = parser.parse_args()

    steps = {} if args.total_timesteps is None else dict(total_timesteps=args.total_timesteps)
    general_config = dataclasses.replace(GENERAL, **steps)
    specialist_config = PPOConfig(**steps)
    general, general_s = train(general_config)
    specialist, specialist_s = train(specialist_config)
    print(
        f"general policy: {general_config.env_steps / 1e6:.1f}M steps in {general_s:.0f} s (target <= 180 s); "
        f"specialist (paper tank, default config): {specialist_config.env_steps / 1e6:.1f}M steps in "
        f"{specialist_s:.0f} s",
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
        "of the optimum's\n"
    )
    print("| controller | regret / mean abs R* | p95 of regret / abs R* | on_target |")
    print("|---|---|---|---|")
    controllers = [
        ("general PPO (tank features)", general),
        ("specialist PPO (paper tank's features)", specialist),
        ("latest-start (true constants)", LatestStart()),
        ("MCTS 256 (true model)", MctsPlanner.create(MctsConfig(num_simulations=256))),
        ("bang-bang", BangBang()),
    ]
    for name, controller in controllers:
        # the specialist runs outside the one tank it was trained on, on purpose: that is its row
        s = scores(
            evaluate(controller, tanks, tasks, optimum=optimum, allow_outside_domain=controller is specialist), optimum
        )
        print(f"| {name} | {s['regret']:.2%} | {s['p95']:.2%} | {s['on_target']:.3f} |")

    paper_tasks = held_out_tasks(1000)
    paper = jaxheat.HeaterParams()
    paper_opt = evaluate(Optimal(), paper, paper_tasks, with_optimum=False)
    print("\nOn the paper's tank (1,000 held-out tasks; target: general <= 0.3% and no worse than the specialist):")
    for name, controller in (("general", general), ("specialist", specialist)):
        s = scores(evaluate(controller, paper, paper_tasks, optimum=paper_opt), paper_opt)
        print(f"- {name}: regret {s['regret']:.3%} of mean |R*|, on_target {s['on_target']:.3f}")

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
    rows = {name: ([], []) for name in ("optimum", "latest-start", "general PPO", "MCTS 256")}
    best = []
    for i, believed in fitted:
        true = jax.tree.map(lambda x: x[i], id_tanks)
        task = jaxheat.Task(float(id_tasks.t0_c[i]), float(id_tasks.target_c[i]), int(id_tasks.deadline_steps[i]))
        opt = evaluate(Optimal(), true, task, with_optimum=False)
        best.append(abs(float(opt["episode_return"])))
        for name, controller in (
            ("optimum", Optimal()),
            ("latest-start", LatestStart()),
            ("general PPO", general),
            ("MCTS 256", mcts),
        ):
            for k, params in enumerate((true, believed)):
                ev = evaluate(controller if k == 0 else PlanWith(controller, params), true, task, optimum=opt)
                rows[name][k].append(float(ev["regret"]))
    mean_best = np.mean(best)
    for name, (with_true, with_fit) in rows.items():
        a, b = np.mean(with_true) / mean_best, np.mean(with_fit) / mean_best
        ratio = "-" if a == 0 else f"{b / a:.2f}x"
        print(f"| {name} | {a:.3%} | {b:.3%} | {ratio} |")


if __name__ == "__main__":
    main()
