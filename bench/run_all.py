"""Run the benchmarks and write their output, with the commands and the machine, to bench/RESULTS.md.

    python bench/run_all.py                 (or: make bench) every benchmark
    python bench/run_all.py --only NAME     only the named ones (a script's name without .py,
                                            repeatable); the other sections stay as they were

Each section is one script's output under the command that produced it, stamped with the day
it ran and the commit it ran on (``+ changes``: the working tree differed from it). Numbers
are from one run of each script on this machine; ratios are measured within one run.
"""

import argparse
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
    ["bench/tariff.py", "--runs-dir", "runs/bench"],
    ["bench/daily.py"],
    ["bench/validate_ochre.py"],
    ["bench/plant_speed.py"],
    ["bench/stratified_daily.py"],
    ["bench/fleet.py"],
    ["bench/forecasters.py"],
    ["bench/weeks.py", "--runs-dir", "runs/bench"],
    ["bench/mpc_margin.py"],
    ["bench/home.py", "--runs-dir", "runs/bench"],
    ["bench/causal_speed.py"],
    ["bench/causal_settings.py"],
    ["bench/causal_weeks.py"],
    ["bench/causal_home.py"],
    ["bench/causal_home_sets.py"],
    ["bench/chance_mcts.py"],
    ["bench/versus_commit.py", "--case", "mcts"],
    ["bench/versus_commit.py", "--case", "rollout"],
]
SECTION = "## `python "
NOTES_HEADER = "## Notes (hand-written"


def name_of(argv: list[str]) -> str:
    return Path(argv[0]).stem


def command_of(argv: list[str]) -> str:
    return "python " + " ".join(argv)


def read_sections(text: str) -> dict[str, str]:
    """The sections of a RESULTS.md by command (the lines under each ``## `python ...``` header)."""
    sections, command, body = {}, None, []
    for line in text.splitlines():
        if line.startswith(SECTION) or line.startswith(NOTES_HEADER):
            if command is not None:
                sections[command] = "\n".join(body).strip()
            command, body = (line[len("## `") :].rstrip("`") if line.startswith(SECTION) else None), []
        elif command is not None:
            body.append(line)
    if command is not None:
        sections[command] = "\n".join(body).strip()
    return sections


def stamp(root: Path, jax_version: str) -> str:
    def git(*args) -> str:
        return subprocess.run(["git", *args], cwd=root, capture_output=True, text=True).stdout.strip()

    commit = git("rev-parse", "--short", "HEAD") or "unknown"
    dirty = " + changes" if git("status", "--porcelain", "--untracked-files=no") else ""
    return (
        f"_Run on {datetime.date.today()} at commit {commit}{dirty}: {platform.machine()}, {os.cpu_count()} CPUs, "
        f"jax {jax_version}, Python {platform.python_version()}._"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--only", action="append", default=[], metavar="NAME", help="a benchmark's script name")
    args = parser.parse_args(argv)
    names = [name_of(b) for b in BENCHES]
    unknown = sorted(set(args.only) - set(names))
    if unknown:
        parser.error(f"--only: no benchmark named {', '.join(unknown)}; choose from {', '.join(names)}")
    root = Path(__file__).resolve().parent.parent
    results = root / "bench" / "RESULTS.md"
    old = read_sections(results.read_text()) if results.exists() else {}
    import jax

    line = stamp(root, jax.__version__)
    lines = [
        "# Benchmark results",
        "",
        "Written by `python bench/run_all.py` (`--only NAME` reruns one section). Each section is one script's "
        "output, under the command that produced it and the day and commit it ran on.",
        "",
    ]
    for argv in BENCHES:
        command = command_of(argv)
        if args.only and name_of(argv) not in args.only:
            if command in old:
                lines += [f"## `{command}`", "", old[command], ""]
            continue
        print(f"running {command}", flush=True)
        proc = subprocess.run([sys.executable, *argv], cwd=root, capture_output=True, text=True)
        output = proc.stdout.strip() or "(no output)"
        if proc.returncode:
            output += f"\n\nexit status {proc.returncode}:\n" + proc.stderr.strip()[-2000:]
        lines += [f"## `{command}`", "", line, "", output, ""]
        print(output, flush=True)
    notes = root / "bench" / "NOTES.md"
    if notes.exists():
        lines += [notes.read_text().strip(), ""]
    tmp = root / "bench" / ".RESULTS.md.tmp"
    tmp.write_text("\n".join(lines))
    os.replace(tmp, results)
    print(f"wrote {results}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
