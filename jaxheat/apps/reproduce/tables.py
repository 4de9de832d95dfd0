"""The reproduction's table: one row per (controller, sweep point), beside the paper's figure."""

from __future__ import annotations

from pathlib import Path

from jaxheat.apps.reproduce.paper import ORDER, PAPER_WH
from jaxheat.core.io import write_table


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
            rows.append(
                dict(
                    sweep=label["sweep"],
                    t0_c=float(tasks.t0_c[i]),
                    target_c=float(tasks.target_c[i]),
                    deadline_steps=int(tasks.deadline_steps[i]),
                    controller=name,
                    on_steps=int(m["on_steps"][i]),
                    heat_wh=round(float(m["heat_wh"][i]), 1),
                    elec_wh=round(float(m["elec_wh"][i]), 1),
                    final_temp_c=round(float(m["final_temp_c"][i]), 3),
                    on_target=bool(m["on_target"][i]),
                    regret=round(float(m["regret"][i]), 5),
                    paper_heat_wh=paper,
                    deviation_wh=deviation,
                )
            )
    return rows


def write_tables(out: Path, rows: list[dict]) -> None:
    write_table(out / "table.csv", rows)
    write_table(out / "table.md", rows)
