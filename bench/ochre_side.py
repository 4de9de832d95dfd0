"""OCHRE's side of ``bench/validate_ochre.py``; runs in OCHRE's own venv (``make ochre``).

Usage: ``.venv-ochre/bin/python bench/ochre_side.py SPEC.json OUT.npz``. SPEC is
``jaxheat.evaluation.versus_ochre.ochre_spec(...)``: one value of litres per minute; hot litres go in
OCHRE's untempered dishwasher column, tempered ones in its "Water Heating" column with the
mixed delivery temperature. Writes OCHRE's per-minute electric power (kW), hot-water
outlet temperature (degC), heat delivered by the heater (W) and the tank's mean
temperature after the minute (degC). Imports OCHRE, NumPy and pandas only: no jaxheat, no JAX.
"""

import datetime as dt
import json
import sys

import numpy as np
import pandas as pd
from ochre import ElectricResistanceWaterHeater, HeatPumpWaterHeater


def main(spec_path: str, out_path: str) -> None:
    with open(spec_path) as f:
        spec = json.load(f)
    minutes = len(spec["litres"])
    times = pd.date_range(dt.datetime(2018, 1, 1), periods=minutes, freq="1min")
    column = "Water Heating (L/min)" if spec["tempered_c"] else "Dishwasher (L/min)"
    schedule = pd.DataFrame(
        {
            column: np.asarray(spec["litres"], float),
            "Zone Temperature (C)": spec["ambient_c"],
            "Mains Temperature (C)": spec["mains_c"],
            "Zone Wet Bulb Temperature (C)": spec["wetbulb_c"],
        },
        index=times,
    )
    args = {
        "start_time": times[0].to_pydatetime(),
        "time_res": dt.timedelta(minutes=1),
        "duration": dt.timedelta(minutes=minutes),
        "verbosity": 7,
        "save_results": False,
        "Setpoint Temperature (C)": spec["setpoint_c"],
        "Initial Temperature (C)": spec["t0_c"],
        "Tank Volume (L)": spec["volume_l"],
        "Tank Height (m)": spec["height_m"],
        "UA (W/K)": spec["ua_w_per_k"],
        "Capacity (W)": spec["element_w"],
        "schedule": schedule,
        "water_nodes": spec["nodes"],
    }
    if spec["tempered_c"]:
        args["Mixed Delivery Temperature (C)"] = spec["tempered_c"]
    if spec["model"] == "heat-pump":
        heater = HeatPumpWaterHeater(**{**args, "HPWH COP (-)": spec["cop"]})
    else:
        heater = ElectricResistanceWaterHeater(**args)
    results = heater.simulate()
    np.savez(
        out_path,
        power_kw=results["Water Heating Electric Power (kW)"].to_numpy(float),
        outlet_c=results["Hot Water Outlet Temperature (C)"].to_numpy(float),
        delivered_w=results["Water Heating Delivered (W)"].to_numpy(float),
        mean_c=results["Hot Water Average Temperature (C)"].to_numpy(float),
    )


if __name__ == "__main__":
    main(*sys.argv[1:3])
