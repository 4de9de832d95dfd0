"""A home's draw model learned from its own past: a distribution of the litres of each half hour.

The causal optimum (:class:`jaxheat.controllers.CausalOptimum`) plans on it; the home service
keeps it in its state file. Half hours are counted from a Monday midnight: absolute half hour
``b`` is day ``b // 48`` (weekday ``day mod 7``, 0 = Monday) and half hour ``h = b mod 48``.

**State** (at most 8 kB per home): the litres of the last ``weeks`` whole weeks of half hours
(``binned_l [weeks, 336]``, half hour b in ring slot ``(b // 336) mod weeks, b mod 336``) and
``first <= b < seen``, the half hours seen so far.

**Distribution of half hour b.** The samples are the seen half hours ``b' = b - 48 D + e`` of
the ``D = 1 .. 7 weeks`` days before it, ``|e| <= neighbours`` within the same day, each with
weight

    w(b') = decay^(D / 7) * (1 if D is a whole week, else day_type_weight if that day is of
            the same type, weekday or weekend, else 0),

(past weeks weighted by ``decay`` per week of age), plus the prior: the outcome groups of that half hour
(and its neighbours) over many days of :class:`jaxheat.world.draws.DrawGenerator`
(:func:`generator_days`, :meth:`SlotDrawModel.prior_from_days`), with the weight of
``prior_weeks`` pseudo-weeks, ``prior_weeks * (2 neighbours + 1)``. The samples fall into
``outcomes`` groups by their litres (:meth:`SlotDrawModel.edges_l`: below 0.5 L, then
geometric edges up to ``top_l``), so a rare shower stays a shower; each group is one outcome:
its weighted mean litres, with its share of the weight as probability. So the mean is kept
exactly, and a half hour that was empty every week is one outcome of 0 L.

``init``, ``update`` and ``distribution`` are plain arithmetic on an array module ``xp``
(NumPy or ``jax.numpy``; under JAX ``vmap`` batches them over homes), so the JAX planner and
the NumPy-only home service learn the same model. Its constants are chosen on training
households (``bench/draw_model.py``) and fixed per scenario.
"""

from __future__ import annotations

import dataclasses
import functools
from pathlib import Path

import numpy as np

from jaxheat.world.clock import BINS_PER_DAY, DAYS_PER_WEEK, WEEK_BINS

MAX_STATE_BYTES = 8192  # per home


@dataclasses.dataclass(frozen=True)
class SlotDrawModel:
    """The empirical draw model of the module docstring: ``weeks`` kept, ``neighbours`` half
    hours either side pooled, ``decay`` per week of age, ``day_type_weight`` for the other days
    of the same type, a prior worth ``prior_weeks`` pseudo-weeks, ``outcomes`` litre outcomes."""

    weeks: int = 4
    neighbours: int = 2
    decay: float = 0.9
    day_type_weight: float = 0.1
    prior_weeks: float = 0.5
    outcomes: int = 12
    top_l: float = 120.0

    def __post_init__(self):
        checks = (
            ("weeks", isinstance(self.weeks, int) and 1 <= self.weeks, "an integer >= 1"),
            ("neighbours", isinstance(self.neighbours, int) and 0 <= self.neighbours < BINS_PER_DAY // 2, "in 0..23"),
            ("decay", 0.0 < float(self.decay) <= 1.0, "in (0, 1]"),
            ("day_type_weight", 0.0 <= float(self.day_type_weight) <= 1.0, "in [0, 1]"),
            ("prior_weeks", 0.0 < float(self.prior_weeks) <= 1e3, "in (0, 1000]"),
            ("outcomes", isinstance(self.outcomes, int) and 1 <= self.outcomes <= 64, "an integer in 1..64"),
            ("top_l", 0.5 < float(self.top_l) <= 1e4, "in (0.5, 10000] litres"),
        )
        for name, ok, allowed in checks:
            if not ok:
                raise ValueError(f"SlotDrawModel.{name} must be {allowed}, got {getattr(self, name)!r}")
        if self.state_bytes() > MAX_STATE_BYTES:
            raise ValueError(
                f"SlotDrawModel.weeks = {self.weeks} keeps {self.state_bytes()} bytes per home; at most "
                f"{MAX_STATE_BYTES} (weeks <= {(MAX_STATE_BYTES - 8) // (4 * WEEK_BINS)})"
            )

    def state_bytes(self) -> int:
        """Bytes of one home's state: float32 litres of ``weeks`` weeks, the first half hour and the count (int32)."""
        return 4 * self.weeks * WEEK_BINS + 8

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def init(self, xp=np, first_slot=0) -> dict:
        """A home that has seen nothing before half hour ``first_slot``: every distribution is the prior."""
        first = xp.asarray(first_slot, xp.int32)
        return {"binned_l": xp.zeros((self.weeks, WEEK_BINS), xp.float32), "first": first, "seen": first}

    def update(self, state: dict, slot, litres, xp=np) -> dict:
        """The state after half hour ``slot`` (absolute, ``== state["seen"]``: half hours are seen in
        order) drew ``litres``."""
        ring = (xp.arange(self.weeks)[:, None] == (slot // WEEK_BINS) % self.weeks) & (
            xp.arange(WEEK_BINS)[None, :] == slot % WEEK_BINS
        )
        return {
            "binned_l": xp.where(ring, xp.asarray(litres, xp.float32), state["binned_l"]),
            "first": state["first"],
            "seen": xp.maximum(state["seen"], slot + 1).astype(xp.int32),
        }

    def _offsets(self):
        """(days back D, half-hour offsets e) of every sample, flat."""
        days = np.arange(1, DAYS_PER_WEEK * self.weeks + 1)
        e = np.arange(-self.neighbours, self.neighbours + 1)
        d, e = np.meshgrid(days, e, indexing="ij")
        return d.reshape(-1), e.reshape(-1)

    def samples(self, state: dict, slot, xp=np):
        """``(litres [n], weights [n])``: the home's own weighted samples of half hour ``slot``
        (module docstring; weight 0 where there is none)."""
        d, e = self._offsets()
        day = slot // BINS_PER_DAY
        half_hour = slot % BINS_PER_DAY
        weekday = day % DAYS_PER_WEEK
        source = slot - BINS_PER_DAY * d + e
        same_day = (half_hour + e >= 0) & (half_hour + e < BINS_PER_DAY)
        other_weekday = (day - d) % DAYS_PER_WEEK
        same_type = (weekday >= 5) == (other_weekday >= 5)
        kind = xp.where(d % DAYS_PER_WEEK == 0, 1.0, xp.where(same_type, self.day_type_weight, 0.0))
        kept = state["seen"] - WEEK_BINS * self.weeks
        seen = (source >= state["first"]) & (source < state["seen"]) & (source >= kept)
        weight = xp.where(same_day & seen, kind * self.decay ** (d / DAYS_PER_WEEK), 0.0)
        safe = xp.where(seen & same_day, source, 0)
        litres = state["binned_l"][(safe // WEEK_BINS) % self.weeks, safe % WEEK_BINS]
        return xp.where(weight > 0, litres, 0.0).astype(xp.float32), weight.astype(xp.float32)

    def groups(self, litres, weights, xp=np):
        """``(mass_l [K], weight [K])``: the weighted litres and the weight of ``litres`` ``[n]`` in
        each outcome group (:meth:`edges_l`)."""
        group = xp.sum(litres[:, None] >= xp.asarray(self.edges_l(), xp.float32)[None, :], axis=1)
        member = (group[:, None] == xp.arange(self.outcomes)[None, :]).astype(xp.float32)  # [n, K]
        return xp.sum(member * (weights * litres)[:, None], axis=0), xp.sum(member * weights[:, None], axis=0)

    def prior_from_days(self, days_l) -> tuple[np.ndarray, np.ndarray]:
        """The prior of every half hour of the day, ``(outcomes_l [48, K], probs [48, K])``: the
        outcome groups of ``days_l`` ``[D, 48]`` (litres per half hour of D days), each half hour
        pooled with its ``neighbours``."""
        days = np.asarray(days_l, np.float32)
        outcomes, probs = [], []
        for h in range(BINS_PER_DAY):
            near = days[:, max(h - self.neighbours, 0) : h + self.neighbours + 1].reshape(-1)
            mass, weight = self.groups(near, np.ones_like(near), np)
            probs.append(weight / weight.sum())
            outcomes.append(np.where(weight > 0, mass / np.where(weight > 0, weight, 1.0), 0.0))
        return np.asarray(outcomes, np.float32), np.asarray(probs, np.float32)

    def distribution(self, state: dict, slot, prior, xp=np):
        """``(outcomes_l [K], probs [K])`` of the litres of half hour ``slot`` (module docstring),
        ``prior`` the ``(outcomes_l, probs)`` ``[48, K]`` of :meth:`prior_from_days`: probabilities
        sum to 1; an empty group is an outcome of 0 L with probability 0."""
        litres, weights = self.samples(state, slot, xp)
        mass, weight = self.groups(litres, weights, xp)
        prior_outcomes, prior_probs = (xp.asarray(x, xp.float32)[slot % BINS_PER_DAY] for x in prior)
        prior_weight = self.prior_weeks * (2 * self.neighbours + 1)
        mass = mass + prior_weight * prior_probs * prior_outcomes
        weight = weight + prior_weight * prior_probs
        probs = weight / xp.sum(weight)
        outcomes = xp.where(weight > 0, mass / xp.where(weight > 0, weight, 1.0), 0.0)
        return outcomes.astype(xp.float32), probs.astype(xp.float32)

    def edges_l(self) -> np.ndarray:
        """The ``outcomes - 1`` litre edges of the outcome groups: 0.5 L (below it: nothing drawn),
        then geometric up to ``top_l``."""
        if self.outcomes == 1:
            return np.zeros(0, np.float32)
        return np.geomspace(0.5, self.top_l, self.outcomes - 1).astype(np.float32)

    def mean_l(self, state: dict, slot, prior, xp=np):
        """The expected litres of half hour ``slot`` (the distribution's mean)."""
        outcomes, probs = self.distribution(state, slot, prior, xp)
        return xp.sum(outcomes * probs)


GENERATOR_DAYS_FILE = Path(__file__).resolve().parent / "data" / "generator_days.npy"
GENERATOR_DAYS, GENERATOR_SEED = 364, 0


def derive_generator_days(days: int = GENERATOR_DAYS, seed: int = GENERATOR_SEED) -> np.ndarray:
    """``days`` days of :class:`jaxheat.world.draws.DrawGenerator` (its defaults, the given key
    seed) as litres per half hour ``[days, 48]`` (JAX: it samples them)."""
    import jax

    from jaxheat.world.draws import DrawGenerator

    with jax.ensure_compile_time_eval():  # a constant, also when asked for under jit
        draws = np.asarray(DrawGenerator(days=days).sample(jax.random.key(seed)), np.float32)
    return draws.reshape(days, BINS_PER_DAY, -1).sum(-1)


@functools.lru_cache(maxsize=1)
def generator_days() -> np.ndarray:
    """What a home with no history of its own expects (:meth:`SlotDrawModel.prior_from_days`):
    :func:`derive_generator_days` as shipped in ``jaxheat/world/data/generator_days.npy``
    (NumPy only, so the home service reads it; ``python -m jaxheat.world.draw_model`` writes it,
    and a test derives it again)."""
    out = np.load(GENERATOR_DAYS_FILE, allow_pickle=False)
    out.flags.writeable = False  # cached: shared by every caller
    return out


if __name__ == "__main__":
    np.save(GENERATOR_DAYS_FILE, derive_generator_days(), allow_pickle=False)
    print(f"wrote {GENERATOR_DAYS_FILE}")
