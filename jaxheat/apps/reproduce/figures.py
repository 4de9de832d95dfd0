"""The reproduction's figures: a trajectory, the three sweeps and the T0 x D heat map."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from jaxheat.apps.reproduce.paper import BANG_BANG_WH, ORDER, PPO_WH, UCB_RANGE_WH  # noqa: E402
from jaxheat.core.params import HeaterParams  # noqa: E402
from jaxheat.evaluation.evaluator import evaluate  # noqa: E402
from jaxheat.evaluation.sweeps import PAPER_SWEEPS, TRAJECTORY, grid  # noqa: E402

STYLE = {
    "bang-bang": ("tab:red", "o"),
    "mcts-ucb1": ("tab:orange", "s"),
    "mcts-mctx": ("tab:purple", "D"),
    "latest-start": ("tab:gray", "v"),
    "ppo": ("tab:blue", "^"),
    "optimum": ("black", None),
}


FIELD_TEXT = {"t0_c": ("T0", "°C"), "target_c": ("target", "°C"), "deadline_steps": ("D", "steps")}


def fixed_text(fixed: dict, dt_s: float) -> str:
    """``{"t0_c": 20, "deadline_steps": 60}`` -> ``T0 = 20 °C, D = 60 steps (120 min)``."""
    parts = []
    for name, value in fixed.items():
        label, unit = FIELD_TEXT[name]
        text = f"{label} = {value:g} {unit}"
        if name == "deadline_steps":
            text += f" ({value * dt_s / 60:g} min)"
        parts.append(text)
    return ", ".join(parts)


def _paper_overlay(ax, values) -> None:
    """The paper's own deadline-sweep values: bang-bang at D = 30 and 90, PPO, the MCTS range."""
    ax.scatter(
        list(BANG_BANG_WH),
        list(BANG_BANG_WH.values()),
        marker="*",
        s=160,
        color="tab:red",
        edgecolor="k",
        zorder=6,
        label="paper: bang-bang",
    )
    ax.plot(values, [PPO_WH] * len(values), ls=":", color="tab:blue", lw=2, label="paper: PPO")
    ax.fill_between(values, *UCB_RANGE_WH, color="tab:orange", alpha=0.12, label="paper: MCTS (range)")


def figures(out: Path, results: dict, trajectories: dict, labels: list[dict]) -> list[str]:
    """Write the trajectory and the three sweep figures; return their file names.

    On the sweeps a hollow marker is an episode that missed the target band (it may use
    less heat than the optimum by not getting there)."""
    written = []
    dt_min = float(HeaterParams().dt_s) / 60.0
    names = [n for n in ORDER if n in trajectories]
    fig, (ax_t, ax_a) = plt.subplots(2, 1, figsize=(9, 6.5), sharex=True, gridspec_kw=dict(height_ratios=[3, 1.4]))
    target, deadline = float(TRAJECTORY.target_c), int(TRAJECTORY.deadline_steps)
    ax_t.axhspan(target - 1, target + 1, color="green", alpha=0.12, label="target band (±1 °C)")
    for i, name in enumerate(names):
        traj, m = trajectories[name].trajectory, trajectories[name].metrics
        color, _ = STYLE[name]
        minutes = np.arange(traj["temp_c"].shape[-1]) * dt_min
        ax_t.plot(
            minutes,
            traj["temp_c"],
            color=color,
            lw=2 if name == "optimum" else 1.5,
            ls="--" if name == "optimum" else "-",
            label=f"{name}: {float(m['heat_wh']):.0f} Wh",
        )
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
    written.append("trajectory.png")

    axis_label = {
        "t0": "initial temperature T0 (°C)",
        "deadline": "deadline D (steps of 2 min)",
        "target": "target temperature (°C)",
    }
    for sweep, (field, values, fixed) in PAPER_SWEEPS.items():
        idx = [i for i, lab in enumerate(labels) if lab["sweep"] == sweep]
        fig, ax = plt.subplots(figsize=(7, 4.5))
        for name in [n for n in ORDER if n in results]:
            color, marker = STYLE[name]
            heat = results[name].metrics["heat_wh"][idx]
            if name == "optimum":
                ax.plot(values, heat, color=color, lw=2, ls="--", label="optimum (exact DP)", zorder=5)
                continue
            hit = np.asarray(results[name].metrics["on_target"][idx], bool)
            ax.plot(values, heat, color=color, lw=1)
            ax.scatter(np.asarray(values)[hit], heat[hit], color=color, marker=marker, label=name, zorder=4)
            if (~hit).any():
                ax.scatter(
                    np.asarray(values)[~hit],
                    heat[~hit],
                    facecolors="none",
                    edgecolors=color,
                    marker=marker,
                    s=60,
                    lw=1.5,
                    zorder=4,
                    label=f"{name}: missed the target",
                )
        if sweep == "deadline":
            _paper_overlay(ax, values)
        ax.set_xlabel(axis_label[sweep])
        ax.set_ylabel("delivered heat (Wh)")
        ax.set_title(
            f"Energy vs {axis_label[sweep].split(' (')[0]} ({fixed_text(fixed, dt_min * 60)}); "
            "hollow: missed the target",
            fontsize=9,
        )
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=2)
        fig.tight_layout()
        fig.savefig(out / f"energy_vs_{sweep}.png", dpi=120)
        plt.close(fig)
        written.append(f"energy_vs_{sweep}.png")
    return written


def heatmaps(out: Path, controllers: dict) -> list[str]:
    """Dense T0 x D sweep (41 x 61 tasks, target 60): the optimum's heat, then each
    controller's regret (return below the optimum's, >= 0) with missed targets hatched."""
    tasks, params, coords = grid(t0_c="10:30:0.5", deadline_steps="30:90:1")
    t0, deadline = coords["t0_c"], coords["deadline_steps"]
    evals = {name: evaluate(c, params, tasks) for name, c in controllers.items()}
    panels = [("optimum: delivered heat (Wh)", next(iter(evals.values()))["optimal_heat_wh"], "viridis", None)]
    panels += [
        (f"{name}: regret (return below the optimum's)", np.maximum(ev["regret"], 0.0), "magma_r", ev["on_target"])
        for name, ev in evals.items()
    ]
    fig, axes = plt.subplots(1, len(panels), figsize=(4.6 * len(panels), 4.4), sharey=True)
    extent = (deadline[0], deadline[-1], t0[0], t0[-1])
    for ax, (title, values, cmap, on_target) in zip(np.atleast_1d(axes), panels):
        image = ax.imshow(
            values,
            origin="lower",
            aspect="auto",
            extent=extent,
            cmap=cmap,
            **({"vmin": 0.0} if on_target is not None else {}),
        )
        fig.colorbar(image, ax=ax)
        if on_target is not None and not np.all(on_target):
            ax.contourf(
                deadline, t0, (~np.asarray(on_target)).astype(float), levels=[0.5, 1.5], colors="none", hatches=["////"]
            )
            title += f"\nhatched: missed the target ({int(np.sum(~np.asarray(on_target)))} tasks)"
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("deadline D (steps of 2 min)")
    np.atleast_1d(axes)[0].set_ylabel("initial temperature T0 (°C)")
    fig.suptitle(
        f"T0 x D sweep, target 60 °C ({t0.size} x {deadline.size} tasks, {HeaterParams().mass_kg:.0f} kg tank)",
        fontsize=10,
    )
    fig.tight_layout()
    fig.savefig(out / "energy_heatmap.png", dpi=110)
    plt.close(fig)
    return ["energy_heatmap.png"]
