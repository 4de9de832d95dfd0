"""The peak memory of `jaxheat identify` on long logs: a year of 10-second logging is 3.2M rows.

    python bench/identify_memory.py [--rows 100000 3000000]

Writes a thermostat log of a 150 L, 3 kW tank sampled every 10 s (time_s, temp_c, relay;
0.3 degC noise, 0.5 degC steps, 5% missing rows; jaxheat.episode.reference.thermostat_log)
for each row count, runs `jaxheat identify` on it in a fresh process (JAX included, as a
user runs it) and prints that process's peak RSS (VmHWM, Linux). Targets (issue "Safety first"): at most
1 GB on 3 million rows, and at most 100 bytes a row of growth over the 100,000-row log.
"""

import argparse
import tempfile
from pathlib import Path

import numpy as np
from common import peak_rss_of_command

from jaxheat.episode.reference import thermostat_log

TANK = dict(mass_kg=150.0, h_w_per_m2_k=20.0 / 1.5, power_on_w=3000.0, ambient_c=18.0, eta=0.95, dt_s=10.0)
LIMIT_BYTES, GROWTH_BYTES_PER_ROW = 1e9, 100.0


def write_log(path: Path, rows: int) -> None:
    log = thermostat_log(TANK, steps=rows, seed=1)
    temp = np.char.mod("%.1f", log["temp_c"])
    relay = np.char.mod("%.0f", log["relay"])
    temp[np.isnan(log["temp_c"])] = ""
    relay[np.isnan(log["relay"])] = ""
    times = np.char.mod("%d", np.arange(rows) * 10)
    with path.open("w") as fh:
        fh.write("time_s,temp_c,relay\n")
        for start in range(0, rows, 100_000):
            end = min(start + 100_000, rows)
            fh.writelines(f"{a},{b},{c}\n" for a, b, c in zip(times[start:end], temp[start:end], relay[start:end]))


def run(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rows", type=int, nargs="+", default=[100_000, 3_000_000])
    args = parser.parse_args(argv)
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for rows in sorted(args.rows):
            path = Path(tmp) / f"log-{rows}.csv"
            write_log(path, rows)
            out = str(Path(tmp) / "tank.json")
            argv = ["identify", str(path), "--ambient-c", "18", "--power-w", "3000", "--no-progress", "--out", out]
            peak, seconds = peak_rss_of_command(argv)
            results[rows] = peak
            print(
                f"{rows:>10,} rows ({path.stat().st_size / 1e6:6.1f} MB): peak RSS {peak / 1e6:7.1f} MB, {seconds:.1f} s"
            )
            path.unlink()
    small, large = min(results), max(results)
    status = 0
    if large >= 3_000_000:
        met = results[large] <= LIMIT_BYTES
        status |= not met
        print(
            f"peak on {large:,} rows: {results[large] / 1e6:.0f} MB (target <= 1000 MB: {'met' if met else 'NOT met'})"
        )
    if large > small:
        growth = (results[large] - results[small]) / (large - small)
        met = growth <= GROWTH_BYTES_PER_ROW
        status |= not met
        print(
            f"growth over the {small:,}-row log: {growth:.0f} bytes a row (target <= 100: {'met' if met else 'NOT met'})"
        )
    return status


if __name__ == "__main__":
    raise SystemExit(run())
