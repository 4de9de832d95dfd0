"""Forecast error of the draw forecasters (jaxheat.world.forecast) on the real VDI 4655 weeks and on
generated households whose habits persist (jaxheat.world.draws.HouseholdGenerator).

Each of the 45 weeks (15 climate regions x winter, transition, summer; 4 persons) runs 4 times
in a row (28 days, Monday first), binned in half hours. Every forecaster starts from the
generator's mean day (the documented prior) and is scored from day 8 on. The VDI weeks are
synthetic: they repeat 10 typical day shapes (Monday = Wednesday = Friday) and the same
week every week, so "the same time a week ago" is an oracle on them (the last row shows it).
The 45 generated households (4 weeks each, seed 0) keep their clock, volume, showers and bath
days from week to week, with each day's own noise: there history tells, but does not repeat.

    python bench/forecasters.py
"""

from __future__ import annotations

import jax
import numpy as np

from jaxheat.world.draws import HouseholdGenerator, vdi_week
from jaxheat.world.forecast import (
    BINS_PER_DAY,
    HistoricalMean,
    HistoricalQuantile,
    Persistence,
    bin_litres,
    forecast_errors,
    forecast_run,
    generator_prior,
)

ROWS = (
    ("persistence (the same half hour yesterday)", Persistence()),
    ("historical mean by weekday and half hour, forgetting 0.25", HistoricalMean(0.25)),
    ("historical 0.75-quantile by weekday and half hour", HistoricalQuantile(0.75)),
    ("historical median by weekday and half hour", HistoricalQuantile(0.5)),
    ("the same half hour a week ago (mean, forgetting 1: an oracle on VDI weeks)", HistoricalMean(1.0)),
)


def table(title: str, weeks, prior) -> None:
    print(f"\n{title}\n")
    print(
        "| forecaster | MAE per half hour, next 6 h (L) | MAE, next half hour (L) | hit rate of the day's 3 largest half hours |"
    )
    print("|---|---:|---:|---:|")
    prior_rows = []
    for w in weeks:
        ahead = np.stack(
            [np.concatenate([prior, prior])[t % BINS_PER_DAY : t % BINS_PER_DAY + 12] for t in range(w.size)]
        )
        prior_rows.append(forecast_errors(w, ahead, np.tile(prior, (28, 1)), skip_days=7))
    print(
        "| the prior alone (the generator's mean day) | "
        + " | ".join(f"{np.mean([r[k] for r in prior_rows]):.2f}" for k in ("mae_l", "mae_next_l", "big_hit_rate"))
        + " |"
    )
    for name, forecaster in ROWS:
        found = [forecast_errors(w, *forecast_run(forecaster, w, 0, prior), skip_days=7) for w in weeks]
        print(
            f"| {name} | "
            + " | ".join(f"{np.mean([r[k] for r in found]):.2f}" for k in ("mae_l", "mae_next_l", "big_hit_rate"))
            + " |"
        )


def main() -> int:
    weeks = [
        bin_litres(np.tile(vdi_week(region=r, season=s), 4), 15).reshape(28, BINS_PER_DAY)
        for r in range(1, 16)
        for s in ("W", "U", "S")
    ]
    homes = bin_litres(np.asarray(HouseholdGenerator(weeks=4).sample(jax.random.key(0), (45,))), 15)
    prior = generator_prior()
    print(
        f"prior (the generator's mean day): {prior.sum():.0f} L a day; scored on days 8-28, forecasts of the next "
        f"6 h made at every half hour"
    )
    table(
        f"{len(weeks)} VDI weeks x 4 (synthetic: they repeat), {np.mean([w.sum() / 28 for w in weeks]):.0f} L a day",
        weeks,
        prior,
    )
    table(f"45 generated households x 4 weeks, {homes.sum() / 45 / 28:.0f} L a day", homes.reshape(45, 28, 48), prior)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
