"""The peak memory a home adds to a fleet run, as `jaxheat fleet` runs it (FLEET_BYTES_PER_HOME).

    python bench/fleet_memory.py [--homes 20000 200000] [--days 2]

Runs `jaxheat fleet --controllers coordinated` for each fleet size in a fresh process and
prints its peak RSS (VmHWM, Linux) and the slope between the sizes: the bytes a home adds.
`jaxheat.apps.fleet_cli.FLEET_BYTES_PER_HOME` is that slope with a margin of 2x; the fleet's
up-front check refuses work that would not fit with it.
"""

import argparse
import subprocess
import sys
import tempfile

from jaxheat.apps.fleet_cli import FLEET_BYTES_PER_HOME


def peak_rss_bytes(homes: int, days: int, out: str) -> float:
    code = (
        "import sys; from jaxheat.apps.cli import main; "
        f"code = main(['fleet', '--homes', '{homes}', '--days', '{days}', '--controllers', 'coordinated', "
        f"'--no-progress', '--out', {out!r}]); "
        "hwm = [l for l in open('/proc/self/status') if l.startswith('VmHWM')][0]; "
        "print('peak', hwm.split()[1]); sys.exit(code)"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    if done.returncode:
        raise SystemExit(f"jaxheat fleet failed:\n{done.stdout}{done.stderr}")
    return int(done.stdout.split("peak")[-1].split()[0]) * 1024.0


def run(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--homes", type=int, nargs=2, default=[20_000, 200_000])
    parser.add_argument("--days", type=int, default=2)
    args = parser.parse_args(argv)
    peaks = {}
    with tempfile.TemporaryDirectory() as tmp:
        for homes in sorted(args.homes):
            peaks[homes] = peak_rss_bytes(homes, args.days, f"{tmp}/fleet-{homes}")
            print(f"{homes:>9,} homes, {args.days} days: peak RSS {peaks[homes] / 1e6:8.1f} MB")
    small, large = sorted(peaks)
    slope = (peaks[large] - peaks[small]) / (large - small)
    print(
        f"a home adds {slope:,.0f} bytes; FLEET_BYTES_PER_HOME is {FLEET_BYTES_PER_HOME:,} "
        f"({'covers it' if FLEET_BYTES_PER_HOME >= slope else 'TOO LOW'})"
    )
    return 0 if FLEET_BYTES_PER_HOME >= slope else 1


if __name__ == "__main__":
    raise SystemExit(run())
