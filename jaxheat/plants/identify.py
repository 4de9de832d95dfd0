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
import io
import math
from pathlib import Path

import numpy as np

from jaxheat.core.params import AMBIENT_C, HeaterParams, validate_params

FILL_RELAY_GAP = 3  # missing relay states between two equal known ones that are filled in
MIN_SAMPLES = 30  # valid temperature samples a fit needs, at least
MAX_RELATIVE_ERROR = 0.5  # a constant whose standard error exceeds this share of it is not identified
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
    """``z[t] = sum_{s <= j < t} g^(t-1-j) drive[j]`` with ``s`` the start of t's stretch:
    the recursion ``z[t+1] = g z[t] + drive[t]``, ``z[s] = 0``, as a parallel prefix scan
    (log2(n) passes of array arithmetic; only products with factors <= 1, so it is stable)."""
    mult = np.where(starts, 0.0, g)
    add = np.where(starts, 0.0, np.concatenate([[0.0], drive[:-1]]))
    k = 1
    while k < len(add):
        add[k:] = add[k:] + mult[k:] * add[:-k]
        mult[k:] = mult[k:] * mult[:-k]
        k *= 2
    return add


@dataclasses.dataclass(frozen=True)
class _Trace:
    """A trace prepared for the fit: valid-sample mask, stretches and the inputs."""

    y: np.ndarray  # temperatures, 0 where missing
    mask: np.ndarray  # valid temperature samples
    relay: np.ndarray  # 0/1, 0 where unknown
    ambient: np.ndarray  # known per-step ambient (unused when it is fitted)
    starts: np.ndarray  # first sample of each stretch
    segment: np.ndarray  # stretch index of each sample
    age: np.ndarray  # steps since the start of the sample's stretch
    fit_ambient: bool

    @property
    def num_segments(self) -> int:
        return int(self.segment[-1]) + 1


@dataclasses.dataclass(frozen=True)
class _Model:
    """For one ``g``: the simulated temperature ``T = columns @ theta + offset + start * x``,
    ``theta = (q, [Ta])`` and ``x`` the start temperature of each stretch."""

    columns: np.ndarray  # [n, 1 or 2]
    offset: np.ndarray  # [n]
    start: np.ndarray  # [n]: g^(age), the weight of the stretch's start temperature


def _model(g: float, tr: _Trace) -> _Model:
    start = g**tr.age
    columns = [_decay_sum(g, tr.relay, tr.starts)]
    if tr.fit_ambient:
        columns.append(1.0 - start)  # (1-g) sum g^j over the stretch so far
        offset = np.zeros_like(start)
    else:
        offset = _decay_sum(g, (1.0 - g) * tr.ambient, tr.starts)
    return _Model(np.column_stack(columns), offset, start)


def _project(values: np.ndarray, model: _Model, tr: _Trace) -> np.ndarray:
    """Columns (or a vector) less their least-squares fit by each stretch's start weight,
    over the valid samples: what is left once the start temperatures are solved for."""
    w = np.where(tr.mask, model.start, 0.0)
    den = np.bincount(tr.segment, weights=w * w, minlength=tr.num_segments)
    vals = values if values.ndim == 2 else values[:, None]
    coef = np.stack([np.bincount(tr.segment, weights=w * v, minlength=tr.num_segments) for v in vals.T], axis=1)
    coef = np.where(den[:, None] > 0, coef / np.where(den > 0, den, 1.0)[:, None], 0.0)
    out = vals - model.start[:, None] * coef[tr.segment]
    return out if values.ndim == 2 else out[:, 0]


def _solve(g: float, tr: _Trace):
    """``(sse, theta, starts, model)`` of the least-squares fit for this ``g``."""
    model = _model(g, tr)
    target = tr.y - model.offset
    a = _project(model.columns, model, tr)[tr.mask]
    b = _project(target, model, tr)[tr.mask]
    theta, *_ = np.linalg.lstsq(a, b, rcond=None)
    residual = b - a @ theta
    rest = np.where(tr.mask, target - model.columns @ theta, 0.0)
    w = np.where(tr.mask, model.start, 0.0)
    den = np.bincount(tr.segment, weights=w * w, minlength=tr.num_segments)
    starts = np.bincount(tr.segment, weights=w * rest, minlength=tr.num_segments) / np.where(den > 0, den, 1.0)
    return float(residual @ residual), theta, starts, model


def _simulate(g: float, theta, starts, tr: _Trace) -> np.ndarray:
    model = _model(g, tr)
    return model.columns @ theta + model.offset + model.start * starts[tr.segment]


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
    fit_ambient = ambient_c is None
    ambient = np.zeros_like(y) if fit_ambient else np.broadcast_to(np.asarray(ambient_c, np.float64), y.shape).copy()
    if not fit_ambient and (np.any(np.isinf(ambient)) or not np.isfinite(ambient).any()):
        raise ValueError(
            "ambient_c must be finite or NaN (missing) and have a value somewhere, got "
            f"{'inf' if np.any(np.isinf(ambient)) else 'no value'}"
        )
    if not fit_ambient:
        check_temperatures(ambient, "ambient_c")
    if not fit_ambient and np.isfinite(ambient).any() and not np.isfinite(ambient).all():
        idx = np.arange(len(ambient))
        ok = np.isfinite(ambient)
        ambient = np.interp(idx, idx[ok], ambient[ok])
    known_inputs = known_u & (fit_ambient | np.isfinite(ambient))
    relay0 = np.where(known_u, u, 0.0)
    ambient = np.where(np.isfinite(ambient), ambient, 0.0)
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
    starts = _segment_starts(known_inputs)
    segment = np.cumsum(starts) - 1
    first = np.flatnonzero(starts)
    age = np.arange(len(y)) - first[segment]
    trace = _Trace(np.where(mask, y, 0.0), mask, relay0, ambient, starts, segment, age.astype(np.float64), fit_ambient)
    fit = _fit(trace, dt_s, samples, progress)
    if fit.heat_rise_c <= 0 and not (np.all(relay0[:-1][steps_used] > 0) or not np.any(relay0[:-1][steps_used] < 1)):
        flipped = _fit(dataclasses.replace(trace, relay=np.where(known_u, 1.0 - relay0, 0.0)), dt_s, samples, False)
        if flipped.heat_rise_c > 0 and flipped.residual_std_c < fit.residual_std_c:
            raise ValueError(
                f"the relay looks inverted (1 = off): the tank warms while it reads 0 (heat rise "
                f"{flipped.heat_rise_c:.3g} C per step with the relay flipped, {fit.heat_rise_c:.3g} as "
                f"logged); flip the column, or pass --invert-relay"
            )
    noise = sensor_noise_c(y)
    if check_fit and fit.residual_std_c > 3.0 * noise + 0.05:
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
    total, theta, starts, model = _solve(g, tr)
    used = int(np.unique(tr.segment[tr.mask]).size)  # stretches with a valid sample (the others tell nothing)
    unknowns = 1 + len(theta) + used
    dof = samples - unknowns
    if dof < 1:
        raise ValueError(
            f"the trace has {samples} valid samples for {unknowns} unknowns (one start temperature "
            f"per stretch between missing relay states): log a longer trace or with fewer gaps"
        )
    # Jacobian in (a, theta), the start temperatures projected out; d/da by a central difference.
    h = a * 1e-4
    d_a = (_simulate(1.0 - (a + h), theta, starts, tr) - _simulate(1.0 - (a - h), theta, starts, tr)) / (2 * h)
    jac = _project(np.column_stack([d_a, model.columns]), model, tr)[tr.mask]
    s2 = total / dof
    try:
        cov = s2 * np.linalg.inv(jac.T @ jac)
    except np.linalg.LinAlgError:
        cov = np.full((jac.shape[1],) * 2, np.inf)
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


def _cells(rows: list[list[str]], index: int) -> np.ndarray:
    return np.array([row[index].strip() if index < len(row) else "" for row in rows], dtype=str)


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


def _timestamps(cells: np.ndarray, path: Path, name: str, lines: np.ndarray, unit_s: float, decimal_comma: bool):
    """Seconds from the first sample: numbers in ``unit_s`` seconds, or ISO 8601 timestamps."""
    import datetime

    try:
        return _numbers(cells, path, name, lines, decimal_comma) * unit_s, False
    except ValueError:
        pass
    stamps = []
    for offset, cell in enumerate(cells):
        try:
            stamps.append(datetime.datetime.fromisoformat(cell.replace("Z", "+00:00")) if cell else None)
        except ValueError:
            raise ValueError(
                f"trace {path} row {lines[offset]} column {name}: {cell!r} is neither a number "
                f"nor an ISO 8601 timestamp"
            ) from None
    known = [t for t in stamps if t is not None]
    if not known:
        return np.full(len(cells), np.nan), True
    if len({t.tzinfo is None for t in known}) > 1:
        raise ValueError(f"trace {path} column {name}: some timestamps have a time zone and some do not")
    origin = known[0]
    return np.array([np.nan if t is None else (t - origin).total_seconds() for t in stamps]), True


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
        bad = lines[int(np.flatnonzero(steps <= 0)[0]) + 1] if np.any(steps <= 0) else lines[0] if lines.size else 2
        raise ValueError(f"trace {path}: times must increase from row to row (row {bad} does not)")
    step = float(np.median(steps)) if dt_s is None else float(dt_s)
    index = np.round((time_s - time_s[0]) / step)
    if index[-1] > 0:  # the clock's own rate: a least-squares slope of time on index
        step = float(np.polyfit(index, time_s - time_s[0], 1)[0]) if dt_s is None else step
        index = np.round((time_s - time_s[0]) / step)
    off = np.abs(time_s - time_s[0] - index * step)
    if np.any(off > MAX_JITTER * step) or np.any(np.diff(index) < 1):
        row = lines[int(np.argmax(off))]
        raise ValueError(
            f"trace {path}: the samples are not on a fixed interval (row {row} is {off.max():.3g} s off the "
            f"grid of dt {step:g} s; at most {MAX_JITTER:.0%} of dt is snapped): time_s must increase in "
            f"equal steps (dt); resample the log to a fixed interval first"
        )
    return index.astype(np.int64), step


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
    try:
        with path.open(newline="") as fh:
            text = fh.read()
    except OSError as err:
        raise ValueError(f"cannot read trace {path}: {err.strerror or err}") from None
    except UnicodeDecodeError:
        raise ValueError(f"trace {path} is not a text CSV file") from None
    head = text[:4096]
    first_line = head.splitlines()[0] if head.strip() else ""
    delimiter = max((";", "\t", ","), key=lambda d: (first_line.count(d), d == ","))
    rows = list(csv.reader(io.StringIO(text), delimiter=delimiter))
    numbered = [
        (n, row) for n, row in enumerate(rows, start=1) if row and not (len(row) == 1 and not row[0].strip())
    ]  # a blank line is ignored
    if not numbered:
        raise ValueError(f"trace {path} is empty; expected a header with temp_c,relay[,ambient_c][,time_s]")
    header = [h.strip().lower() for h in numbered[0][1]]
    missing = [c for c in ("temp_c", "relay") if c not in header]
    if missing:
        raise ValueError(
            f"trace {path} lacks the column(s) {missing}; its header is {numbered[0][1]} "
            f"(expected temp_c,relay[,ambient_c][,time_s], in any case, separated by , ; or a tab)"
        )
    body = [row for _, row in numbered[1:]]  # a row of empty cells stays: it is a missing sample
    first = np.array([n for n, _ in numbered[1:]], np.int64)  # each row's line in the file, for errors
    decimal_comma = delimiter != ","
    values = {
        name: _numbers(_cells(body, header.index(name)), path, name, first, decimal_comma)
        for name in ("temp_c", "relay", "ambient_c", "litres")
        if name in header
    }
    if "litres" in values:  # a step with a draw does not follow the model (it has no draw term): not fitted
        drawn = np.nan_to_num(values.pop("litres"), nan=0.0) > 0
        values["relay"] = np.where(drawn, np.nan, values["relay"])
    to_c = TEMP_UNITS[temp_unit or "C"]
    for name in ("temp_c", "ambient_c"):
        if name in values:
            values[name] = to_c(values[name])
            if temp_unit is None:
                try:
                    check_temperatures(values[name], name)
                except ValueError as err:
                    raise ValueError(f"trace {path}: {err}") from None
    time_name = next((name for name in TIME_NAMES if name in header), None)
    count = len(body)
    if time_name is not None:
        unit_s = TIME_UNITS[time_unit or "s"]
        time_s, iso = _timestamps(_cells(body, header.index(time_name)), path, time_name, first, unit_s, decimal_comma)
        index, step = _onto_grid(time_s, path, dt_s, first)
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
