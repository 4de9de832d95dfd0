"""Identification of a long log: a million samples parsed and fitted, as `jaxheat identify` runs it.

    python bench/identify_speed.py [--rows 1000000]

Writes a logger-style CSV (ISO timestamps with +-1 s jitter, `;` with decimal commas,
0.3 degC noise, 0.5 degC steps, 5% missing rows) of a thermostat on a 150 L, 3 kW tank
(jaxheat.episode.reference.thermostat_log), then times `jaxheat identify` on it: reading and
fitting together. Target (issue "Hardening, round two"): 1M rows in under 60 s. Prints
the fitted constants against the truth too.
"""

import argparse
import datetime
import tempfile
import time
from pathlib import Path

import numpy as np

from jaxheat.apps.cli import main
from jaxheat.core.params import HeaterParams
from jaxheat.episode.reference import thermostat_log

TANK = dict(mass_kg=150.0, h_w_per_m2_k=20.0 / 1.5, power_on_w=3000.0, ambient_c=18.0, eta=0.95)


def write_log(path: Path, rows: int) -> None:
    log = thermostat_log(TANK, steps=rows, seed=1)
    rng = np.random.default_rng(2)
    start = datetime.datetime(2026, 1, 1)
    seconds = np.arange(rows) * 120.0 + rng.uniform(-1, 1, rows)
    stamps = [(start + datetime.timedelta(seconds=float(s))).isoformat(timespec="seconds") for s in seconds]
    temp = np.char.replace(np.char.mod("%.1f", log["temp_c"]), ".", ",")
    relay = np.char.mod("%.0f", log["relay"])
    temp[np.isnan(log["temp_c"])] = ""
    relay[np.isnan(log["relay"])] = ""
    with path.open("w") as fh:
        fh.write("Timestamp;Temp_C;Relay\n")
        fh.writelines(f"{a};{b};{c}\n" for a, b, c in zip(stamps, temp, relay))


def run(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rows", type=int, default=1_000_000)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "log.csv"
        write_log(path, args.rows)
        print(f"wrote {args.rows:,} rows ({path.stat().st_size / 1e6:.1f} MB)")
        t0 = time.perf_counter()
        code = main(
            ["identify", str(path), "--ambient-c", "18", "--power-w", "3000", "--out", str(Path(tmp) / "tank.json")]
        )
        seconds = time.perf_counter() - t0
    truth = HeaterParams(**TANK)
    print(f"true loss_factor {float(truth.loss_factor):.6g}, heat_rise_c {float(truth.heat_rise_c):.6g}")
    print(
        f"jaxheat identify on {args.rows:,} rows: {seconds:.1f} s (target < 60 s: {'met' if seconds < 60 else 'NOT met'})"
    )
    return code


if __name__ == "__main__":
    raise SystemExit(run())
