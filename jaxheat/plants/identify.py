"""Identify a tank from its own log: loss factor, heat rise and (if not given) ambient.

The model is the env's own step (``DESIGN.md`` section 1) in its linear form,

    T[t+1] = g T[t] + (1 - g) Ta + q u[t],    g = 1 - loss_factor,   q = heat_rise_c,

with ``u[t]`` the relay state (0/1) during step t. A sensor reads ``y[t] = T[t] + noise``.
Regressing the differences ``y[t+1] - y[t]`` on ``y[t]`` would be biased (the noise of
``y[t]`` appears on both sides, and for a well-insulated tank it is larger than the
per-step loss), so this fits the *output error* instead: it simulates the model from a
fitted start temperature through the logged relay states and minimises
``sum (y[t] - T[t])^2`` over the valid samples. For a fixed ``g`` the simulated ``T`` is
linear in ``q``, ``Ta`` and the start temperature, so those are solved by linear least
squares and ``g`` by a one-dimensional search (variable projection). Standard errors come
from the Jacobian at the optimum, ``cov = s^2 (J^T J)^-1`` with ``s^2`` the residual
variance.

Missing samples are NaN rows: a NaN temperature drops out of the sum. A gap of up to
``FILL_RELAY_GAP`` relay states between two equal known ones is filled with that state (a
relay that switched off and on again within a few steps is unlikely); a longer gap, or
one across a switch, leaves the state unknown, so the trace is cut there and the next
segment gets its own start temperature. A per-step ambient is interpolated over gaps. Quantisation (e.g. 0.5 degC steps) is
noise of standard deviation step/sqrt(12) to this fit.

Only the two ratios are identifiable from temperatures: ``loss_factor = hA dt/(m cp)`` and
``heat_rise_c = eta P dt/(m cp)``. :func:`Identification.params` turns them into
``HeaterParams`` by keeping the heater's rated power, eta, cp and the area, and solving for
an effective ``mass_kg`` and ``h_w_per_m2_k``; the simulator, the optimum and every
controller then see exactly the identified dynamics.
"""

from __future__ import annotations

import csv
import dataclasses
import math
from pathlib import Path

import numpy as np

from jaxheat.core.params import AMBIENT_C, HeaterParams, validate_params

FILL_RELAY_GAP = 3  # missing relay states between two equal known ones that are filled in
MIN_SAMPLES = 30  # valid temperature samples a fit needs, at least
MAX_RELATIVE_ERROR = 0.5  # a constant whose standard error exceeds this share of it is not identified
# A sensor is stuck when the temperature stays within STUCK_RANGE_C while the relay is on for at least
# STUCK_ON_SHARE of the steps (no tank's heater runs that much without warming it).
STUCK_RANGE_C, STUCK_ON_SHARE = 0.5, 0.1
TRACE_COLUMNS = ("temp_c", "relay", "ambient_c", "time_s")
GOLDEN_ITERS = 48  # golden-section steps on log(loss_factor) after the grid: the bracket shrinks 0.618^48 ~ 1e-10


@dataclasses.dataclass(frozen=True)
class Identification:
    """Fitted constants of a tank, with standard errors (``*_se``) and fit statistics."""

    loss_factor: float
    loss_factor_se: float
    heat_rise_c: float
    heat_rise_c_se: float
    ambient_c: float
    ambient_c_se: float  # 0 when the ambient was given
    ambient_given: bool
    dt_s: float
    residual_std_c: float
    samples: int  # valid temperature samples used
    segments: int  # stretches between unknown relay states

    def params(self, base: HeaterParams | None = None) -> HeaterParams:
        """``HeaterParams`` with these dynamics: ``base``'s power, eta, cp, area and reward
        weights (default: the paper's), an effective ``mass_kg`` and ``h_w_per_m2_k``."""
        base = base or HeaterParams()
        cp, area = float(base.cp_j_per_kg_k), float(base.area_m2)
        mass = float(base.eta) * float(base.power_on_w) * self.dt_s / (cp * self.heat_rise_c)
        h = self.loss_factor * mass * cp / (self.dt_s * area)
        return validate_params(base.replace(mass_kg=mass, h_w_per_m2_k=h, ambient_c=self.ambient_c, dt_s=self.dt_s))

    def summary(self) -> dict:
        return dataclasses.asdict(self)


def _fill_relay(u: np.ndarray, max_gap: int = FILL_RELAY_GAP) -> np.ndarray:
    """Fill runs of NaN of at most ``max_gap`` steps whose known neighbours agree."""
    u = u.copy()
    known = np.flatnonzero(np.isfinite(u))
    for left, right in zip(known[:-1], known[1:]):
        if 1 < right - left <= max_gap + 1 and u[left] == u[right]:
            u[left + 1 : right] = u[left]
    return u


def _segment_starts(valid_inputs: np.ndarray) -> np.ndarray:
    """Where a new stretch starts: sample 0, and sample t+1 when the relay (or ambient) of
    step t is unknown (sample t+1 then does not follow from sample t)."""
    starts = np.zeros(len(valid_inputs), bool)
    starts[0] = True
    starts[1:] = ~valid_inputs[:-1]
    return starts


def _decay_sum(g: float, drive: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """``z[t] = sum_{s <= j < t} g^(t-1-j) drive[j]`` with ``s`` the start of t's stretch
    (``starts[0]`` counts as a start): the recursion ``z[t+1] = g z[t] + drive[t]``,
    ``z[s] = 0``, as a parallel prefix scan (log2(n) passes of array arithmetic; only
    products with factors <= 1, so it is stable)."""
    mult = np.where(starts, 0.0, g)
    mult[0] = 0.0
    add = np.concatenate([[0.0], drive[:-1]])
    add[starts] = 0.0
    add[0] = 0.0
    k = 1
    while k < len(add):
        add[k:] = add[k:] + mult[k:] * add[:-k]
        mult[k:] = mult[k:] * mult[:-k]
        k *= 2
    return add


CHUNK = 1 << 16  # samples per block of the streamed fit: its memory does not grow with the trace


@dataclasses.dataclass(frozen=True)
class _Trace:
    """A trace prepared for the fit, compact (about 19 bytes a sample, and 8 more with a
    per-step ambient): valid-sample mask, stretches and the inputs."""

    y: np.ndarray  # float64 temperatures, 0 where missing
    mask: np.ndarray  # bool: valid temperature samples
    relay: np.ndarray  # int8 0/1, 0 where unknown
    ambient: np.ndarray | float  # known per-step ambient, or one value (unused when it is fitted)
    starts: np.ndarray  # bool: first sample of each stretch
    fit_ambient: bool
    num_segments: int


@dataclasses.dataclass(frozen=True)
class _Block:
    """One block of the model for one ``g``: ``T = columns @ theta + offset + start * x[segment]``,
    ``theta = (q, [Ta])`` and ``x`` the start temperature of each stretch."""

    lo: int
    hi: int
    segment: np.ndarray  # [c] stretch index of each sample
    start: np.ndarray  # [c] g^(age), the weight of the stretch's start temperature
    columns: np.ndarray  # [c, 1 or 2]
    offset: np.ndarray  # [c]


def _blocks(g: float, tr: _Trace):
    """The model for ``g``, block by block (``CHUNK`` samples), carrying the decay sums,
    the stretch index and each stretch's start across block boundaries."""
    n = len(tr.y)
    z_relay = z_ambient = 0.0  # the decay sums at the next block's first sample, had it no start
    last_start, segment_base = 0, -1
    for lo in range(0, n, CHUNK):
        hi = min(lo + CHUNK, n)
        starts = tr.starts[lo:hi]
        index = np.arange(lo, hi)
        since = np.where(starts, index, -1)
        np.maximum.accumulate(since, out=since)
        continuing = since < 0  # the stretch that began before this block
        since[continuing] = last_start
        start = g ** (index - since).astype(np.float64)
        carry = np.where(continuing, g ** (index - lo).astype(np.float64), 0.0)
        segment = segment_base + np.cumsum(starts)
        relay = tr.relay[lo:hi].astype(np.float64)
        decayed = _decay_sum(g, relay, starts) + carry * z_relay
        z_relay = 0.0 if hi == n else g * decayed[-1] + relay[-1]
        columns = [decayed]
        if tr.fit_ambient:
            columns.append(1.0 - start)  # (1-g) sum g^j over the stretch so far
            offset = np.zeros(hi - lo)
        else:
            drive = (1.0 - g) * (
                tr.ambient[lo:hi] if isinstance(tr.ambient, np.ndarray) else np.full(hi - lo, tr.ambient)
            )
            offset = _decay_sum(g, drive, starts) + carry * z_ambient
            z_ambient = 0.0 if hi == n else g * offset[-1] + drive[-1]
        last_start, segment_base = int(since[-1]), int(segment[-1])
        yield _Block(lo, hi, segment, start, np.column_stack(columns), offset)


def _segment_sums(block: _Block, weights: np.ndarray, values: np.ndarray, out: np.ndarray) -> None:
    """Add ``sum weights * values`` per stretch of the block into ``out`` (stretches x columns)."""
    first = int(block.segment[0])
    local = block.segment - first
    size = int(local[-1]) + 1
    for j in range(values.shape[1]):
        out[first : first + size, j] += np.bincount(local, weights=weights * values[:, j], minlength=size)


def _projected_normal(pairs, tr: _Trace):
    """``(P^T P, p, d)`` for the columns ``v`` of each ``(block, v)`` of ``pairs`` (``v`` a
    [c, m] array), projected off each stretch's start weight over the valid samples:
    ``P^T P = sum m v v^T - sum_s p_s p_s^T / d_s`` with ``p_s = sum_s w v``, ``d_s = sum_s w^2``
    and ``w`` the start weight (0 where missing). That is what least squares on the projected
    columns reads, in one pass over the blocks."""
    total, p, d = None, None, np.zeros((tr.num_segments, 1))
    for block, values in pairs:
        m = tr.mask[block.lo : block.hi]
        valid = values[m]
        total = valid.T @ valid if total is None else total + valid.T @ valid
        if p is None:
            p = np.zeros((tr.num_segments, values.shape[1]))
        w = np.where(m, block.start, 0.0)
        _segment_sums(block, w, values, p)
        _segment_sums(block, w, w[:, None], d)
    ok = d[:, 0] > 0
    return total - (p[ok] / d[ok]).T @ p[ok], p, d[:, 0]


def _solve(g: float, tr: _Trace):
    """``(sse, theta, starts)`` of the least-squares fit for this ``g``: ``theta`` from the
    projected normal equations, the start temperatures from the stretches' sums."""
    normal, p, d = _projected_normal(
        ((b, np.column_stack([b.columns, tr.y[b.lo : b.hi] - b.offset])) for b in _blocks(g, tr)), tr
    )
    k = normal.shape[0] - 1
    theta, *_ = np.linalg.lstsq(normal[:k, :k], normal[:k, k], rcond=None)
    sse = float(normal[k, k] - 2.0 * theta @ normal[:k, k] + theta @ normal[:k, :k] @ theta)
    starts = np.where(d > 0, (p[:, k] - p[:, :k] @ theta) / np.where(d > 0, d, 1.0), 0.0)
    return max(sse, 0.0), theta, starts


def _golden(f, lo: float, hi: float, iters: int) -> float:
    phi = (math.sqrt(5) - 1) / 2
    a, b = lo, hi
    c, d = b - phi * (b - a), a + phi * (b - a)
    fc, fd = f(c), f(d)
    for _ in range(iters):
        if fc < fd:
            b, d, fd = d, c, fc
            c = b - phi * (b - a)
            fc = f(c)
        else:
            a, c, fc = c, d, fd
            d = a + phi * (b - a)
            fd = f(d)
    return (a + b) / 2


def sensor_noise_c(temp_c) -> float:
    """The sensor's noise, read from the trace alone (no model): the robust spread of the
    second differences ``y[t+1] - 2 y[t] + y[t-1]`` (std 6^0.5 sigma for white noise on a
    smooth signal; the median absolute deviation ignores the kinks at relay switches), and
    at least the quantisation's ``step/12^0.5``."""
    y = np.asarray(temp_c, np.float64)
    second = y[2:] - 2.0 * y[1:-1] + y[:-2]
    second = second[np.isfinite(second)]
    spread = 1.4826 * float(np.median(np.abs(second - np.median(second)))) / math.sqrt(6.0) if second.size else 0.0
    levels = np.unique(y[np.isfinite(y)])
    gaps = np.diff(levels)
    step = float(gaps[gaps > 1e-9].min()) if np.any(gaps > 1e-9) else 0.0
    return max(spread, step / math.sqrt(12.0))


def check_temperatures(temp_c, name: str = "temp_c") -> None:
    """Water in a tank is liquid, and a tank stands where people live: a trace whose water
    temperatures leave (-10, 100) degC, or whose ambient leaves ``AMBIENT_C`` (-40, 60), is
    in another unit, and the error says which one it looks like."""
    y = np.asarray(temp_c, np.float64)
    y = y[np.isfinite(y)]
    if not y.size:
        return
    lo, hi, mid = float(y.min()), float(y.max()), float(np.median(y))
    low, high = AMBIENT_C if name == "ambient_c" else (-10.0, 100.0)
    if lo > low and hi < high:
        return
    guess = (
        "kelvin (pass --temp-unit K)"
        if 230.0 < lo and hi < 400.0 and mid > 250.0
        else "degrees Fahrenheit (pass --temp-unit F)"
        if -10.0 < lo and hi < 215.0
        else "no temperature unit: check the column"
    )
    where = "where a tank stands" if name == "ambient_c" else "of water in a tank"
    raise ValueError(
        f"{name} ranges from {lo:g} to {hi:g}, outside the ({low:g}, {high:g}) degC {where}: it looks like {guess}"
    )


def identify(
    temp_c, relay, *, dt_s: float = 120.0, ambient_c=None, check_fit: bool = True, progress: bool = False
) -> Identification:
    """Fit ``loss_factor``, ``heat_rise_c`` and (when ``ambient_c`` is None) the ambient.

    ``temp_c[t]`` is the water temperature sampled at the start of step t in degC (NaN:
    missing), ``relay[t]`` the heater state during step t (0 or 1; NaN: unknown), ``ambient_c``
    a known constant, a per-step array, or None to fit it. ``ValueError`` says which
    constant a trace cannot identify and why, and names the likely mistake: temperatures
    in another unit, an inverted relay, or (``check_fit``) a residual far above the
    sensor's own noise (:func:`sensor_noise_c`), which a wrong relay column gives.
    ``progress`` shows a bar over the fit's evaluations (for traces of a million samples).
    """
    y = np.asarray(temp_c, np.float64).ravel()
    u = np.asarray(relay, np.float64).ravel()
    if y.shape != u.shape:
        raise ValueError(f"temp_c and relay must have the same length, got {y.size} and {u.size}")
    if not (np.isfinite(dt_s) and dt_s > 0):
        raise ValueError(f"dt_s must be a finite number > 0, got {dt_s!r}")
    known_u = np.isfinite(u)
    if np.any(known_u & ~np.isin(u, (0.0, 1.0))):
        bad = u[known_u & ~np.isin(u, (0.0, 1.0))][:3]
        raise ValueError(f"relay must be 0 (off) or 1 (on) at every step (NaN: unknown), got {bad}")
    if np.any(np.isinf(y)):
        raise ValueError("temp_c must be finite or NaN (missing), got inf")
    check_temperatures(y)
    u = _fill_relay(u)
    known_u = np.isfinite(u)
    relay0 = (u == 1.0).astype(np.int8)  # 0 where unknown
    del u
    fit_ambient = ambient_c is None
    if fit_ambient:
        ambient = 0.0
    else:
        ambient = np.asarray(ambient_c, np.float64)
        if ambient.ndim and ambient.shape != y.shape:
            ambient = np.broadcast_to(ambient, y.shape)
        if np.any(np.isinf(ambient)) or not np.isfinite(ambient).any():
            raise ValueError(
                "ambient_c must be finite or NaN (missing) and have a value somewhere, got "
                f"{'inf' if np.any(np.isinf(ambient)) else 'no value'}"
            )
        check_temperatures(np.atleast_1d(ambient), "ambient_c")
        if ambient.ndim == 0 or np.all(ambient == ambient.flat[0]):
            ambient = float(ambient.flat[0])  # one value: no array of it
        elif not np.isfinite(ambient).all():
            idx = np.arange(len(ambient))
            ok = np.isfinite(ambient)
            ambient = np.interp(idx, idx[ok], ambient[ok])
    known_inputs = known_u
    mask = np.isfinite(y)
    samples = int(mask.sum())
    if samples < MIN_SAMPLES:
        raise ValueError(
            f"the trace has {samples} valid temperature samples; identification needs at least {MIN_SAMPLES}"
        )
    steps_used = known_inputs[:-1]
    if not np.any(relay0[:-1][steps_used] > 0):
        raise ValueError(
            "the relay is never on in the trace: heat_rise_c cannot be identified "
            "(log a stretch with the heater running)"
        )
    if fit_ambient and np.all(relay0[:-1][steps_used] > 0):
        raise ValueError(
            "the relay is always on in the trace: the losses cannot be told from the heating "
            "with the ambient unknown (log a stretch with the heater off, or give ambient_c)"
        )
    if not fit_ambient and np.nanmax(np.abs(y - ambient)) < 2.0:
        raise ValueError(
            "the temperature never moves more than 2 degC away from ambient: the loss factor cannot "
            "be identified (log a stretch with the tank hot)"
        )
    on_share = float(np.mean(relay0[:-1][steps_used] > 0))
    valid = y[mask]
    span = float(valid.max() - valid.min())
    if span < STUCK_RANGE_C and on_share >= STUCK_ON_SHARE:
        raise ValueError(
            f"the temperature stays within {span:.2g} C ({valid.min():g} to {valid.max():g} C) while the relay "
            f"is on for {on_share:.0%} of the steps: the sensor looks stuck (a running heater warms its tank); "
            f"check the sensor and the temp_c column"
        )
    del valid
    starts = _segment_starts(known_inputs)
    trace = _Trace(
        y=np.where(mask, y, 0.0),
        mask=mask,
        relay=relay0,
        ambient=ambient,
        starts=starts,
        fit_ambient=fit_ambient,
        num_segments=int(np.count_nonzero(starts)),
    )
    del relay0, known_inputs, ambient
    fit = _fit(trace, dt_s, samples, progress)
    noise = sensor_noise_c(y)
    misfit = check_fit and fit.residual_std_c > 3.0 * noise + 0.05
    if (fit.heat_rise_c <= 0 or misfit) and 0.0 < on_share < 1.0:  # an inverted relay, before the residual
        flipped_relay = np.where(known_u, 1 - trace.relay, 0).astype(np.int8)
        flipped = _fit(dataclasses.replace(trace, relay=flipped_relay), dt_s, samples, False)
        if flipped.heat_rise_c > 0 and flipped.residual_std_c < fit.residual_std_c:
            raise ValueError(
                f"the relay looks inverted (1 = off): the tank warms while it reads 0 (heat rise "
                f"{flipped.heat_rise_c:.3g} C per step and residual std {flipped.residual_std_c:.3g} C with the "
                f"relay flipped, {fit.heat_rise_c:.3g} and {fit.residual_std_c:.3g} as logged); flip the column, "
                f"or pass --invert-relay"
            )
    if misfit:
        raise ValueError(
            f"the model does not fit the trace: the residual std is {fit.residual_std_c:.3g} C against "
            f"a sensor noise of {noise:.2g} C read from the trace itself. The relay column is likely not "
            f"the heater's state (or the log holds hot-water draws); check it, or pass --no-fit-check "
            f"(check_fit=False) to accept the fit"
        )
    for name, value, err in (
        ("heat_rise_c", fit.heat_rise_c, fit.heat_rise_c_se),
        ("loss_factor", fit.loss_factor, fit.loss_factor_se),
    ):
        if not (value > 0 and np.isfinite(err) and err <= MAX_RELATIVE_ERROR * value):
            hint = (
                " with the ambient unknown: give ambient_c (--ambient-c), or log the tank cooling over a wider "
                "range of temperatures"
                if fit_ambient and name == "loss_factor"
                else ": log a longer trace with more heating and cooling"
            )
            raise ValueError(
                f"the trace cannot identify {name}: fitted {value:.4g} with standard error {err:.2g}{hint}"
            )
    return fit


def _fit(tr: _Trace, dt_s: float, samples: int, progress: bool) -> Identification:
    """The output-error fit of a prepared trace (variable projection: ``g`` by a search,
    the rest by least squares), with standard errors from the Jacobian."""
    from tqdm.auto import tqdm

    grid = np.linspace(math.log(1e-7), math.log(0.99), 40)  # loss factors the explicit step allows
    with tqdm(
        total=len(grid) + GOLDEN_ITERS + 2, desc="identify", unit="fit", disable=not progress, leave=False
    ) as bar:

        def sse(log_a):
            bar.update(1)
            return _solve(1.0 - math.exp(log_a), tr)[0]

        values = [sse(v) for v in grid]
        i = int(np.argmin(values))
        log_a = _golden(sse, grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)], GOLDEN_ITERS)
    a = math.exp(log_a)
    g = 1.0 - a
    total, theta, starts = _solve(g, tr)
    used = int(np.count_nonzero(np.bincount(np.cumsum(tr.starts)[tr.mask] - 1)))  # stretches with a valid sample
    unknowns = 1 + len(theta) + used
    dof = samples - unknowns
    if dof < 1:
        raise ValueError(
            f"the trace has {samples} valid samples for {unknowns} unknowns (one start temperature "
            f"per stretch between missing relay states): log a longer trace or with fewer gaps"
        )
    # Jacobian in (a, theta), the start temperatures projected out; d/da by a central difference.
    h = a * 1e-4

    def simulated(block):
        return block.columns @ theta + block.offset + block.start * starts[block.segment]

    columns = (
        (here, np.column_stack([(simulated(up) - simulated(down)) / (2 * h), here.columns]))
        for here, up, down in zip(_blocks(g, tr), _blocks(1.0 - (a + h), tr), _blocks(1.0 - (a - h), tr))
    )
    jac_normal, _, _ = _projected_normal(columns, tr)
    s2 = total / dof
    try:
        cov = s2 * np.linalg.inv(jac_normal)
    except np.linalg.LinAlgError:
        cov = np.full(jac_normal.shape, np.inf)
    se = np.sqrt(np.abs(np.diag(cov)))
    return Identification(
        loss_factor=a,
        loss_factor_se=float(se[0]),
        heat_rise_c=float(theta[0]),
        heat_rise_c_se=float(se[1]),
        ambient_c=float(theta[1]) if tr.fit_ambient else float(np.mean(tr.ambient)),
        ambient_c_se=float(se[2]) if tr.fit_ambient else 0.0,
        ambient_given=not tr.fit_ambient,
        dt_s=float(dt_s),
        residual_std_c=math.sqrt(s2),
        samples=samples,
        segments=used,
    )


TEMP_UNITS = {"C": lambda t: t, "F": lambda t: (t - 32.0) * (5.0 / 9.0), "K": lambda t: t - 273.15}
TIME_UNITS = {"s": 1.0, "min": 60.0, "ms": 1e-3}
TIME_NAMES = ("time_s", "time", "timestamp", "datetime", "date_time")  # the time column, any of these (any case)
MAX_JITTER = 0.1  # a timestamp may sit this share of dt off the sampling grid; it is snapped to the grid
# A gap between two rows of more than MAX_GAP_ROWS steps per row of the log (and MAX_GAP_STEPS) is refused:
# missing samples fill a gap, and a gap of years is a wrong timestamp or two logs in one file.
MAX_GAP_ROWS, MAX_GAP_STEPS = 10, 100_000


def _numbers(cells: np.ndarray, path: Path, name: str, lines: np.ndarray, decimal_comma: bool) -> np.ndarray:
    """Cells as float64 (empty or ``nan``: NaN), parsed in one NumPy call; a bad cell is named."""
    cells = np.char.replace(cells, ",", ".") if decimal_comma else cells
    cells = np.where((cells == "") | (np.char.lower(cells) == "nan"), "nan", cells)
    try:
        return cells.astype(np.float64)
    except ValueError:
        for offset, cell in enumerate(cells):
            try:
                float(cell)
            except ValueError:
                raise ValueError(f"trace {path} row {lines[offset]} column {name}: {cell!r} is not a number") from None
        raise


def _iso_seconds(cells: np.ndarray, path: Path, name: str, lines: np.ndarray, origin: list) -> np.ndarray:
    """ISO 8601 timestamps as seconds from ``origin[0]`` (the first known one, set here when
    empty); all with a time zone or all without."""
    import datetime

    out = np.full(len(cells), np.nan)
    for offset, cell in enumerate(cells):
        if not cell:
            continue
        try:
            stamp = datetime.datetime.fromisoformat(cell.replace("Z", "+00:00"))
        except ValueError:
            raise ValueError(
                f"trace {path} row {lines[offset]} column {name}: {cell!r} is neither a number "
                f"nor an ISO 8601 timestamp"
            ) from None
        if not origin:
            origin.append(stamp)
        if (stamp.tzinfo is None) != (origin[0].tzinfo is None):
            raise ValueError(f"trace {path} column {name}: some timestamps have a time zone and some do not")
        out[offset] = (stamp - origin[0]).total_seconds()
    return out


def _onto_grid(time_s: np.ndarray, path: Path, dt_s: float | None, lines: np.ndarray):
    """Sample indices on a fixed grid: the median step (or ``dt_s``) refined by a fit of the
    times on their indices; every time must lie within ``MAX_JITTER * dt`` of its grid
    point, and no two samples may share one. Returns ``(index, dt_s)``."""
    if np.any(~np.isfinite(time_s)):
        row = lines[int(np.flatnonzero(~np.isfinite(time_s))[0])]
        raise ValueError(
            f"trace {path}: the time column must be given in every row (row {row} has none); a missing "
            f"sample is a row with its time and empty values, or no row at all"
        )
    if time_s.size < 2:
        raise ValueError(
            f"trace {path} has {time_s.size} sample(s); a trace needs at least two (and identify at "
            f"least {MIN_SAMPLES} valid ones)"
        )
    steps = np.diff(time_s)
    if np.any(steps <= 0):
        bad = lines[int(np.flatnonzero(steps <= 0)[0]) + 1]
        raise ValueError(f"trace {path}: times must increase from row to row (row {bad} does not)")
    step = float(np.median(steps)) if dt_s is None else float(dt_s)
    widest = int(np.argmax(steps))
    if steps[widest] / step > max(MAX_GAP_ROWS * time_s.size, MAX_GAP_STEPS):
        raise ValueError(
            f"trace {path}: rows {lines[widest]} and {lines[widest + 1]} are {steps[widest]:.6g} s apart "
            f"({steps[widest] / step:,.0f} steps of {step:g} s), a gap far longer than the log's {time_s.size:,} "
            f"rows: a wrong timestamp, or two logs in one file; fix the row or split the file there"
        )
    del steps
    elapsed = time_s - time_s[0]
    index = np.round(elapsed / step)
    if index[-1] > 0 and dt_s is None:  # the clock's own rate: the least-squares slope of time on index
        index_mean, elapsed_mean = float(index.mean()), float(elapsed.mean())
        spread = index - index_mean
        step = float(np.dot(spread, elapsed - elapsed_mean) / np.dot(spread, spread))
        step = float(f"{step:.12g}")  # to 12 digits: a regular clock's dt comes out round, not 119.99999999999997
        del spread
        index = np.round(elapsed / step)
    elapsed -= index * step
    off = np.abs(elapsed, out=elapsed)
    if np.any(off > MAX_JITTER * step) or np.any(np.diff(index) < 1):
        row = lines[int(np.argmax(off))]
        raise ValueError(
            f"trace {path}: the samples are not on a fixed interval (row {row} is {off.max():.3g} s off the "
            f"grid of dt {step:g} s; at most {MAX_JITTER:.0%} of dt is snapped): time_s must increase in "
            f"equal steps (dt); resample the log to a fixed interval first"
        )
    return index.astype(np.int64), step


READ_COLUMNS = ("temp_c", "relay", "ambient_c", "litres")  # the columns read_trace reads, besides the time


def _read_columns(path: Path):
    """The trace's columns as float64 arrays, read in blocks of ``CHUNK`` rows, so the memory
    is the arrays' (8 bytes a cell, and 4 for each row's line number) and not the text's.
    Returns ``(columns, lines, time_name, iso)``: ``{name: array}`` of READ_COLUMNS and the
    time column present, each row's line in the file, the time column's name (or None) and
    whether it holds ISO 8601 timestamps (then as seconds from the first)."""
    with path.open("rb") as fh:  # an upper bound on the rows, to fill arrays in place
        capacity = 1 + sum(block.count(b"\n") for block in iter(lambda: fh.read(1 << 20), b""))
    with path.open(newline="", encoding="utf-8-sig") as fh:  # utf-8-sig: a byte-order mark is no part of a name
        first_line = next((line for line in fh if line.strip()), "")
        fh.seek(0)
        delimiter = max((";", "\t", ","), key=lambda d: (first_line.count(d), d == ","))
        reader = csv.reader(fh, delimiter=delimiter)
        header_row = next((row for row in reader if row and not (len(row) == 1 and not row[0].strip())), None)
        if header_row is None:
            raise ValueError(f"trace {path} is empty; expected a header with temp_c,relay[,ambient_c][,time_s]")
        header = [h.strip().lower() for h in header_row]
        missing = [c for c in ("temp_c", "relay") if c not in header]
        if missing:
            raise ValueError(
                f"trace {path} lacks the column(s) {missing}; its header is {header_row} "
                f"(expected temp_c,relay[,ambient_c][,time_s], in any case, separated by , ; or a tab)"
            )
        time_name = next((name for name in TIME_NAMES if name in header), None)
        wanted = [name for name in (*READ_COLUMNS, time_name) if name in header]
        for name in wanted:
            if header.count(name) > 1:
                where = [i + 1 for i, h in enumerate(header) if h == name]
                raise ValueError(f"trace {path}: the column {name} appears {len(where)} times (columns {where})")
        at = {name: header.index(name) for name in wanted}
        columns = {name: np.empty(capacity) for name in wanted}
        lines = np.empty(capacity, np.int32)
        decimal_comma, iso, origin, count = delimiter != ",", False, [], 0
        block_lines, block = [], {name: [] for name in wanted}

        def flush():
            nonlocal count, iso
            if not block_lines:
                return
            numbers = np.array(block_lines, np.int32)
            end = count + len(block_lines)
            lines[count:end] = numbers
            for name in wanted:
                cells = np.array(block[name], dtype=str)
                if name == time_name and (iso or count == 0):
                    try:
                        if iso:
                            raise ValueError
                        columns[name][count:end] = _numbers(cells, path, name, numbers, decimal_comma)
                    except ValueError:
                        iso = True
                        columns[name][count:end] = _iso_seconds(cells, path, name, numbers, origin)
                else:
                    columns[name][count:end] = _numbers(cells, path, name, numbers, decimal_comma)
                block[name].clear()
            block_lines.clear()
            count = end

        for row in reader:
            if not row or (len(row) == 1 and not row[0].strip()):
                continue  # a blank line is ignored; a row of empty cells is a missing sample
            block_lines.append(reader.line_num)
            for name in wanted:
                i = at[name]
                block[name].append(row[i].strip() if i < len(row) else "")
            if len(block_lines) == CHUNK:
                flush()
        flush()
    return {name: column[:count] for name, column in columns.items()}, lines[:count], time_name, iso


def read_trace(
    path: str | Path, dt_s: float | None = None, *, temp_unit: str | None = None, time_unit: str | None = None
) -> dict:
    """Read a logged trace: a CSV with a header holding ``temp_c`` and ``relay`` columns, and
    optionally ``ambient_c`` and a time column (``time_s``, ``time``, ``timestamp``: numbers
    or ISO 8601 timestamps). Headers match in any case; the separator is ``,``, ``;`` or a
    tab, and with ``;`` or a tab a decimal comma is read as a point.

    * A row with empty cells (or ``nan``) is a missing sample; a blank line is ignored.
    * With a ``litres`` column (the trace of ``jaxheat control`` with a flow sensor), the
      steps with a draw are left out of the fit (their relay is taken as unknown): the model
      has no draw term, so only the draw-free stretches are fitted.
    * With a time column, the times are put on a fixed grid of the median step: jitter of
      up to ``MAX_JITTER`` of dt is snapped, a gap of whole steps becomes missing samples,
      and irregular sampling is refused with the row.
    * ``temp_unit`` (``C``, ``F``, ``K``) and ``time_unit`` (``s``, ``min``, ``ms``) convert
      other loggers' units. Left unset, temperatures outside water's (-10, 100) degC and a dt
      under 5 s (minutes?) or over 6 h (milliseconds?) are refused with the flag to pass.

    Returns ``dict(temp_c, relay, ambient_c or None, dt_s, missing)``; ``ValueError`` names the
    file, the row and the column of a bad cell.
    """
    path = Path(path)
    if temp_unit is not None and temp_unit not in TEMP_UNITS:
        raise ValueError(f"temp_unit must be one of {sorted(TEMP_UNITS)}, got {temp_unit!r}")
    if time_unit is not None and time_unit not in TIME_UNITS:
        raise ValueError(f"time_unit must be one of {list(TIME_UNITS)}, got {time_unit!r}")
    if dt_s is not None and not (isinstance(dt_s, (int, float)) and math.isfinite(dt_s) and dt_s > 0):
        raise ValueError(f"dt_s (--dt-s) must be a finite number of seconds > 0, got {dt_s!r}")
    try:
        values, lines, time_name, iso = _read_columns(path)
    except OSError as err:
        raise ValueError(f"cannot read trace {path}: {err.strerror or err}") from None
    except UnicodeDecodeError:
        raise ValueError(f"trace {path} is not a text CSV file (UTF-8)") from None
    time_column = values.pop(time_name) if time_name is not None else None
    if "litres" in values:  # a step with a draw does not follow the model (it has no draw term): not fitted
        drawn = np.nan_to_num(values.pop("litres"), nan=0.0) > 0
        known = np.isfinite(values["relay"])
        if np.count_nonzero(known & ~drawn) < MIN_SAMPLES and np.any(drawn):
            raise ValueError(
                f"trace {path}: {np.count_nonzero(known & drawn):,} of its {np.count_nonzero(known):,} rows with a "
                f"relay state have a draw (litres > 0), which identify leaves out (the model has no draw term), "
                f"so {np.count_nonzero(known & ~drawn)} remain and a fit needs {MIN_SAMPLES}: log stretches with no "
                f"hot water drawn"
            )
        values["relay"] = np.where(drawn, np.nan, values["relay"])
        del drawn, known
    to_c = TEMP_UNITS[temp_unit or "C"]
    for name in ("temp_c", "ambient_c"):
        if name in values:
            values[name] = to_c(values[name])
            if temp_unit is None:
                try:
                    check_temperatures(values[name], name)
                except ValueError as err:
                    raise ValueError(f"trace {path}: {err}") from None
    count = len(lines)
    if time_name is not None:
        time_column *= 1.0 if iso else TIME_UNITS[time_unit or "s"]
        index, step = _onto_grid(time_column, path, dt_s, lines)
        del time_column
        if dt_s is not None and abs(dt_s - step) > 0.01 * dt_s:
            raise ValueError(f"trace {path}: {time_name} has steps of {step:g} s, but dt_s {dt_s:g} was given")
        if time_unit is None and not iso and not 5.0 <= step <= 6 * 3600.0:
            guess = "minutes (pass --time-unit min)" if step < 5.0 else "milliseconds (pass --time-unit ms)"
            raise ValueError(
                f"trace {path}: {time_name} steps by {step:g}, which as seconds is an unusual sampling "
                f"interval: it looks like {guess}; pass --time-unit s if it is seconds"
            )
        count = int(index[-1]) + 1
        for name, column in values.items():
            full = np.full(count, np.nan)
            full[index] = column
            values[name] = full
        dt_s = step
    return dict(
        temp_c=values["temp_c"],
        relay=values["relay"],
        ambient_c=values.get("ambient_c"),
        dt_s=120.0 if dt_s is None else float(dt_s),
        missing=int(count - np.sum(np.isfinite(values["temp_c"]))),
    )
