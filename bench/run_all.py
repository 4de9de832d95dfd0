"""Run every benchmark and write their output, with the commands and the machine, to bench/RESULTS.md.

    python bench/run_all.py        (or: make bench)

Numbers are from one run of each script on this machine; ratios are measured within one run.
"""

import datetime
import os
import platform
import subprocess
import sys
from pathlib import Path

BENCHES = [
    ["bench/env_throughput.py"],
    ["bench/evaluator.py"],
    ["bench/mcts_speed.py"],
    ["bench/ppo_vs_sb3.py", "--sb3-steps", "10000"],
    ["bench/ppo_features.py"],
    ["bench/any_tank.py"],
    ["bench/tariff.py"],
    ["bench/daily.py"],
    ["bench/validate_ochre.py"],
    ["bench/plant_speed.py"],
    ["bench/stratified_daily.py"],
    ["bench/fleet.py"],
    ["bench/forecasters.py"],
    ["bench/weeks.py", "--runs-dir", "runs/bench"],
    ["bench/mpc_margin.py"],
    ["bench/home.py", "--runs-dir", "runs/bench"],
]


def main():
    root = Path(__file__).resolve().parent.parent
    import jax

    lines = [
        "# Benchmark results",
        "",
        f"Written by `python bench/run_all.py` on {datetime.date.today()}: {platform.machine()}, "
        f"{os.cpu_count()} CPUs, {jax.devices()[0].platform}, jax {jax.__version__}, Python {platform.python_version()}.",
        "Each section is one script's output, under the command that produced it.",
        "",
    ]
    for argv in BENCHES:
        command = "python " + " ".join(argv)
        print(f"running {command}", flush=True)
        proc = subprocess.run([sys.executable, *argv], cwd=root, capture_output=True, text=True)
        output = proc.stdout.strip() or "(no output)"
        if proc.returncode:
            output += f"\n\nexit status {proc.returncode}:\n" + proc.stderr.strip()[-2000:]
        lines += [f"## `{command}`", "", output, ""]
        print(output, flush=True)
    notes = root / "bench" / "NOTES.md"
    if notes.exists():
        lines += [notes.read_text().strip(), ""]
    tmp = root / "bench" / ".RESULTS.md.tmp"
    tmp.write_text("\n".join(lines))
    os.replace(tmp, root / "bench" / "RESULTS.md")
    print("wrote bench/RESULTS.md")


if __name__ == "__main__":
    main()
