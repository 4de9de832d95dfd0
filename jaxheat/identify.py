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

from jaxheat.params import PARAM_FIELDS, HeaterParams, validate_params

FILL_RELAY_GAP = 3  # missing relay states between two equal known ones that are filled in
MIN_SAMPLES = 30  # valid temperature samples a fit needs, at least
MAX_RELATIVE_ERROR = 0.5  # a constant whose standard error exceeds this share of it is not identified
TRACE_COLUMNS = ("temp_c", "relay", "ambient_c", "time_s")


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
            u[left + 1:right] = u[left]
    return u


def _segments(valid_inputs: np.ndarray) -> list[tuple[int, int]]:
    """``[(start, stop)]``: runs of samples whose transitions all have known inputs.

    Sample t+1 follows sample t when the relay (and ambient) of step t is known."""
    cuts = [0]
    for t in range(len(valid_inputs) - 1):
        if not valid_inputs[t]:
            cuts.append(t + 1)
    cuts.append(len(valid_inputs))
    return [(a, b) for a, b in zip(cuts[:-1], cuts[1:]) if b > a]


def _basis(g: float, relay, ambient, segments, fit_ambient: bool):
    """Columns of the simulated temperature, linear in the parameters for this ``g``.

    Returns ``(columns [N, p], offset [N])`` with ``T = columns @ theta + offset`` and
    ``theta = (q, [Ta], start temperature of each segment)``.
    """
    n = len(relay)
    p = 1 + fit_ambient + len(segments)
    cols = np.zeros((n, p))
    offset = np.zeros(n)
    for k, (start, stop) in enumerate(segments):
        state = np.zeros(p)
        state[1 + fit_ambient + k] = 1.0
        off = 0.0
        for t in range(start, stop):
            cols[t], offset[t] = state, off
            if t + 1 < stop:
                drive = np.zeros(p)
                drive[0] = relay[t]
                if fit_ambient:
                    drive[1] = 1.0 - g
                    off = g * off
                else:
                    off = g * off + (1.0 - g) * ambient[t]
                state = g * state + drive
    return cols, offset


def _solve(g, y, mask, relay, ambient, segments, fit_ambient):
    cols, offset = _basis(g, relay, ambient, segments, fit_ambient)
    a, b = cols[mask], y[mask] - offset[mask]
    theta, *_ = np.linalg.lstsq(a, b, rcond=None)
    residual = b - a @ theta
    return float(residual @ residual), theta, cols, offset


def _golden(f, lo: float, hi: float, iters: int = 60) -> float:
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


def identify(temp_c, relay, *, dt_s: float = 120.0, ambient_c=None) -> Identification:
    """Fit ``loss_factor``, ``heat_rise_c`` and (when ``ambient_c`` is None) the ambient.

    ``temp_c[t]`` is the water temperature sampled at the start of step t (NaN: missing),
    ``relay[t]`` the heater state during step t (0 or 1; NaN: unknown), ``ambient_c`` a
    known constant, a per-step array, or None to fit it. ``ValueError`` says which
    constant a trace cannot identify and why.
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
    u = _fill_relay(u)
    known_u = np.isfinite(u)
    fit_ambient = ambient_c is None
    ambient = np.zeros_like(y) if fit_ambient else np.broadcast_to(np.asarray(ambient_c, np.float64), y.shape).copy()
    if not fit_ambient and (np.any(np.isinf(ambient)) or not np.isfinite(ambient).any()):
        raise ValueError("ambient_c must be finite or NaN (missing) and have a value somewhere, got "
                         f"{'inf' if np.any(np.isinf(ambient)) else 'no value'}")
    if not fit_ambient and np.isfinite(ambient).any() and not np.isfinite(ambient).all():
        idx = np.arange(len(ambient))
        ok = np.isfinite(ambient)
        ambient = np.interp(idx, idx[ok], ambient[ok])
    known_inputs = known_u & (fit_ambient | np.isfinite(ambient))
    relay0 = np.where(known_u, u, 0.0)
    ambient = np.where(np.isfinite(ambient), ambient, 0.0)
    mask = np.isfinite(y)
    segments = [(a, b) for a, b in _segments(known_inputs) if mask[a:b].any()]  # others tell nothing
    samples = int(mask.sum())
    if samples < MIN_SAMPLES:
        raise ValueError(f"the trace has {samples} valid temperature samples; identification needs at least {MIN_SAMPLES}")
    steps_used = known_inputs[:-1]
    if not np.any(relay0[:-1][steps_used] > 0):
        raise ValueError("the relay is never on in the trace: heat_rise_c cannot be identified "
                         "(log a stretch with the heater running)")
    if fit_ambient and np.all(relay0[:-1][steps_used] > 0):
        raise ValueError("the relay is always on in the trace: the losses cannot be told from the heating "
                         "with the ambient unknown (log a stretch with the heater off, or give ambient_c)")
    if not fit_ambient and np.nanmax(np.abs(y - ambient)) < 2.0:
        raise ValueError("the temperature never moves more than 2 degC away from ambient: the loss factor cannot "
                         "be identified (log a stretch with the tank hot)")
    y0 = np.where(mask, y, 0.0)

    def sse(log_a):
        return _solve(1.0 - math.exp(log_a), y0, mask, relay0, ambient, segments, fit_ambient)[0]

    grid = np.linspace(math.log(1e-7), math.log(0.99), 48)  # loss factors the explicit step allows
    values = [sse(v) for v in grid]
    i = int(np.argmin(values))
    log_a = _golden(sse, grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)])
    a = math.exp(log_a)
    total, theta, cols, offset = _solve(1.0 - a, y0, mask, relay0, ambient, segments, fit_ambient)
    dof = samples - (len(theta) + 1)
    if dof < 1:
        raise ValueError(f"the trace has {samples} valid samples for {len(theta) + 1} unknowns (one start temperature "
                         f"per stretch between missing relay states): log a longer trace or with fewer gaps")
    # Jacobian of the simulated temperatures in (a, theta); d/da by a central difference.
    h = a * 1e-4
    plus = _basis(1.0 - (a + h), relay0, ambient, segments, fit_ambient)
    minus = _basis(1.0 - (a - h), relay0, ambient, segments, fit_ambient)
    d_a = ((plus[0] @ theta + plus[1]) - (minus[0] @ theta + minus[1])) / (2 * h)
    jac = np.column_stack([d_a, cols])[mask]
    s2 = total / dof
    try:
        cov = s2 * np.linalg.inv(jac.T @ jac)
    except np.linalg.LinAlgError:
        cov = np.full((jac.shape[1],) * 2, np.inf)
    se = np.sqrt(np.abs(np.diag(cov)))
    q = float(theta[0])
    result = Identification(
        loss_factor=a, loss_factor_se=float(se[0]), heat_rise_c=q, heat_rise_c_se=float(se[1]),
        ambient_c=float(theta[1]) if fit_ambient else float(np.mean(ambient)),
        ambient_c_se=float(se[2]) if fit_ambient else 0.0, ambient_given=not fit_ambient, dt_s=float(dt_s),
        residual_std_c=math.sqrt(s2), samples=samples, segments=len(segments))
    for name, value, err in (("heat_rise_c", q, se[1]), ("loss_factor", a, se[0])):
        if not (value > 0 and np.isfinite(err) and err <= MAX_RELATIVE_ERROR * value):
            hint = (" with the ambient unknown: give ambient_c (--ambient-c), or log the tank cooling over a wider "
                    "range of temperatures" if fit_ambient and name == "loss_factor" else
                    ": log a longer trace with more heating and cooling")
            raise ValueError(f"the trace cannot identify {name}: fitted {value:.4g} with standard error {err:.2g}{hint}")
    return result


def read_trace(path: str | Path, dt_s: float | None = None) -> dict:
    """Read a trace CSV with a header: ``temp_c`` and ``relay`` columns, optional ``ambient_c``
    and ``time_s`` (equally spaced; gives dt). Empty cells and ``nan`` are missing values.

    Returns ``dict(temp_c, relay, ambient_c or None, dt_s)``; ``ValueError`` names the file,
    the row and the column of a bad cell.
    """
    path = Path(path)
    try:
        with path.open(newline="") as fh:
            rows = list(csv.reader(fh))
    except OSError as err:
        raise ValueError(f"cannot read trace {path}: {err.strerror or err}") from None
    except UnicodeDecodeError:
        raise ValueError(f"trace {path} is not a text CSV file") from None
    if not rows:
        raise ValueError(f"trace {path} is empty; expected a header with temp_c,relay[,ambient_c][,time_s]")
    header = [h.strip() for h in rows[0]]
    missing = [c for c in ("temp_c", "relay") if c not in header]
    if missing:
        raise ValueError(f"trace {path} lacks the column(s) {missing}; its header is {header} "
                         f"(expected temp_c,relay[,ambient_c][,time_s])")
    columns = {name: [] for name in TRACE_COLUMNS if name in header}
    for number, row in enumerate(rows[1:], start=2):
        if not any(cell.strip() for cell in row):
            continue
        for name in columns:
            cell = row[header.index(name)].strip() if header.index(name) < len(row) else ""
            try:
                columns[name].append(float(cell) if cell else math.nan)
            except ValueError:
                raise ValueError(f"trace {path} row {number} column {name}: {cell!r} is not a number") from None
    values = {name: np.asarray(v) for name, v in columns.items()}
    if "time_s" in values:
        time = values["time_s"]
        if np.any(~np.isfinite(time)):
            raise ValueError(f"trace {path}: time_s must be given in every row (a missing sample is a row with "
                             f"its time and empty values)")
        steps = np.diff(time)
        if time.size < 2 or np.any(steps <= 0) or np.ptp(steps) > 0.01 * np.mean(steps):
            raise ValueError(f"trace {path}: time_s must increase in equal steps (dt), got steps from "
                             f"{steps.min() if steps.size else 0:g} to {steps.max() if steps.size else 0:g} s")
        if dt_s is not None and abs(dt_s - float(np.mean(steps))) > 0.01 * dt_s:
            raise ValueError(f"trace {path}: time_s has steps of {np.mean(steps):g} s, but dt_s {dt_s:g} was given")
        dt_s = float(np.mean(steps))
    return dict(temp_c=values["temp_c"], relay=values["relay"], ambient_c=values.get("ambient_c"),
                dt_s=120.0 if dt_s is None else float(dt_s))


def thermostat_log(tank: dict, *, steps: int = 720, t0_c: float = 15.0, low_c: float = 55.0, high_c: float = 60.0,
                   noise_c: float = 0.3, quantum_c: float = 0.5, missing: float = 0.05, seed: int = 0) -> dict:
    """A synthetic log to try :func:`identify` on: a thermostat (on below ``low_c``, off above
    ``high_c``) run for ``steps`` on the NumPy reference env with the tank ``tank`` (HeaterParams
    fields), read by a sensor with Gaussian noise ``noise_c``, rounding to ``quantum_c`` and a
    share ``missing`` of rows lost (temperature and relay NaN).

    Returns ``dict(temp_c, relay, true_temp_c)`` as arrays of length ``steps``.
    """
    from jaxheat.reference import ReferenceHeaterEnv

    unknown = set(tank) - set(PARAM_FIELDS)
    if unknown:
        raise ValueError(f"unknown HeaterParams field(s) {sorted(unknown)}")
    env = ReferenceHeaterEnv(t0_c=t0_c, target_c=high_c, deadline_steps=steps, **tank)
    env.reset(seed=seed)
    temps, relay, on = [], [], 0
    for _ in range(steps):
        temps.append(env.temp)
        on = 1 if env.temp < low_c else 0 if env.temp > high_c else on
        relay.append(on)
        env.step(on)
    rng = np.random.default_rng(seed)
    true_temp = np.array(temps)
    y = true_temp + rng.normal(0.0, noise_c, steps) if noise_c > 0 else true_temp.copy()
    if quantum_c > 0:
        y = np.round(y / quantum_c) * quantum_c
    u = np.array(relay, float)
    gone = rng.random(steps) < missing
    y[gone], u[gone] = np.nan, np.nan
    return dict(temp_c=y, relay=u, true_temp_c=true_temp)
