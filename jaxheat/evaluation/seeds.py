"""A learned result is a distribution: a number over training seeds, as every report gives it.

For the values ``x_1 .. x_n`` of n seeds (one per seed, trained together), the summary is

* the mean over seeds;
* a 95% percentile-bootstrap interval of that mean: the 2.5% and 97.5% quantiles of the means
  of ``resamples`` (10,000) resamples of n seeds with replacement, drawn by a NumPy generator
  with a fixed seed (so a report prints the same interval twice);
* the worst seed: the lowest where higher is better, else the highest.

With one seed the interval is that one value: a report says so (``n``).
"""

from __future__ import annotations

import dataclasses

import numpy as np

RESAMPLES = 10_000
GENERATOR_SEED = 0


@dataclasses.dataclass(frozen=True)
class SeedSummary:
    n: int
    mean: float
    low: float  # the 95% percentile-bootstrap interval of the mean
    high: float
    worst: float

    def text(self, unit: str = "%", digits: int = 1) -> str:
        """``mean (95% CI low to high, worst w) over n seeds``."""
        f = f"{{:.{digits}f}}{unit}"
        if self.n == 1:
            return f"{f.format(self.mean)} (one seed: no interval)"
        return (
            f"{f.format(self.mean)} (95% CI {f.format(self.low)} to {f.format(self.high)}, worst "
            f"{f.format(self.worst)}) over {self.n} seeds"
        )

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def summarize_seeds(values, higher_is_better: bool = True, resamples: int = RESAMPLES) -> SeedSummary:
    """The summary of the module docstring of one value per seed; ``ValueError`` for no value or a NaN."""
    x = np.asarray(values, np.float64).reshape(-1)
    if x.size == 0 or not np.all(np.isfinite(x)):
        raise ValueError(f"summarize_seeds needs one finite value per seed, got {values!r}")
    if isinstance(resamples, bool) or int(resamples) != resamples or resamples < 1:
        raise ValueError(f"resamples must be an integer >= 1, got {resamples!r}")
    rng = np.random.default_rng(GENERATOR_SEED)
    means = x[rng.integers(0, x.size, size=(int(resamples), x.size))].mean(axis=1)
    low, high = np.quantile(means, [0.025, 0.975])
    worst = float(x.min() if higher_is_better else x.max())
    mean = float(x.mean())
    if x.size == 1:
        low = high = mean
    return SeedSummary(int(x.size), mean, float(low), float(high), worst)
