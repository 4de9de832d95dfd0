"""Our stratified tank and heat pump agree with NREL's OCHRE as measured (bench/validate_ochre.py),
checked against OCHRE's committed outputs (tests/data/ochre_reference.npz) without OCHRE."""

import numpy as np
import pytest

from jaxheat.evaluation import versus_ochre as vs

# (case, model, nodes) -> the figures measured when the reference set was made, 2026-12-16
MEASURED = {
    ("standard day", "resistance", 1): dict(energy_pct=0.000, outlet_rmse_c=0.066),
    ("standard day", "resistance", 12): dict(energy_pct=0.000, outlet_rmse_c=0.081),
    ("standard day", "heat-pump", 12): dict(energy_pct=0.765, outlet_rmse_c=0.099),
    ("VDI week", "resistance", 1): dict(energy_pct=0.282, outlet_rmse_c=0.682),
    ("VDI week", "resistance", 12): dict(energy_pct=0.138, outlet_rmse_c=0.212),
    ("VDI week", "heat-pump", 12): dict(energy_pct=-0.120, outlet_rmse_c=0.282),
    ("bath", "resistance", 1): dict(energy_pct=1.235, outlet_rmse_c=0.090, bath_min_outlet_c=-0.110),
    ("bath", "resistance", 12): dict(energy_pct=-10.390, outlet_rmse_c=0.472, bath_min_outlet_c=-1.400),
    ("bath", "heat-pump", 12): dict(energy_pct=-0.164, outlet_rmse_c=0.091, bath_min_outlet_c=0.199),
}
MARGIN = dict(energy_pct=0.3, outlet_rmse_c=0.05, bath_min_outlet_c=0.1)


@pytest.fixture(scope="module")
def reference():
    with np.load(vs.REFERENCE_FILE, allow_pickle=False) as data:
        return {name: data[name] for name in data.files}


def cases(reference):
    return {
        "standard day": vs.standard_day_case(reference["standard day|litres"]),
        "VDI week": vs.vdi_week_case(),
        "bath": vs.bath_day_case(),
    }


# the fast tier: the standard day on the 12-node resistance tank and the heat pump; the rest with -m slow
FAST = (("standard day", "resistance", 12), ("standard day", "heat-pump", 12))


@pytest.mark.parametrize(
    "case_name, model, nodes", [pytest.param(*key, marks=() if key in FAST else pytest.mark.slow) for key in MEASURED]
)
def test_agreement_with_ochre_is_as_measured(reference, case_name, model, nodes):
    case = cases(reference)[case_name]
    key = f"{case_name}|{model}|{nodes}"
    theirs = {
        field: reference[f"{key}|{field}"].astype(np.float64)
        for field in ("power_kw", "outlet_c", "delivered_w", "mean_c")
    }
    assert len(theirs["power_kw"]) == len(case.litres)
    figures = vs.agreement(case, vs.run_ours(case, model, nodes), theirs)
    for name, measured in MEASURED[(case_name, model, nodes)].items():
        assert abs(figures[name] - measured) <= MARGIN[name], (name, figures[name], measured)


def test_the_targets_met_are_the_ones_reported(reference):
    """Every figure meets its target but the bath day's energy at 12 nodes (docs/plants.md says why)."""
    unmet = [
        (case, model, nodes, name)
        for (case, model, nodes), figures in MEASURED.items()
        for name, value in figures.items()
        if abs(value) > vs.target(name, model)
    ]
    assert unmet == [("bath", "resistance", 12, "energy_pct")]
