"""The reproduction's README: what matched the paper and what did not, from the data."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from jaxheat.apps.reproduce.paper import BANG_BANG_WH, PPO_WH, UCB_RANGE_WH, UCB_SIMULATIONS
from jaxheat.core.io import atomic_write_text


def stage(i: int, n: int, text: str) -> float:
    """Print ``[i/n] text`` (a pipeline stage starting) and return the time it starts."""
    print(f"[{i}/{n}] {text}", flush=True)
    return time.time()


def write_summary(out: Path, rows, results, ppo_note, args, timings, wall_s, figures: list[str]) -> None:
    def row_at(name, sweep, value):
        for r in rows:
            if (
                r["controller"] == name
                and r["sweep"] == sweep
                and r[{"t0": "t0_c", "deadline": "deadline_steps", "target": "target_c"}[sweep]] == value
            ):
                return r
        return None

    lines = [
        "# Reproduction of the paper's results",
        "",
        f"Made by `jaxheat reproduce` in {wall_s:.0f} s after its PPO stage (the demo's own total, printed as it "
        f"ends, includes that stage). PPO: {ppo_note}. "
        f"UCB1 MCTS: {'skipped' if args.no_ucb else f'{args.ucb_simulations} simulations per decision (paper: {UCB_SIMULATIONS:,})'}; "
        f"mctx planner: {args.mcts_simulations} simulations, latest-start rollout leaf.",
        "",
        "Energy is delivered heat (eta * P * dt, 190 Wh per on-step), the paper's unit; `elec_wh` in the "
        "table is the metered energy (200 Wh per on-step). Regret is the optimum's return minus the "
        "controller's.",
        "",
        "## Results",
        "",
    ]
    bb30, bb90 = row_at("bang-bang", "deadline", 30), row_at("bang-bang", "deadline", 90)
    lines.append(
        f"- Bang-bang at T0 = 20, target 60: {bb30['heat_wh']:.0f} Wh at D = 30 and {bb90['heat_wh']:.0f} Wh "
        f"at D = 90 (paper: {BANG_BANG_WH[30]:.0f} and {BANG_BANG_WH[90]:.0f})."
    )
    opt = [r["heat_wh"] for r in rows if r["controller"] == "optimum" and r["sweep"] == "deadline"]
    lines.append(
        f"- The exact optimum uses {', '.join(f'{h:.0f}' for h in opt)} Wh for D = 30..90: "
        f"the paper's PPO figure ({PPO_WH:.0f} Wh) is the optimum."
    )
    if "ppo" in results:
        ppo = [r for r in rows if r["controller"] == "ppo"]
        lines.append(
            f"- Our PPO: {', '.join(str(r['heat_wh']) for r in ppo if r['sweep'] == 'deadline')} Wh on the "
            f"deadline sweep; mean regret over the 15 points {np.mean([r['regret'] for r in ppo]):.4f}, "
            f"on target at {sum(r['on_target'] for r in ppo)}/15, equal to the optimum (regret <= 1e-4) at "
            f"{sum(r['regret'] <= 1e-4 for r in ppo)}/15, largest regret {max(r['regret'] for r in ppo):.4f}."
        )
    missed = []
    if "mcts-ucb1" in results:
        ucb = [r for r in rows if r["controller"] == "mcts-ucb1" and r["sweep"] == "deadline"]
        bang = {
            r["deadline_steps"]: r["heat_wh"]
            for r in rows
            if r["controller"] == "bang-bang" and r["sweep"] == "deadline"
        }
        inside = sum(r["deviation_wh"] == "within" for r in ucb)
        below_bang = sum(r["heat_wh"] < bang[r["deadline_steps"]] for r in ucb)
        lines.append(
            f"- Paper-style UCB1 MCTS on the deadline sweep: {', '.join(str(r['heat_wh']) for r in ucb)} Wh "
            f"(paper: {UCB_RANGE_WH[0]:.0f}-{UCB_RANGE_WH[1]:.0f}): {inside}/5 inside the paper's range, below bang-bang at {below_bang}/5. "
            "Replanned every step with uniform random rollouts it heats too early, as the paper found."
        )
        if inside < 5 or below_bang < 5:
            failures = ([f"leaves the paper's range at {5 - inside}/5 deadlines"] if inside < 5 else []) + (
                [f"does not beat bang-bang at {5 - below_bang}/5"] if below_bang < 5 else []
            )
            missed.append(
                f"- UCB1 MCTS {' and '.join(failures)}. Its result depends on the budget "
                f"({args.ucb_simulations} here, {UCB_SIMULATIONS:,} in the paper) and on rollout details the paper "
                "does not give, so individual points are not expected to match."
            )
    mc = [r for r in rows if r["controller"] == "mcts-mctx"]
    lines.append(
        f"- mctx planner with a latest-start rollout leaf: mean regret {np.mean([r['regret'] for r in mc]):.4f}, "
        f"on target at {sum(r['on_target'] for r in mc)}/15."
    )
    if "ppo" in results:
        differ = [
            r
            for r in rows
            if r["controller"] == "ppo" and r["sweep"] == "deadline" and abs(r["heat_wh"] - PPO_WH) > 0.5
        ]
        if differ:
            missed.append(
                f"- The paper reports PPO at {PPO_WH:.0f} Wh on the whole deadline sweep; ours differs at D = "
                f"{', '.join(str(int(r['deadline_steps'])) for r in differ)} (see the table)."
            )
    lines += ["", "## What did not, and why", ""] + (missed or ["- Everything above matched."])
    lines += [
        "",
        f"Files: `table.md`, `table.csv` and {len(figures)} figures: "
        + ", ".join(f"`{name}`" for name in figures)
        + ". On the sweeps a hollow marker is an episode that missed the target; the deadline sweep also "
        "shows the paper's own values. The heat map (41 x 61 T0 x D tasks) gives each controller's regret, "
        "with missed targets hatched.",
        "",
    ]
    atomic_write_text(out / "README.md", "\n".join(lines))
    atomic_write_text(out / "timings.json", json.dumps({k: round(v, 2) for k, v in timings.items()}, indent=1))
