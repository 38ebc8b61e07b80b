"""`qcsim identify`: fit rig parameters to a measured run (system identification).

Data: a CSV with the columns of trajectory.csv, at the control instants t = iΔt:
  time_s, road_w_m (the road w = f_e/K), u_command_N (the commanded force, before the delay), and
  the measured signals to fit: z1_m, z2_m and, if present, w_prime_m and acc_z1_m_per_s2.
The model replays the commands (qcsim.controllers.replay) and the road (a cubic spline through its
samples, qcsim.rig.sampled_road: its error is of order (ωΔt)⁴, 4e-4 relative at 5 Hz) on the
MuJoCo rig with the candidate parameters, from rest. The figure is qcsim.outputs.identify_figure's.

Fit: box-bounded nonlinear least squares, `mujoco.minimize.least_squares` (MuJoCo's own solver; its
residual is vectorised, so each finite-difference Jacobian is one batch of n + 1 rigs through
`mujoco.rollout`), on the residuals of every fitted signal divided by that signal's RMS. The
delay d is a whole number of control periods, so it is fitted by profile: the other parameters
for each candidate l, the best l kept (its interval: the candidates whose cost is within the 95 %
F-test bound of the best).

Intervals: 95 %, from the Jacobian at the solution, cov = s²(JᵀJ)⁻¹ with s² = |r|²/(m − n)
(white-noise residuals assumed: on correlated residuals they are too narrow). A parameter whose
Jacobian column is numerically zero (nothing in the data depends on it, for instance friction on
a run that never moves) is reported as not identifiable, without a number.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from qcsim.errors import QcsimInputError
from qcsim.rig.params import PLAUSIBLE, RigParameters

REQUIRED = ("time_s", "road_w_m", "u_command_N", "z1_m", "z2_m")
OPTIONAL_SIGNALS = ("w_prime_m", "acc_z1_m_per_s2")
CONTINUOUS = tuple(name for name in PLAUSIBLE if name not in ("timestep_s", "control_period_s", "delay_s",
                                                               "gravity_m_per_s2"))
FITTABLE = (*CONTINUOUS, "delay_s")
DIVERGED_RESIDUAL = 1e3  # per sample, in units of the signal's RMS: a candidate that blows up
IDENTIFIABLE_COLUMN = 1e-9  # a Jacobian column below this fraction of the largest: not identifiable
OUTPUT_NAMES = ("identify.json", "fit.csv", "identify.png")
MIN_ROWS = 20
POOR_FIT_RATIO = 1.0  # a residual RMS beyond the signal's own RMS: the fit explains less than a zero line
TIME_JITTER = 1e-6  # of Δt: the replay puts row i at i·Δt, so a time base off by more is not these data
# A body acceleration beyond this (100 000 g) is no measurement of a rig; with DIVERGENCE_LIMIT_M
# and MAX_FORCE_N it keeps the fit's squares finite.
MAX_ACCELERATION_M_PER_S2 = 1e6


@dataclasses.dataclass(frozen=True)
class Measured:
    time_s: np.ndarray
    road_w_m: np.ndarray
    u_command_N: np.ndarray
    signals: dict  # name -> (n,) measured values
    source: str = "the data"  # where they came from, for messages


def measured_limits() -> dict:
    """{column: largest magnitude a rig can produce}: beyond these the loop calls a run diverged
    (qcsim.sim.simulation) or a road a unit mistake (qcsim.rig.roads), so a measurement beyond them
    is a wrong unit or a broken sensor, and the fit would overflow on it."""
    from qcsim.rig.roads import MAX_ROAD_M
    from qcsim.sim.simulation import DIVERGENCE_LIMIT_M, MAX_FORCE_N

    return {"road_w_m": (MAX_ROAD_M, "m"), "u_command_N": (MAX_FORCE_N, "N"), "z1_m": (DIVERGENCE_LIMIT_M, "m"),
            "z2_m": (DIVERGENCE_LIMIT_M, "m"), "w_prime_m": (DIVERGENCE_LIMIT_M, "m"),
            "acc_z1_m_per_s2": (MAX_ACCELERATION_M_PER_S2, "m/s²")}


def read_data(path) -> Measured:
    """The measured run, read by qcsim.rig.csv_input (plain decimal numbers, a header of distinct
    names, no ragged rows; FILE:LINE and the column in every message), then check_measured; also
    one line: a missing column."""
    from qcsim.rig.csv_input import read_csv

    table = read_csv(path, "--data", "the columns of trajectory.csv", header="required")
    columns = table.names
    missing = [c for c in REQUIRED if c not in columns]
    if missing:
        raise QcsimInputError("--data", str(table.path), f"a CSV with the columns {', '.join(REQUIRED)} "
                                                         f"(missing: {', '.join(missing)})")
    wanted = [*REQUIRED, *(c for c in OPTIONAL_SIGNALS if c in columns)]
    if len(table.rows) < MIN_ROWS:
        raise QcsimInputError("--data", str(table.path), f"at least {MIN_ROWS} rows (this file has {len(table.rows)})")
    arrays = dict(zip(wanted, table.numbers(wanted).T, strict=True))
    signals = {c: arrays[c] for c in ("z1_m", "z2_m", *OPTIONAL_SIGNALS) if c in arrays}
    data = Measured(arrays["time_s"], arrays["road_w_m"], arrays["u_command_N"], signals, source=str(table.path))
    check_measured(data, where=table.where)
    return data


def check_measured(data: Measured, where=None) -> None:
    """Measured data a fit can use, wherever they came from (read_data, or built in Python): at
    least MIN_ROWS rows, every column as long, finite, within measured_limits(), and a time base
    t_i = i·Δt from 0. `where(row)` names a row in messages (FILE:LINE for a file)."""
    where = where or (lambda row: f"{data.source}, row {row}")
    columns = {"time_s": data.time_s, "road_w_m": data.road_w_m, "u_command_N": data.u_command_N, **data.signals}
    n = len(np.asarray(data.time_s))
    if n < MIN_ROWS:
        raise QcsimInputError("--data", data.source, f"at least {MIN_ROWS} rows (these data have {n})")
    limits = measured_limits()
    for name, values in columns.items():
        try:
            values = np.asarray(values, dtype=float)
        except (TypeError, ValueError):
            raise QcsimInputError("--data", data.source, f"numbers in column {name}") from None
        if values.shape != (n,):
            raise QcsimInputError("--data", data.source, f"{n} values in every column, as in time_s "
                                                         f"({name} has shape {values.shape})")
        limit, unit = limits.get(name, (np.inf, ""))
        bad = np.flatnonzero(~(np.abs(values) <= limit))  # NaN compares false: refused too
        if len(bad):
            row = int(bad[0])
            allowed = "finite values" if not np.isfinite(values[row]) else \
                f"values within ±{limit:g} {unit} (what a rig can produce; check the unit)"
            raise QcsimInputError("--data", where(row), f"{allowed} in column {name} (got {values[row]:g})")
    _check_time_base(np.asarray(data.time_s, dtype=float), where)


def _check_time_base(t, where) -> None:
    """t_i = i·Δt from 0, Δt = t_1 − t_0 > 0, within TIME_JITTER·Δt at every row (not only between
    neighbours: a drift adds up); the first row off is named."""
    dt = t[1] - t[0]
    if abs(t[0]) > 1e-12 or not dt > 0:
        row = 0 if abs(t[0]) > 1e-12 else 1
    else:
        with np.errstate(over="ignore", invalid="ignore"):  # times near 1e308 overflow: refused below
            off = np.abs(t - dt * np.arange(len(t)))
        beyond = np.flatnonzero(~(off <= TIME_JITTER * dt))
        if not len(beyond):
            return
        row = int(beyond[0])
    raise QcsimInputError("--data", where(row), f"rows every control period Δt from t = 0 (time_s uniform within "
                                                f"{TIME_JITTER:g}·Δt; this row's time is {t[row]:g} s)")


def simulate_candidates(base: RigParameters, data: Measured, candidates: list[dict], *, nthread: int = 2) -> np.ndarray:
    """Each candidate (parameter overrides on `base`) replayed as one rig of one batch; returns
    (k, len(signals), n) simulated signals (NaN after a divergence)."""
    from qcsim.controllers.replay import ReplayController
    from qcsim.rig.model import build_model
    from qcsim.rig.sampled_road import SampledRoad
    from qcsim.rig.simulators import COL, MujocoRigs, ROAD_BLOCK_PERIODS
    from qcsim.sim.simulation import Noise, PerRigControllers, SensorNoise, run_loop

    rigs = [base.replace(**c) for c in candidates]
    ticks = len(data.time_s) - 1
    road = SampledRoad(data.time_s, data.road_w_m)
    plant = MujocoRigs(None, [road] * len(rigs), nthread=nthread, models=[build_model(p) for p in rigs])
    out = run_loop(plant, PerRigControllers([ReplayController(data.u_command_N) for _ in rigs]), ticks=ticks,
                   noise=Noise([SensorNoise()] * len(rigs), min(ROAD_BLOCK_PERIODS, ticks + 1)))
    sim = np.stack([out["rows"][:, :, COL[name]] for name in data.signals], axis=1)
    for k, last in enumerate(out["last"]):
        sim[k, :, last + 1:] = np.nan
    return sim


def _residuals(sim, data: Measured, scale) -> np.ndarray:
    """(k, m) residuals (simulated − measured) / RMS, signals concatenated; a divergence is large."""
    measured = np.stack(list(data.signals.values()))
    r = (sim - measured[None]) / scale[None, :, None]
    return np.nan_to_num(r, nan=DIVERGED_RESIDUAL, posinf=DIVERGED_RESIDUAL,
                         neginf=-DIVERGED_RESIDUAL).reshape(len(sim), -1)


@dataclasses.dataclass
class Identification:
    names: tuple
    estimates: dict          # name -> value, or None if not identifiable
    intervals: dict          # name -> (low, high) 95 %, or None
    identifiable: dict       # name -> bool
    residual_rms: dict       # signal -> RMS of (fitted − measured), SI units
    relative_residual: dict  # signal -> that RMS over the measured signal's RMS
    cost: float
    iterations: int
    fitted: np.ndarray       # (signals, n) at the estimates
    delay_profile: dict | None = None  # delay periods -> cost, when delay_s is fitted
    warnings: list = dataclasses.field(default_factory=list)  # signals the fit does not follow

    def as_dict(self) -> dict:
        doc = dataclasses.asdict(self)
        doc.pop("fitted")
        doc["delay_profile"] = (None if self.delay_profile is None
                                else {str(k): v for k, v in self.delay_profile.items()})
        return doc


def check_fit(names) -> tuple:
    if not names:
        raise QcsimInputError("--fit", "", "one or more parameters, comma-separated: " + ", ".join(FITTABLE))
    for name in names:
        if name not in FITTABLE:
            raise QcsimInputError("--fit", name, "rig parameters to fit: " + ", ".join(FITTABLE))
    if len(set(names)) != len(names):
        raise QcsimInputError("--fit", ",".join(names), "each parameter at most once")
    return tuple(names)


def identify(data: Measured, names, *, base: RigParameters | None = None, max_iter: int = 50, nthread: int = 2,
             max_delay_periods: int | None = None) -> Identification:
    """Fit `names` (module docstring) starting from `base` (default: the MJCF's rig).

    Checked, each one QcsimInputError naming the data: check_measured(data); rows every control
    period of `base`; no numeric failure inside the fit (an overflow, a singular matrix, a solver
    refusing a number); a fitted rig that follows the data to their end (one that diverges on them
    is no answer); every number of the result finite. A signal the fit does not follow (residual RMS beyond
    POOR_FIT_RATIO times the signal's own RMS) is named in `warnings`."""
    names = check_fit(list(names))
    check_measured(data)
    base = base or RigParameters.default()
    dt = float(data.time_s[1] - data.time_s[0])
    if abs(dt - base.control_period_s) > 1e-9:
        raise QcsimInputError("--data", data.source, f"rows every control period of the rig "
                                                     f"({base.control_period_s:g} s; these are {dt:g} s apart)")
    try:
        result = _fit(data, names, base, max_iter, nthread, max_delay_periods)
    except QcsimInputError:
        raise
    except (ArithmeticError, np.linalg.LinAlgError, ValueError) as e:  # numpy, scipy and mujoco.minimize's refusals
        raise QcsimInputError("--data", data.source, f"data the least-squares fit can use (it failed: "
                                                     f"{type(e).__name__}: {e})") from None
    _check_result(data, result)
    return result


def _check_result(data: Measured, result: Identification) -> None:
    """The fitted rig follows the data to their end, every reported number is finite (JSON has no
    NaN), and a signal the fit does not follow is named in result.warnings."""
    lost = ~np.isfinite(result.fitted).all(axis=0)
    if lost.any():
        at = float(data.time_s[int(np.argmax(lost))])
        raise QcsimInputError("--data", data.source, f"data a rig can follow: the best-fitting rig diverges on them "
                                                     f"at t = {at:.3f} s")
    numbers = [result.cost, *result.residual_rms.values(), *result.relative_residual.values(),
               *(v for v in result.estimates.values() if v is not None),
               *(v for pair in result.intervals.values() if pair is not None for v in pair)]
    if not np.all(np.isfinite(numbers)):
        raise QcsimInputError("--data", data.source, "data the least-squares fit can use (it gave numbers that are "
                                                     "not finite)")
    for name, ratio in result.relative_residual.items():
        if ratio > POOR_FIT_RATIO:
            constant = " (the measured column is constant)" if np.ptp(data.signals[name]) == 0 else ""
            result.warnings.append(f"the fit does not follow {name}{constant}: its residual RMS is {ratio:.3g} times "
                                   "the signal's RMS, so the estimates mean little")


def _fit(data: Measured, names, base: RigParameters, max_iter: int, nthread: int,
         max_delay_periods: int | None) -> Identification:
    """The fit itself (module docstring), on checked data."""
    from mujoco import minimize

    scale = np.array([max(float(np.sqrt(np.mean(np.square(v)))), 1e-15) for v in data.signals.values()])
    continuous = [n for n in names if n != "delay_s"]
    x0 = np.array([getattr(base, n) for n in continuous], dtype=float)
    low = np.array([PLAUSIBLE[n][0] for n in continuous])
    high = np.array([PLAUSIBLE[n][1] for n in continuous])
    # Each parameter's scale (1 in its unit where it starts at 0); start inside the bounds (a
    # friction of 0 sits on its bound: start it a little above).
    typical = np.where(np.abs(x0) > 0, np.abs(x0), 1.0)
    x0 = np.clip(np.where(x0 <= low, low + 0.1 * typical, x0), low, high)

    def solve(delay_periods: int):
        overrides = {"delay_s": delay_periods * base.control_period_s}

        def residual(x):  # x (n, k): k candidates, one batch
            cands = [{**overrides, **dict(zip(continuous, map(float, col), strict=True))} for col in np.atleast_2d(x.T)]
            return _residuals(simulate_candidates(base, data, cands, nthread=nthread), data, scale).T

        if not continuous:
            r = residual(np.zeros((0, 1)))[:, 0]
            return np.zeros(0), r, np.zeros((len(r), 0)), 0
        x, trace = minimize.least_squares(x0, residual, bounds=(low, high), max_iter=max_iter, verbose=0,
                                          x_scale=typical)
        r, jac = forward_jacobian(residual, x, 1e-6 * np.maximum(np.abs(x), typical))
        return x, r, jac, len(trace)

    profile = None
    best_l = base.delay_periods
    if "delay_s" in names:  # every candidate l at the start values, then again at the solution
        top = max_delay_periods if max_delay_periods is not None else max(8, 2 * base.delay_periods)
        best_l = min(_delay_profile(base, data, continuous, x0, top, scale, nthread).items(), key=lambda kv: kv[1])[0]
    x, r, jac, iterations = solve(best_l)
    if "delay_s" in names:
        profile = _delay_profile(base, data, continuous, x, top, scale, nthread)
        if min(profile, key=profile.get) != best_l:  # the solution moved the best delay: solve there
            best_l = min(profile, key=profile.get)
            x, r, jac, iterations = solve(best_l)
            profile = _delay_profile(base, data, continuous, x, top, scale, nthread)

    m, n = len(r), len(continuous) + ("delay_s" in names)
    estimates, intervals, identifiable = confidence_intervals(continuous, x, r, jac, typical,
                                                              extra_parameters=n - len(x))
    if "delay_s" in names:
        from scipy.stats import f as f_dist

        bound = profile[best_l] * (1 + n / max(m - n, 1) * f_dist.ppf(0.95, n, max(m - n, 1)))
        inside = [d for d, c in profile.items() if c <= bound]
        identifiable["delay_s"] = len(inside) < len(profile)
        dt_s = base.control_period_s
        estimates["delay_s"] = best_l * dt_s if identifiable["delay_s"] else None
        intervals["delay_s"] = (min(inside) * dt_s, max(inside) * dt_s) if identifiable["delay_s"] else None
    fitted = _fitted(base, data, continuous, x, best_l, nthread)
    measured = np.stack(list(data.signals.values()))
    rms = np.sqrt(np.nanmean(np.square(fitted - measured), axis=1))
    signals = list(data.signals)
    return Identification(names, estimates, intervals, identifiable, dict(zip(signals, map(float, rms), strict=True)),
                          dict(zip(signals, map(float, rms / scale), strict=True)), float(r @ r), iterations, fitted,
                          profile)


def at_bounds(names, x, low, high) -> dict:
    """Which estimates sit on a bound of the box (their intervals, from the Jacobian, mean little)."""
    span = np.maximum(np.asarray(high) - np.asarray(low), 1e-300)
    return {n: ("lower" if v - lo <= 1e-6 * s else "upper" if hi - v <= 1e-6 * s else None)
            for n, v, lo, hi, s in zip(names, x, low, high, span, strict=True)}


def forward_jacobian(residual, x, steps):
    """The residual at x and its forward-difference Jacobian, from one batch of n + 1 points
    (`residual` vectorised as mujoco.minimize's: (n, k) points → (m, k))."""
    probes = np.column_stack([x] + [x + np.eye(len(x))[j] * steps[j] for j in range(len(x))])
    rs = residual(probes)
    return rs[:, 0], (rs[:, 1:] - rs[:, :1]) / np.asarray(steps)[None, :]


def confidence_intervals(names, x, r, jac, typical, *, extra_parameters: int = 0):
    """95 % intervals from the Jacobian at the solution (module docstring): (estimates, intervals,
    identifiable), each a dict by name; None for a parameter nothing depends on."""
    m, n = len(r), len(x) + extra_parameters
    s2 = float(r @ r) / max(m - n, 1)
    estimates, intervals, identifiable = {}, {}, {}
    if not len(x):
        return estimates, intervals, identifiable
    column = np.linalg.norm(jac * np.asarray(typical)[None, :], axis=0)  # sensitivity per typical change
    ok = column > IDENTIFIABLE_COLUMN * max(column.max(), 1e-300)
    cov = np.full((len(x), len(x)), np.nan)
    if ok.any():
        sub = jac[:, ok]
        try:
            cov[np.ix_(ok, ok)] = s2 * np.linalg.inv(sub.T @ sub)
        except np.linalg.LinAlgError:
            ok[:] = False
    for j, name in enumerate(names):
        identifiable[name] = bool(ok[j] and np.isfinite(cov[j, j]) and cov[j, j] >= 0)
        if identifiable[name]:
            half = 1.96 * math.sqrt(cov[j, j])
            estimates[name], intervals[name] = float(x[j]), (float(x[j] - half), float(x[j] + half))
        else:
            estimates[name], intervals[name] = None, None
    return estimates, intervals, identifiable


def _delay_profile(base, data, continuous, x, top, scale, nthread) -> dict:
    """The cost |r|² for each delay of 0..top periods with the other parameters at x (one run each:
    a batch shares one delay line)."""
    fixed = dict(zip(continuous, map(float, x), strict=True))
    costs = {}
    for periods in range(top + 1):
        r = _residuals(simulate_candidates(base, data, [{"delay_s": periods * base.control_period_s, **fixed}],
                                           nthread=0), data, scale)[0]
        costs[periods] = float(r @ r)
    return costs


def _fitted(base, data, continuous, x, delay_periods, nthread):
    overrides = {"delay_s": delay_periods * base.control_period_s, **dict(zip(continuous, map(float, x), strict=True))}
    return simulate_candidates(base, data, [overrides], nthread=nthread)[0]


def write_outputs(folder, data: Measured, result: Identification, command_line=None) -> None:
    """identify.json, fit.csv (measured and fitted signals), identify.png."""
    from qcsim.outputs.folders import write_columns_csv, write_json
    from qcsim.outputs.identify_figure import plot_fit

    write_json(folder / "identify.json", {**result.as_dict(), "command_line": command_line})
    columns = {"time_s": data.time_s}
    for name, fitted in zip(data.signals, result.fitted, strict=True):
        columns[f"measured_{name}"] = data.signals[name]
        columns[f"fitted_{name}"] = fitted
    write_columns_csv(folder / "fit.csv", columns)
    plot_fit(data.time_s, data.signals, result.fitted, {n: result.estimates[n] for n in result.names},
             folder / "identify.png")
