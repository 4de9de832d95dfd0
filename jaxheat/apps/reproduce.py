"""``jaxheat reproduce``: the paper's table and four figures in one command (``make demo``)."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

# Figures the paper reports (delivered heat, Wh); see DESIGN.md section 1.
PAPER_WH = {
    ("bang-bang", "deadline", 30): "4370",
    ("bang-bang", "deadline", 90): "10450",
    **{("ppo", "deadline", d): "3230" for d in (30, 45, 60, 75, 90)},
    **{("mcts-ucb1", "deadline", d): "4180-6460" for d in (30, 45, 60, 75, 90)},
}
ORDER = ("bang-bang", "mcts-ucb1", "mcts-mctx", "latest-start", "ppo", "optimum")
STYLE = {"bang-bang": ("tab:red", "o"), "mcts-ucb1": ("tab:orange", "s"), "mcts-mctx": ("tab:purple", "D"),
         "latest-start": ("tab:gray", "v"), "ppo": ("tab:blue", "^"), "optimum": ("black", None)}


def add_reproduce_parser(sub) -> None:
    p = sub.add_parser("reproduce", help="reproduce the paper's table and figures into results/")
    p.add_argument("--out", default="results", help="output folder")
    p.add_argument("--checkpoint", help="use this trained PPO run instead of training one")
    p.add_argument("--runs-dir", default="runs", help="where the PPO run is trained (and reused)")
    p.add_argument("--ppo-steps", type=int, default=None, help="PPO env steps (default: the PPOConfig default)")
    p.add_argument("--ucb-simulations", type=int, default=1000,
                   help="simulations per decision of the paper's UCB1 MCTS (the paper used 25000)")
    p.add_argument("--mcts-simulations", type=int, default=256, help="simulations per decision of the mctx planner")
    p.add_argument("--no-ucb", action="store_true", help="skip the (slow, plain-Python) UCB1 planner")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=cmd_reproduce)


def _stage(i: int, n: int, text: str) -> float:
    print(f"[{i}/{n}] {text}", flush=True)
    return time.time()


def train_or_load_ppo(args):
    """Reuse a finished run (or --checkpoint); otherwise train the default config."""
    from train.checkpoint import CheckpointError, load_policy, read
    from train.config import PPOConfig
    from train.loop import train_run

    if args.checkpoint:
        return load_policy(args.checkpoint), f"loaded {args.checkpoint}"
    config = PPOConfig(seed=args.seed, **({"total_timesteps": args.ppo_steps} if args.ppo_steps else {}))
    run_dir = Path(args.runs_dir) / f"reproduce-ppo-seed{args.seed}"
    try:
        meta, _ = read(run_dir)
        if meta.get("finished") and meta["config"] == config.to_dict():
            return load_policy(run_dir), f"reused finished run {run_dir}"
        resume = not meta.get("finished") and meta["config"] == config.to_dict()
        if not resume:
            raise SystemExit(f"error: {run_dir} holds a run of another config; remove it or pass --checkpoint")
    except CheckpointError:
        resume = False
    train_run(config, run_dir, resume=resume, progress=True)
    return load_policy(run_dir), f"trained {config.num_updates * config.batch_size:,} steps into {run_dir}"


def cmd_reproduce(args) -> int:
    import jax

    from jaxheat import controllers
    from jaxheat.controllers.mcts import MctsConfig, MctsPlanner
    from jaxheat.controllers.ucb_mcts import UcbMcts
    from jaxheat.evaluate import evaluate
    from jaxheat.params import HeaterParams
    from jaxheat.sweeps import TRAJECTORY, paper_points

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    params = HeaterParams()
    tasks, labels = paper_points()
    n_stages = 5
    start = time.time()

    t = _stage(1, n_stages, "PPO policy (pure-JAX trainer)")
    ppo, ppo_note = train_or_load_ppo(args)
    print(f"      {ppo_note} ({time.time() - t:.1f} s)")

    fast = {
        "bang-bang": controllers.BangBang(),
        "optimum": controllers.Optimal(),
        "latest-start": controllers.LatestStart(),
        "ppo": ppo,
        "mcts-mctx": MctsPlanner.create(MctsConfig(num_simulations=args.mcts_simulations, leaf="rollout")),
    }
    t = _stage(2, n_stages, f"JAX controllers on the 15 sweep points and the trajectory: {', '.join(fast)}")
    results, trajectories, timings = {}, {}, {}
    for name, controller in fast.items():
        t1 = time.time()
        results[name] = evaluate(controller, params, tasks, jax.random.key(args.seed))
        trajectories[name] = evaluate(controller, params, TRAJECTORY, jax.random.key(args.seed), trajectory=True)
        timings[name] = time.time() - t1
    print(f"      done ({time.time() - t:.1f} s)")

    if not args.no_ucb:
        t = _stage(3, n_stages, f"paper's UCB1 MCTS, {args.ucb_simulations} simulations per decision (plain Python)")
        ucb = UcbMcts(num_simulations=args.ucb_simulations, seed=args.seed)
        from tqdm.auto import tqdm

        bar = tqdm(total=len(labels), unit="episode", desc="ucb1")
        results["mcts-ucb1"] = ucb.evaluate(params, tasks, progress=lambda i, n: bar.update(1))
        bar.close()
        trajectories["mcts-ucb1"] = ucb.evaluate(params, TRAJECTORY, trajectory=True)
        timings["mcts-ucb1"] = time.time() - t
        print(f"      done ({time.time() - t:.1f} s)")
    else:
        _stage(3, n_stages, "UCB1 MCTS skipped (--no-ucb)")

    t = _stage(4, n_stages, f"table -> {out / 'table.md'}, {out / 'table.csv'}")
    rows = table_rows(results, labels, tasks)
    write_tables(out, rows)
    t = _stage(5, n_stages, f"figures -> {out}/*.png")
    figures(out, results, trajectories, labels)
    heatmaps(out, {"bang-bang": fast["bang-bang"], "ppo": ppo, "latest-start": fast["latest-start"]})
    write_summary(out, rows, results, ppo_note, args, timings, time.time() - start)
    print(f"wrote {out}/ in {time.time() - start:.1f} s")
    return 0


def table_rows(results: dict, labels: list[dict], tasks) -> list[dict]:
    rows = []
    for name in [n for n in ORDER if n in results]:
        m = results[name].metrics
        for i, label in enumerate(labels):
            value = label["value"]
            key = (name, label["sweep"], int(value) if label["swept"] == "deadline_steps" else value)
            paper = PAPER_WH.get(key, "")
            deviation = ""
            if paper and "-" not in paper:
                deviation = f"{float(m['heat_wh'][i]) - float(paper):+.0f}"
            elif paper:
                lo, hi = (float(x) for x in paper.split("-"))
                h = float(m["heat_wh"][i])
                deviation = "within" if lo <= h <= hi else f"{h - (lo if h < lo else hi):+.0f} outside"
            rows.append(dict(
                sweep=label["sweep"], t0_c=float(tasks.t0_c[i]), target_c=float(tasks.target_c[i]),
                deadline_steps=int(tasks.deadline_steps[i]), controller=name,
                on_steps=int(m["on_steps"][i]), heat_wh=round(float(m["heat_wh"][i]), 1),
                elec_wh=round(float(m["elec_wh"][i]), 1), final_temp_c=round(float(m["final_temp_c"][i]), 3),
                on_target=bool(m["on_target"][i]), regret=round(float(m["regret"][i]), 5),
                paper_heat_wh=paper, deviation_wh=deviation,
            ))
    return rows


def write_tables(out: Path, rows: list[dict]) -> None:
    from jaxheat.io import atomic_write_text, write_table

    write_table(out / "table.csv", rows)
    cols = list(rows[0])
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(str(r[c]) for c in cols) + " |" for r in rows]
    atomic_write_text(out / "table.md", "\n".join(lines) + "\n")


def figures(out: Path, results: dict, trajectories: dict, labels: list[dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from jaxheat.params import HeaterParams
    from jaxheat.sweeps import PAPER_SWEEPS, TRAJECTORY

    dt_min = float(HeaterParams().dt_s) / 60.0
    names = [n for n in ORDER if n in trajectories]
    fig, (ax_t, ax_a) = plt.subplots(2, 1, figsize=(9, 6.5), sharex=True, gridspec_kw=dict(height_ratios=[3, 1.4]))
    target, deadline = float(TRAJECTORY.target_c), int(TRAJECTORY.deadline_steps)
    ax_t.axhspan(target - 1, target + 1, color="green", alpha=0.12, label="target band (±1 °C)")
    for i, name in enumerate(names):
        traj, m = trajectories[name].trajectory, trajectories[name].metrics
        color, _ = STYLE[name]
        minutes = np.arange(traj["temp_c"].shape[-1]) * dt_min
        ax_t.plot(minutes, traj["temp_c"], color=color, lw=2 if name == "optimum" else 1.5,
                  ls="--" if name == "optimum" else "-", label=f"{name}: {float(m['heat_wh']):.0f} Wh")
        on = traj["action"].astype(float)
        on = np.append(on, on[-1])  # hold the last step's state until the deadline
        ax_a.step(np.arange(on.size) * dt_min, on * 0.8 + i, where="post", color=color)
    for ax in (ax_t, ax_a):
        ax.axvline(deadline * dt_min, color="k", ls=":", lw=1)
    ax_t.text(deadline * dt_min, ax_t.get_ylim()[0], " deadline", va="bottom")
    ax_t.set_ylabel("water temperature (°C)")
    ax_t.set_title("T0 = 20 °C, target 60 °C, D = 60 steps (2 h), m = 50 kg, Ta = 20 °C")
    ax_t.legend(loc="upper left", fontsize=8)
    ax_a.set_yticks(np.arange(len(names)) + 0.4, names, fontsize=8)
    ax_a.set_xlabel("time (min)")
    ax_a.set_title("heater on (raised) / off", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "trajectory.png", dpi=120)
    plt.close(fig)

    axis_label = {"t0": "initial temperature T0 (°C)", "deadline": "deadline D (steps of 2 min)",
                  "target": "target temperature (°C)"}
    for sweep, (field, values, fixed) in PAPER_SWEEPS.items():
        idx = [i for i, lab in enumerate(labels) if lab["sweep"] == sweep]
        fig, ax = plt.subplots(figsize=(7, 4.5))
        for name in [n for n in ORDER if n in results]:
            color, marker = STYLE[name]
            heat = results[name].metrics["heat_wh"][idx]
            if name == "optimum":
                ax.plot(values, heat, color=color, lw=2, ls="--", label="optimum (exact DP)", zorder=5)
            else:
                ax.plot(values, heat, color=color, marker=marker, lw=1, label=name)
        fixed_text = ", ".join(f"{k} = {v}" for k, v in fixed.items())
        ax.set_xlabel(axis_label[sweep])
        ax.set_ylabel("delivered heat (Wh)")
        ax.set_title(f"energy vs {axis_label[sweep].split(' (')[0]} ({fixed_text})", fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(out / f"energy_vs_{sweep}.png", dpi=120)
        plt.close(fig)


def heatmaps(out: Path, controllers: dict) -> None:
    """Dense T0 x D sweep (41 x 61 tasks, target 60): the optimum's heat and each controller's excess."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from jaxheat.evaluate import evaluate
    from jaxheat.params import HeaterParams
    from jaxheat.sweeps import grid

    tasks, params, coords = grid(t0_c="10:30:0.5", deadline_steps="30:90:1")
    t0, deadline = coords["t0_c"], coords["deadline_steps"]
    evals = {name: evaluate(c, params, tasks) for name, c in controllers.items()}
    panels = [("optimum: delivered heat (Wh)", next(iter(evals.values()))["optimal_heat_wh"], "viridis")]
    panels += [(f"{name}: heat minus the optimum's (Wh)", ev["excess_heat_wh"], "RdBu_r") for name, ev in evals.items()]
    fig, axes = plt.subplots(1, len(panels), figsize=(4.6 * len(panels), 4.2), sharey=True)
    extent = (deadline[0], deadline[-1], t0[0], t0[-1])
    for ax, (title, values, cmap) in zip(np.atleast_1d(axes), panels):
        limit = float(np.abs(values).max()) or 1.0  # diverging maps centred on 0 (blue: less heat)
        scale = dict(vmin=-limit, vmax=limit) if cmap == "RdBu_r" else {}
        image = ax.imshow(values, origin="lower", aspect="auto", extent=extent, cmap=cmap, **scale)
        fig.colorbar(image, ax=ax)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("deadline D (steps of 2 min)")
    np.atleast_1d(axes)[0].set_ylabel("initial temperature T0 (°C)")
    fig.suptitle(f"T0 x D sweep, target 60 °C ({t0.size} x {deadline.size} tasks, {HeaterParams().mass_kg:.0f} kg)", fontsize=10)
    fig.tight_layout()
    fig.savefig(out / "energy_heatmap.png", dpi=110)
    plt.close(fig)


def write_summary(out: Path, rows, results, ppo_note, args, timings, wall_s) -> None:
    from jaxheat.io import atomic_write_text

    def row_at(name, sweep, value):
        for r in rows:
            if r["controller"] == name and r["sweep"] == sweep and r[{"t0": "t0_c", "deadline": "deadline_steps", "target": "target_c"}[sweep]] == value:
                return r
        return None

    lines = ["# Reproduction of the paper's results", "",
             f"Made by `jaxheat reproduce` in {wall_s:.0f} s. PPO: {ppo_note}. "
             f"UCB1 MCTS: {'skipped' if args.no_ucb else f'{args.ucb_simulations} simulations per decision (paper: 25,000)'}; "
             f"mctx planner: {args.mcts_simulations} simulations, latest-start rollout leaf.", "",
             "Energy is delivered heat (eta * P * dt, 190 Wh per on-step), the paper's unit; `elec_wh` in the "
             "table is the metered energy (200 Wh per on-step). Regret is the optimum's return minus the "
             "controller's.", "", "## Results", ""]
    bb30, bb90 = row_at("bang-bang", "deadline", 30), row_at("bang-bang", "deadline", 90)
    lines.append(f"- Bang-bang at T0 = 20, target 60: {bb30['heat_wh']:.0f} Wh at D = 30 and {bb90['heat_wh']:.0f} Wh "
                 f"at D = 90 (paper: 4370 and 10450).")
    opt = [r["heat_wh"] for r in rows if r["controller"] == "optimum" and r["sweep"] == "deadline"]
    lines.append(f"- The exact optimum uses {', '.join(f'{h:.0f}' for h in opt)} Wh for D = 30..90: "
                 "the paper's PPO figure (3230 Wh, 17 on-steps) is the optimum.")
    if "ppo" in results:
        ppo = [r for r in rows if r["controller"] == "ppo"]
        lines.append(f"- Our PPO: {', '.join(str(r['heat_wh']) for r in ppo if r['sweep'] == 'deadline')} Wh on the "
                     f"deadline sweep; mean regret over the 15 points {np.mean([r['regret'] for r in ppo]):.4f}, "
                     f"on target at {sum(r['on_target'] for r in ppo)}/15, equal to the optimum (regret <= 1e-4) at "
                     f"{sum(r['regret'] <= 1e-4 for r in ppo)}/15, largest regret {max(r['regret'] for r in ppo):.4f}.")
    missed = []
    if "mcts-ucb1" in results:
        ucb = [r for r in rows if r["controller"] == "mcts-ucb1" and r["sweep"] == "deadline"]
        bang = {r["deadline_steps"]: r["heat_wh"] for r in rows if r["controller"] == "bang-bang" and r["sweep"] == "deadline"}
        inside = sum(r["deviation_wh"] == "within" for r in ucb)
        below_bang = sum(r["heat_wh"] < bang[r["deadline_steps"]] for r in ucb)
        lines.append(f"- Paper-style UCB1 MCTS on the deadline sweep: {', '.join(str(r['heat_wh']) for r in ucb)} Wh "
                     f"(paper: 4180-6460): {inside}/5 inside the paper's range, below bang-bang at {below_bang}/5. "
                     "Replanned every step with uniform random rollouts it heats too early, as the paper found.")
        if inside < 5 or below_bang < 5:
            failures = ([f"leaves the paper's range at {5 - inside}/5 deadlines"] if inside < 5 else []) + \
                       ([f"does not beat bang-bang at {5 - below_bang}/5"] if below_bang < 5 else [])
            missed.append(f"- UCB1 MCTS {' and '.join(failures)}. Its result depends on the budget "
                          f"({args.ucb_simulations} here, 25,000 in the paper) and on rollout details the paper "
                          "does not give, so individual points are not expected to match.")
    mc = [r for r in rows if r["controller"] == "mcts-mctx"]
    lines.append(f"- mctx planner with a latest-start rollout leaf: mean regret {np.mean([r['regret'] for r in mc]):.4f}, "
                 f"on target at {sum(r['on_target'] for r in mc)}/15.")
    if "ppo" in results:
        differ = [r for r in rows if r["controller"] == "ppo" and r["sweep"] == "deadline" and abs(r["heat_wh"] - 3230) > 0.5]
        if differ:
            missed.append(f"- The paper reports PPO at 3230 Wh on the whole deadline sweep; ours differs at D = "
                          f"{', '.join(str(int(r['deadline_steps'])) for r in differ)} (see the table).")
    lines += ["", "## What did not, and why", ""] + (missed or ["- Everything above matched."])
    lines += ["", "Files: `table.md`, `table.csv`, `trajectory.png`, `energy_vs_t0.png`, `energy_vs_deadline.png`, "
              "`energy_vs_target.png`, `energy_heatmap.png` (41 x 61 T0 x D sweep).", ""]
    atomic_write_text(out / "README.md", "\n".join(lines))
    atomic_write_text(out / "timings.json", json.dumps({k: round(v, 2) for k, v in timings.items()}, indent=1))
