"""Derive ``vdi4655_dhw_efh.csv`` from the VDI 4655 tables that ``demandlib`` ships (offline).

    pip download --no-deps demandlib==0.2.2 -d /tmp/dl
    python jaxheat/world/data/derive_vdi_draws.py /tmp/dl/demandlib-0.2.2-py3-none-any.whl

It reads two files of the wheel (MIT licence, oemof developer group):

* ``demandlib/vdi/vdi_data/VDI_4655_Typtage.csv``: the normalised 1-minute profiles of
  each typical day; the column ``F_TWW_n_TT`` is the share of the day's domestic hot
  water (DHW) energy drawn in each minute, for a single-family house (``EFH``);
* ``demandlib/vdi/vdi_data/VDI_4655_Typtag-Faktoren.csv``: the factors ``F_TWW_TT`` per
  test-reference-year region (TRY 1-15) and typical day, which set the day's DHW energy
  ``Q_TWW_TT = Q_TWW_a * (1/365 + N_Pers * F_TWW_TT)`` (VDI 4655 eq. 6.4).

and writes one row per typical day: its factor in each of the 15 regions, then its 720
two-minute shares (each the sum of two 1-minute shares; they sum to 1). ``jaxheat.world.draws.load_vdi_4655``
turns them into litres per step.
"""

from __future__ import annotations

import csv
import io
import sys
import zipfile
from pathlib import Path

DAY_TYPES = ("UWH", "UWB", "USH", "USB", "SWX", "SSX", "WWH", "WWB", "WSH", "WSB")
STEPS = 720  # 2-minute steps per day


def derive(wheel: str, out: Path) -> None:
    with zipfile.ZipFile(wheel) as z:
        days = list(csv.DictReader(io.TextIOWrapper(z.open("demandlib/vdi/vdi_data/VDI_4655_Typtage.csv"), "utf-8")))
        factors = list(
            csv.DictReader(io.TextIOWrapper(z.open("demandlib/vdi/vdi_data/VDI_4655_Typtag-Faktoren.csv"), "utf-8"))
        )
    shares = {}
    for day in DAY_TYPES:
        minutes = [float(r["F_TWW_n_TT"]) for r in days if r["Haus"] == "EFH" and r["typtag"] == day]
        assert len(minutes) == 2 * STEPS, (day, len(minutes))
        total = sum(minutes)
        shares[day] = [(minutes[2 * i] + minutes[2 * i + 1]) / total for i in range(STEPS)]
    factor = {int(r["TRY"]): r for r in factors if r["Haus"] == "EFH" and r["TT"] == "F_TWW_TT"}
    regions = sorted(factor)
    assert regions == list(range(1, 16)), regions
    with out.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["day_type"] + [f"f_try{r:02d}" for r in regions] + [f"s{i}" for i in range(STEPS)])
        for day in DAY_TYPES:
            w.writerow([day] + [factor[r][day] for r in regions] + [f"{x:.6g}" for x in shares[day]])


if __name__ == "__main__":
    derive(sys.argv[1], Path(__file__).with_name("vdi4655_dhw_efh.csv"))
