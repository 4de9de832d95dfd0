"""The peak memory a home adds to a fleet run, as `jaxheat fleet` runs it (FLEET_BYTES_PER_HOME).

    python bench/fleet_memory.py [--homes 20000 200000] [--days 2]

Runs `jaxheat fleet --controllers coordinated` for each fleet size in a fresh process and
prints its peak RSS (VmHWM, Linux) and the slope between the sizes: the bytes a home adds.
`jaxheat.apps.fleet_cli.FLEET_BYTES_PER_HOME` is that slope with a margin of 2x; the fleet's
up-front check refuses work that would not fit with it.
"""

import argparse
import tempfile

from common import peak_rss_of_command

from jaxheat.apps.fleet_cli import FLEET_BYTES_PER_HOME


def run(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--homes", type=int, nargs=2, default=[20_000, 200_000])
    parser.add_argument("--days", type=int, default=2)
    args = parser.parse_args(argv)
    peaks = {}
    with tempfile.TemporaryDirectory() as tmp:
        for homes in sorted(args.homes):
            argv = ["fleet", "--homes", str(homes), "--days", str(args.days), "--controllers", "coordinated"]
            peaks[homes], _ = peak_rss_of_command([*argv, "--no-progress", "--out", f"{tmp}/fleet-{homes}"])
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
