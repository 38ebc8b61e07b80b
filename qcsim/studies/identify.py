"""`qcsim identify`: fit rig parameters to a measured run (system identification).

Data: a CSV with the columns of trajectory.csv, at the control instants t = iΔt:
  time_s, road_w_m (the road w = f_e/K), u_command_N (the commanded force, before the delay), and
  the measured signals to fit: z1_m, z2_m and, if present, w_prime_m and acc_z1_m_per_s2.
The model replays the commands (qcsim.controllers.replay) and the road (a cubic spline through its
samples, qcsim.rig.sampled_road: its error is of order (ωΔt)⁴, 4e-4 relative at 5 Hz) on the
MuJoCo rig with the candidate parameters, from rest. The figure is qcsim.outputs.identify_figure's.

Fit: every candidate rig is a run of the batch engine (qcsim.sim.batch.run_batch, the one `run`
and `sweep` use: candidate_configs). The delay d = l·Δt is discrete in the loop, so it is searched
over whole periods, l in delay_range (0 to max(8, 2 × the starting rig's)), with the other
parameters fitted at each l; where a pole friction is fitted (its Coulomb kink makes the cost
non-smooth) from several starts (`starts`: seeded, deterministic). A replay through a delay of l
periods is the replay of the commands shifted by l through none (shifted_commands; bit for bit),
so every (delay, start) is one rig of the same batch: Levenberg–Marquardt steps for all of them
together (`_scan`, on the first SCAN_WINDOW_S of the data), then the best refined on all of it by
box-bounded nonlinear least squares, `mujoco.minimize.least_squares` (MuJoCo's own solver; its
residual is vectorised, so each finite-difference Jacobian is one batch of n + 1 rigs), on the
residuals of every fitted signal divided by that signal's RMS. The delay's interval: the delays
whose scan cost is within the 95 % F-test bound of the best.

Verdict (`judge`): fit_quality "good" when every signal's residual RMS is at most GOOD_FIT_RESIDUAL
of its RMS and the best delay is not the longest searched; else "poor", with `verdict` saying why
and every interval None (`intervals_meaningful` False): the command line warns and exits 1.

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
# The verdict (fit_quality): "good" when every fitted signal's residual RMS is at most this fraction
# of its RMS (the data explained to within 5 %: noise and spline error are far below it), and the
# best delay is not the last one searched; else "poor" (a warning, exit 1, no intervals).
GOOD_FIT_RESIDUAL = 0.05
FRICTIONS = ("pole_friction_z1_N", "pole_friction_z2_N")
FRICTION_STARTS = (0.25, 1.0)  # the extra starts' frictions, times the RMS commanded force
START_SPREAD = 2.0  # the extra starts' other parameters: within this factor of their start, log-uniform
START_SEED = 0
# The search: every delay from every start, Levenberg–Marquardt for SCAN_ITERATIONS steps on the
# first SCAN_WINDOW_S of the data (all in one batch per step); the best then refined on all of it.
SCAN_WINDOW_S = 4.0
SCAN_ITERATIONS = 10
# Forward differences of every Jacobian (the scan's, the refinement's, the intervals'): this times
# max(|x|, its start). The refinement once took mujoco.minimize's own 1.5e-8, below the solver's noise
# on a pole friction: its Jacobian was noise there, every step was refused, and it spent 110 rigs
# raising its regulariser to the limit before it stopped where it began.
FD_STEP = 1e-6
# The refinement's regulariser grows by this factor per refused step (mujoco.minimize's default is
# 10^0.1). Started at an optimum the scan already found, the friction's solver noise refuses step
# after step until the step is ~1e-9: fitting a pole friction with the damping, one Armijo search
# tried 72 steps at 10^0.1 (148 rigs in all), 13 at 10 (89 rigs), the same estimates to 5 digits.
MU_FACTOR = 10.0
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


def _replay(plant, u_N):
    """The batch engine's controller of a candidate: the measured commands replayed (a factory of
    qcsim.sim.plugins' form; `plant` unused: the commands are the data's)."""
    from qcsim.controllers.replay import ReplayController

    return ReplayController(u_N)


def _measured_road(t_s, w_m):
    """The batch engine's road of a candidate: the measured road through its samples (a user road's
    factory, qcsim.sim.user_code)."""
    from qcsim.rig.sampled_road import SampledRoad

    return SampledRoad(t_s, w_m)


def shifted_commands(u_N, periods: int) -> np.ndarray:
    """The commands as a rig with a delay of `periods` control periods applies them: u[i − l], 0 for
    i < l (the delay line starts empty). A replay of an open-loop command sequence through a delay
    of l periods is the replay of these through none (tested), so candidates of every delay run
    as rigs of one batch (the batch engine shares one delay line)."""
    u = np.asarray(u_N, dtype=float)
    return np.concatenate([np.zeros(min(periods, len(u))), u[:max(len(u) - periods, 0)]])


def candidate_configs(base: RigParameters, data: Measured, candidates: list[dict], *, ticks: int | None = None,
                      shift: bool = True) -> list:
    """Each candidate (rig parameter overrides on `base`, delay_s among them or not) as a RunConfig
    of the batch engine (qcsim.sim.batch): the replayed commands as its controller, the measured
    road as its road, the first `ticks` control periods of the data (default all). shift: realise
    the delay by shifting the commands (shifted_commands) on a rig without one, so that every
    candidate fits in one batch; False: the rig's own delay line, the commands as measured."""
    from qcsim.sim import plugins, user_code
    from qcsim.sim.config import ControlConfig, RunConfig

    ticks = len(data.time_s) - 1 if ticks is None else ticks
    dt = base.control_period_s
    road = {"kind": plugins.spec_of(_measured_road, user_code.ROADS),
            "options": {"t_s": data.time_s[:ticks + 1].tolist(), "w_m": data.road_w_m[:ticks + 1].tolist()}}
    method = plugins.spec_of(_replay)
    configs = []
    for c in candidates:
        rig = base.replace(**c)
        u, periods = data.u_command_N[:ticks + 1], ticks
        if shift:
            # One period more, its sample dropped: the last sample's acceleration is the force from
            # then on, which a delay line holds (u[n + 1 − l]) and a rig without one takes from the
            # next command. Bit for bit the delayed replay for l >= 1 (tested).
            lag = rig.delay_periods
            u = shifted_commands(data.u_command_N[:ticks + 1], lag)
            u = np.append(u, data.u_command_N[ticks + 1 - lag] if lag >= 1 else u[-1])
            rig, periods = rig.replace(delay_s=0.0), ticks + 1
        configs.append(RunConfig(method=method, duration_s=periods * dt, road=road, rig=rig,
                                 control=ControlConfig(options={"u_N": u.tolist()})))
    return configs


def simulate_candidates(base: RigParameters, data: Measured, candidates: list[dict], *, nthread: int = 2,
                        ticks: int | None = None, shift: bool = True) -> np.ndarray:
    """Each candidate (parameter overrides on `base`) replayed as one rig of one batch of the batch
    engine (qcsim.sim.batch.run_batch; candidate_configs); returns (k, len(signals), ticks + 1)
    simulated signals (NaN after a divergence)."""
    from qcsim.sim.batch import run_batch

    ticks = len(data.time_s) - 1 if ticks is None else ticks
    configs = candidate_configs(base, data, candidates, ticks=ticks, shift=shift)
    sim = np.full((len(configs), len(data.signals), ticks + 1), np.nan)
    for k, result in enumerate(run_batch(configs, nthread=nthread)):
        columns = result.trajectory.columns
        for j, name in enumerate(data.signals):
            kept = columns[name][:ticks + 1]
            sim[k, j, :len(kept)] = kept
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
    fit_quality: str = "good"  # the verdict: "good" or "poor" (GOOD_FIT_RESIDUAL)
    intervals_meaningful: bool = True  # False on a poor fit: `intervals` are all None then
    verdict: str | None = None  # on a poor fit, why (the command line's warning line)
    search: dict = dataclasses.field(default_factory=dict)  # the delays, starts and scan of the search

    def as_dict(self) -> dict:
        doc = dataclasses.asdict(self)
        doc.pop("fitted")
        doc["fit_quality_rule"] = (f"good: every signal's residual RMS at most {GOOD_FIT_RESIDUAL:g} of its RMS and "
                                   "the delay not the last searched; else poor (no intervals)")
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
             max_delay_periods: int | None = None, progress=None) -> Identification:
    """Fit `names` (module docstring) starting from `base` (default: the MJCF's rig).

    Checked, each one QcsimInputError naming the data: check_measured(data); rows every control
    period of `base`; no numeric failure inside the fit (an overflow, a singular matrix, a solver
    refusing a number); a fitted rig that follows the data to their end (one that diverges on them
    is no answer); every number of the result finite. A signal the fit does not follow (residual RMS beyond
    POOR_FIT_RATIO times the signal's own RMS) is named in `warnings`; the verdict is `judge`'s.
    progress: called with no argument after each batch the fit simulates (a progress bar's)."""
    names = check_fit(list(names))
    check_measured(data)
    base = base or RigParameters.default()
    dt = float(data.time_s[1] - data.time_s[0])
    if abs(dt - base.control_period_s) > 1e-9:
        raise QcsimInputError("--data", data.source, f"rows every control period of the rig "
                                                     f"({base.control_period_s:g} s; these are {dt:g} s apart)")
    try:
        result = _fit(data, names, base, max_iter, nthread, max_delay_periods, progress)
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
    judge(result)


def judge(result: Identification) -> None:
    """The verdict (GOOD_FIT_RESIDUAL): result.fit_quality; on a poor fit result.verdict says why, and
    the intervals set to None with intervals_meaningful False (from a model that does not explain
    the data, the Jacobian's intervals say nothing)."""
    worst = max(result.relative_residual, key=result.relative_residual.get)
    ratio = result.relative_residual[worst]
    reasons = []
    if ratio > GOOD_FIT_RESIDUAL:
        reasons.append(f"its residual RMS reaches {100 * ratio:.3g} % of {worst}'s RMS (a good fit stays within "
                       f"{100 * GOOD_FIT_RESIDUAL:g} % on every signal)")
    if result.search.get("delay_at_top_of_range"):
        top = result.search["delays_periods"][1]
        reasons.append(f"the best delay is the longest searched ({top} periods): a longer one may fit better")
    if not reasons:
        result.fit_quality, result.intervals_meaningful = "good", True
        return
    result.fit_quality, result.intervals_meaningful = "poor", False
    result.intervals = {name: None for name in result.intervals}
    result.verdict = ("the fit does not explain the data: " + "; ".join(reasons) + ". The estimates are the "
                      "best-fitting values of a model that does not fit these data, and have no intervals")


def delay_range(base: RigParameters, max_delay_periods: int | None = None) -> range:
    """The delays searched, whole control periods: 0 to max_delay_periods, default
    max(8, 2 × the starting rig's periods)."""
    top = max_delay_periods if max_delay_periods is not None else max(8, 2 * base.delay_periods)
    return range(0, top + 1)


def starts(base: RigParameters, data: Measured, continuous) -> np.ndarray:
    """The starting points of the fit, (S, n): the starting rig's values (a value on its lower
    bound, friction 0 for instance, moved 10 % of its scale inside). Where a pole friction is
    fitted (Coulomb friction makes the cost non-smooth: a fit can stop at a kink) EXTRA_STARTS more:
    each friction at FRICTION_STARTS times the RMS commanded force (the force scale of the data),
    every other parameter drawn log-uniform within a factor START_SPREAD of its start
    (numpy.random.default_rng(START_SEED): deterministic)."""
    low = np.array([PLAUSIBLE[n][0] for n in continuous])
    high = np.array([PLAUSIBLE[n][1] for n in continuous])
    x0 = np.array([getattr(base, n) for n in continuous], dtype=float)
    typical = np.where(np.abs(x0) > 0, np.abs(x0), 1.0)
    x0 = np.clip(np.where(x0 <= low, low + 0.1 * typical, x0), low, high)
    points = [x0]
    if any(n in FRICTIONS for n in continuous):
        rng = np.random.default_rng(START_SEED)
        force = max(float(np.sqrt(np.mean(np.square(data.u_command_N)))), 1e-3)
        for fraction in FRICTION_STARTS:
            spread = np.exp(rng.uniform(-np.log(START_SPREAD), np.log(START_SPREAD), len(x0)))
            x = np.where([n in FRICTIONS for n in continuous], fraction * force, x0 * spread)
            points.append(np.clip(x, low, high))
    return np.array(points)


def _scan(base, data, continuous, delays, x_starts, scale, ticks, iterations, nthread, progress):
    """Levenberg–Marquardt from every start at every delay together (one batch of the batch engine per
    step, every candidate a rig: shifted_commands), on the first `ticks` periods of the data.
    Returns (cost (L, S), x (L, S, n)) after `iterations` steps (or sooner, when no problem moves)."""
    low = np.array([PLAUSIBLE[n][0] for n in continuous])
    high = np.array([PLAUSIBLE[n][1] for n in continuous])
    typical = np.where(np.abs(x_starts[0]) > 0, np.abs(x_starts[0]), 1.0)
    dt = base.control_period_s
    problems = [(lag, s) for lag in delays for s in range(len(x_starts))]
    x = np.array([x_starts[s] for _, s in problems])
    lam = np.full(len(problems), 1e-3)
    n = len(continuous)

    def evaluate(points, which):
        cands = [{"delay_s": problems[p][0] * dt, **dict(zip(continuous, map(float, pt), strict=True))}
                 for p, pt in zip(which, points, strict=True)]
        sim = simulate_candidates(base, data, cands, nthread=nthread, ticks=ticks)
        if progress is not None:
            progress()
        return _residuals(sim, data_prefix, scale), ~np.isfinite(sim).all(axis=(1, 2))

    data_prefix = dataclasses.replace(data, signals={k: v[:ticks + 1] for k, v in data.signals.items()})
    everyone = np.arange(len(problems))
    r, _ = evaluate(x, everyone)
    cost = np.einsum("km,km->k", r, r)
    active = np.ones(len(problems), dtype=bool)
    for _ in range(iterations if n else 0):
        which = np.flatnonzero(active)
        if not len(which):
            break
        steps = FD_STEP * np.maximum(np.abs(x[which]), typical)
        probes = np.concatenate([x[which] + np.eye(n)[j] * steps[:, j:j + 1] for j in range(n)])
        rp = evaluate(probes, np.tile(which, n))[0].reshape(n, len(which), -1)
        trial = np.empty((len(which), n))
        for i, p in enumerate(which):
            jac = ((rp[:, i] - r[p][None]) / steps[i][:, None]).T * typical[None]  # scaled: d r / d (x/typical)
            g, h = jac.T @ r[p], jac.T @ jac
            delta = np.linalg.lstsq(h + lam[p] * np.diag(np.maximum(np.diag(h), 1e-12)), -g, rcond=None)[0]
            trial[i] = np.clip(x[p] + delta * typical, low, high)
        rt, lost = evaluate(trial, which)
        # a rig that diverges is no answer, however small its capped residual (_check_result)
        ct = np.where(lost, np.inf, np.einsum("km,km->k", rt, rt))
        better = ct < cost[which]
        moved = ~(np.abs(cost[which] - ct) <= 1e-10 * np.maximum(cost[which], 1e-300))
        for i, p in enumerate(which):
            if better[i]:
                x[p], r[p], cost[p], lam[p] = trial[i], rt[i], ct[i], lam[p] / 5
            else:
                lam[p] *= 10
            active[p] = bool(moved[i]) and lam[p] < 1e12
    shape = (len(delays), len(x_starts))
    return cost.reshape(shape), x.reshape(*shape, n)


def _fit(data: Measured, names, base: RigParameters, max_iter: int, nthread: int,
         max_delay_periods: int | None, progress=None) -> Identification:
    """The fit itself (module docstring), on checked data."""
    from mujoco import minimize

    scale = np.array([max(float(np.sqrt(np.mean(np.square(v)))), 1e-15) for v in data.signals.values()])
    continuous = [n for n in names if n != "delay_s"]
    low = np.array([PLAUSIBLE[n][0] for n in continuous])
    high = np.array([PLAUSIBLE[n][1] for n in continuous])
    x_starts = starts(base, data, continuous)
    typical = np.where(np.abs(x_starts[0]) > 0, np.abs(x_starts[0]), 1.0)
    ticks = len(data.time_s) - 1
    dt = base.control_period_s
    delays = list(delay_range(base, max_delay_periods)) if "delay_s" in names else [base.delay_periods]
    scan_ticks = min(ticks, max(round(SCAN_WINDOW_S / dt), MIN_ROWS))
    cost, xs = _scan(base, data, continuous, delays, x_starts, scale, scan_ticks, SCAN_ITERATIONS, nthread, progress)
    li, si = np.unravel_index(int(np.argmin(cost)), cost.shape)
    best_l = delays[li]
    overrides = {"delay_s": best_l * dt}

    def residual(x):  # x (n, k): k candidates, one batch
        cands = [{**overrides, **dict(zip(continuous, map(float, col), strict=True))} for col in np.atleast_2d(x.T)]
        out = _residuals(simulate_candidates(base, data, cands, nthread=nthread), data, scale).T
        if progress is not None:
            progress()
        return out

    def jacobian(x, r):  # mujoco.minimize's (n, 1) and (m, 1): the scan's forward differences, inward at a bound
        x = x[:, 0]
        steps = FD_STEP * np.maximum(np.abs(x), typical) * np.where(x > 0.5 * (low + high), -1.0, 1.0)
        return forward_jacobian(residual, x, steps, r=r[:, 0])[1]

    if continuous:
        x, trace = minimize.least_squares(xs[li, si], residual, bounds=(low, high), jacobian=jacobian,
                                          max_iter=max_iter, verbose=0, x_scale=typical,
                                          mu_factor=MU_FACTOR)
        iterations = len(trace)
        lost = ~np.isfinite(_fitted(base, data, continuous, x, best_l, nthread)).all()
        if lost:  # a diverging rig's capped residual can look small: keep the search's rig, which follows the data
            x = xs[li, si]
        r, jac = forward_jacobian(residual, x, FD_STEP * np.maximum(np.abs(x), typical))
    else:
        x, iterations = np.zeros(0), 0
        r = residual(np.zeros((0, 1)))[:, 0]
        jac = np.zeros((len(r), 0))

    n = len(continuous) + ("delay_s" in names)
    estimates, intervals, identifiable = confidence_intervals(continuous, x, r, jac, typical,
                                                              extra_parameters=n - len(x))
    profile = None
    if "delay_s" in names:
        from scipy.stats import f as f_dist

        best = cost.min(axis=1)  # the profile: for each delay, the best over the starts
        if scan_ticks == ticks:
            best[li] = min(best[li], float(r @ r))
        profile = {lag: float(c) for lag, c in zip(delays, best, strict=True)}
        m_scan = len(data.signals) * (scan_ticks + 1)
        bound = profile[best_l] * (1 + n / max(m_scan - n, 1) * f_dist.ppf(0.95, n, max(m_scan - n, 1)))
        inside = [d for d, c in profile.items() if c <= bound]
        identifiable["delay_s"] = len(inside) < len(profile)
        estimates["delay_s"] = best_l * dt if identifiable["delay_s"] else None
        intervals["delay_s"] = (min(inside) * dt, max(inside) * dt) if identifiable["delay_s"] else None
    fitted = _fitted(base, data, continuous, x, best_l, nthread)
    measured = np.stack(list(data.signals.values()))
    rms = np.sqrt(np.nanmean(np.square(fitted - measured), axis=1))
    signals = list(data.signals)
    result = Identification(names, estimates, intervals, identifiable,
                            dict(zip(signals, map(float, rms), strict=True)),
                            dict(zip(signals, map(float, rms / scale), strict=True)), float(r @ r), iterations,
                            fitted, profile)
    result.search = {"delays_periods": [delays[0], delays[-1]] if "delay_s" in names else None,
                     "starts": [dict(zip(continuous, map(float, s), strict=True)) for s in x_starts],
                     "start_seed": START_SEED, "scan_window_s": scan_ticks * dt, "scan_iterations": SCAN_ITERATIONS,
                     "best_start": int(si), "delay_at_top_of_range": "delay_s" in names and best_l == delays[-1]
                     and len(delays) > 1}
    return result


def at_bounds(names, x, low, high) -> dict:
    """Which estimates sit on a bound of the box (their intervals, from the Jacobian, mean little)."""
    span = np.maximum(np.asarray(high) - np.asarray(low), 1e-300)
    return {n: ("lower" if v - lo <= 1e-6 * s else "upper" if hi - v <= 1e-6 * s else None)
            for n, v, lo, hi, s in zip(names, x, low, high, span, strict=True)}


def forward_jacobian(residual, x, steps, *, r=None):
    """The residual at x and its forward-difference Jacobian, from one batch of n + 1 points, or of
    the n probes when the residual r at x is given (`residual` vectorised as mujoco.minimize's:
    (n, k) points → (m, k))."""
    probes = [x + np.eye(len(x))[j] * steps[j] for j in range(len(x))]
    rs = residual(np.column_stack(probes if r is not None else [x, *probes]))
    if r is None:
        r, rs = rs[:, 0], rs[:, 1:]
    return r, (rs - r[:, None]) / np.asarray(steps)[None, :]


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


def _fitted(base, data, continuous, x, delay_periods, nthread):
    """The fitted rig's signals, its delay through the rig's own delay line (not shifted commands)."""
    overrides = {"delay_s": delay_periods * base.control_period_s, **dict(zip(continuous, map(float, x), strict=True))}
    return simulate_candidates(base, data, [overrides], nthread=nthread, shift=False)[0]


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
