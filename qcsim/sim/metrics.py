"""Metrics of a run, as in the paper's Tables 1-2 and Figures 3/6.

Every RMS and J is taken over the samples t_i in the window [t0, t1] (after the transient):
  acc_z1 (m/s²), vel_z1 (m/s), z1 (m), susp = z1 − z2 (m), tire = z2 − w (m, eq. 5),
  u (N, the force applied), and J of eq. 8 from the same samples.
The PSD of body acceleration is Welch's estimate ((m/s²)²/Hz, one-sided). Ride comfort by
ISO 2631-1 (`iso2631`: a_w, VDV, crest factor, MTVV) is qcsim.sim.comfort's, over the same window.
A diverged run has no metrics: they are None (null in JSON), never NaN.

METRICS is the one table of them (name, unit, how each is computed): the samples' path
(`compute_metrics`) and the running sums' (`RunningSums`, record=False batches) both read it, and
so do sweeps' results.csv and summary, the reproduction's tables, the recordings' metrics tables
and the run's report. A new metric is one row of it. Users' metrics (qcsim.sim.user_code) go
beside them, under `extra`.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from qcsim.rig.equations import CostWeights, cost_integrand
from qcsim.sim.comfort import iso2631

RMS_COLUMNS = {"acc_z1": "acc_z1_m_per_s2", "vel_z1": "vel_z1_m_per_s", "z1": "z1_m",
               "susp": "susp_m", "tire": "tire_m", "u": "u_applied_N"}
# The sampled signals in eq. 8's integrand (qcsim.rig.equations.cost_integrand), in its order.
J_COLUMNS = ("vel_z1_m_per_s", "susp_m", "vel_z2_m_per_s", "tire_m", "u_applied_N")
# A sample at t belongs to the window [t0, t1] to within this (sample times are i·Δt, rounded).
WINDOW_TOLERANCE_S = 1e-9
SETTLING_FRACTION = 0.05


def rms(x) -> float:
    """Root mean square of the samples."""
    return float(np.sqrt(np.mean(np.square(x))))


def in_window(t, t0: float, t1: float):
    """Whether sample time(s) t lie in the window [t0, t1] (WINDOW_TOLERANCE_S): the one rule of both
    paths, the samples' and the running sums'."""
    return (t >= t0 - WINDOW_TOLERANCE_S) & (t <= t1 + WINDOW_TOLERANCE_S)


def window_mask(time_s, window_s):
    return in_window(time_s, window_s[0], window_s[1])


def _square(x, weights=None):
    return np.square(x)


def _beyond_gap(susp, values):
    """1 where the suspension is beyond the bump-spring gap ±a, else 0."""
    return np.abs(susp) > values["a_m"]


def _abs_power(u, vel_z1, vel_z2, weights=None):
    """|u·(ż1 − ż2)|: the actuator's power, W."""
    return np.abs(u * (vel_z1 - vel_z2))


def _tyre_load_ratio(mean_square, values):
    """RMS of k2·tire_m over (m1 + m2)·g (None without gravity: no static load)."""
    load = (values["m1_kg"] + values["m2_kg"]) * values["gravity_m_per_s2"]
    return np.sqrt(mean_square) * values["k2_N_per_m"] / load if np.all(load > 0) else None


def _energy(mean_power, values):
    return mean_power * values["window_length_s"]


def run_values(rig, window_s, names) -> dict:
    """{name: value} of a run's values a metric may need (`Metric.parameters`): a RigParameters
    field or property, or window_length_s = t1 − t0. `rig` may be a list of rigs, `window_s` an
    (N, 2) array: the values are then (N,) arrays (RunningSums)."""
    if isinstance(rig, (list, tuple)):
        window = np.asarray(window_s, dtype=float)
        return {name: np.array([run_values(r, w, (name,))[name] for r, w in zip(rig, window, strict=True)])
                for name in names}
    return {name: float(window_s[1] - window_s[0]) if name == "window_length_s" else getattr(rig, name)
            for name in names}


@dataclasses.dataclass(frozen=True)
class Metric:
    """One scalar of a run's metrics, the one place it is written.

    name: its flat name (a column of a sweep's results.csv); path: where metrics.json holds it;
    unit: SI ("—" for none); label: its row in the recordings' metrics tables and the run's report;
    brief: also a column of sweeps' results.csv and summary (else metrics.json and the tables only).
    A *mean metric* (`integrand` given) is finish(mean over the window's samples of
    integrand(*columns, weights)), weights those of eq. 8: the samples' path takes numpy's mean of
    the window's samples, the running sums' path (record=False batches) adds the integrand tick by
    tick and divides by the count (equal to rounding). `elementwise`: an integrand of one column
    without the weights, evaluated for all such metrics of the same integrand at once. A *peak
    metric* (`peak`) is the largest |column| over the window's samples (both paths: exactly).
    `parameters`: names of the run's values the metric needs (run_values: rig parameters,
    window_length_s); with them, finish is finish(mean, values) and a non-elementwise integrand is
    integrand(*columns, values), values {name: value}. Other metrics (ISO 2631-1, an event's) are
    computed from whole signals (`signal_metrics`): the table lists them to show them.
    """

    name: str
    path: tuple
    unit: str
    label: str
    brief: bool = True
    columns: tuple = ()
    integrand: object = None
    finish: object = None
    elementwise: bool = False
    peak: bool = False
    parameters: tuple = ()

    @property
    def windowed(self) -> bool:
        """A mean or peak metric: computed from the window's samples of its columns, None if diverged."""
        return self.integrand is not None or self.peak

    def value(self, metrics: dict):
        """This metric's value in a metrics document (None where the document has no such value)."""
        out = metrics
        for key in self.path:
            if not isinstance(out, dict) or key not in out:
                return None
            out = out[key]
        return out


METRICS: tuple[Metric, ...] = (
    *[Metric(f"rms_{key}", ("rms", key), unit, f"RMS {key}", columns=(column,), integrand=_square, finish=np.sqrt,
             elementwise=True)
      for (key, column), unit in zip(RMS_COLUMNS.items(), ("m/s²", "m/s", "m", "m", "m", "N"), strict=True)],
    Metric("J", ("J",), "—", "J (eq. 8)", columns=J_COLUMNS, integrand=cost_integrand),
    Metric("iso2631_a_w_m_per_s2", ("iso2631", "a_w_m_per_s2"), "m/s²", "a_w (ISO 2631-1)"),
    Metric("iso2631_vdv_m_per_s1_75", ("iso2631", "vdv_m_per_s1_75"), "m/s^1.75", "VDV"),
    Metric("iso2631_mtvv_m_per_s2", ("iso2631", "mtvv_m_per_s2"), "m/s²", "MTVV", brief=False),
    Metric("iso2631_comfort", ("iso2631", "comfort"), "—", "comfort", brief=False),
    Metric("event_peak_acc_z1_m_per_s2", ("event", "peak_acc_z1_m_per_s2"), "m/s²", "event: peak |z̈1|", brief=False),
    Metric("event_max_susp_travel_m", ("event", "max_susp_travel_m"), "m", "event: max |z1 − z2|", brief=False),
    Metric("event_time_beyond_gap_s", ("event", "time_beyond_gap_s"), "s", "event: bump springs engaged", brief=False),
    Metric("event_peak_tire_m", ("event", "peak_tire_m"), "m", "event: peak |z2 − w|", brief=False),
    Metric("event_settling_time_s", ("event", "settling_time_s"), "s", "event: settling time", brief=False),
    # The benchmark's scores (module docstring).
    Metric("dynamic_tyre_load_ratio", ("road_holding", "dynamic_tyre_load_ratio"), "—", "dynamic tyre load ratio",
           columns=("tire_m",), integrand=_square, finish=_tyre_load_ratio, elementwise=True,
           parameters=("k2_N_per_m", "m1_kg", "m2_kg", "gravity_m_per_s2")),
    Metric("susp_rms_m", ("travel", "susp_rms_m"), "m", "RMS |z1 − z2|", columns=("susp_m",), integrand=_square,
           finish=np.sqrt, elementwise=True),
    Metric("susp_peak_m", ("travel", "susp_peak_m"), "m", "peak |z1 − z2|", columns=("susp_m",), peak=True),
    Metric("bump_spring_time_fraction", ("travel", "bump_spring_time_fraction"), "—", "time beyond the gap ±a",
           columns=("susp_m",), integrand=_beyond_gap, parameters=("a_m",)),
    Metric("force_rms_N", ("effort", "force_rms_N"), "N", "RMS force u", columns=("u_applied_N",),
           integrand=_square, finish=np.sqrt, elementwise=True),
    Metric("force_peak_N", ("effort", "force_peak_N"), "N", "peak |u|", columns=("u_applied_N",), peak=True),
    Metric("mean_power_W", ("effort", "mean_power_W"), "W", "mean |u·(ż1 − ż2)|",
           columns=("u_applied_N", "vel_z1_m_per_s", "vel_z2_m_per_s"), integrand=_abs_power),
    Metric("energy_J", ("effort", "energy_J"), "J", "energy ∫|u·(ż1 − ż2)|", columns=(
        "u_applied_N", "vel_z1_m_per_s", "vel_z2_m_per_s"), integrand=_abs_power, finish=_energy,
        parameters=("window_length_s",)),
)
MEAN_METRICS = tuple(m for m in METRICS if m.integrand is not None)
PEAK_METRICS = tuple(m for m in METRICS if m.peak)
WINDOW_METRICS = tuple(m for m in METRICS if m.windowed)
BRIEF_METRICS = tuple(m for m in METRICS if m.brief)


def value_text(value) -> str:
    """A metric's value as the tables and reports show it: 4 significant digits, "diverged" for None."""
    if value is None:
        return "diverged"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, (list, tuple)):
        return ", ".join(str(v) for v in value)
    return f"{value:.4g}" if isinstance(value, (int, float)) else str(value)


def _header(window_s, trajectory) -> dict:
    return {"window_s": [float(window_s[0]), float(window_s[1])], "diverged": trajectory.diverged,
            "diverged_at_s": trajectory.diverged_at_s, "diverged_reason": trajectory.diverged_reason}


def _placed(values: dict) -> dict:
    """{name: value} of the mean and peak metrics as metrics.json nests them (rms: {...}, J, ...), in
    table order."""
    out: dict = {}
    for metric in WINDOW_METRICS:
        *parents, last = metric.path
        node = out
        for key in parents:
            node = node.setdefault(key, {})
        node[last] = values[metric.name]
    return out


def _diverged(result: dict) -> dict:
    """A diverged run has no metrics: every value None (null in JSON), never NaN."""
    result.update(_placed({m.name: None for m in WINDOW_METRICS}), iso2631=None)
    return result


def signal_metrics(result: dict, time_s, dt_s: float | None, acc, mask, event=None) -> None:
    """The metrics of whole signals into `result`: ISO 2631-1 comfort of the body acceleration (None
    without a sample step dt_s) and, given event = (susp, tire, gap_m), the event's."""
    result["iso2631"] = iso2631(acc, dt_s, mask) if dt_s is not None else None
    if event is not None:
        result["event"] = event_metrics(time_s, acc, event[0], event[1], mask, event[2])


def event_metrics(time_s, acc, susp, tire, mask, gap_m: float) -> dict:
    """What a single event (a bump, a measured road) did, over the window's samples, SI units:
    peak |z̈1|, largest |z1 − z2|, time beyond the bump-spring gap ±a (the bump springs engaged),
    peak |z2 − w|, and the settling time: from the first to the last sample where |z̈1| exceeds
    SETTLING_FRACTION (5 %) of its peak."""
    t, a = time_s[mask], np.abs(acc[mask])
    peak = float(a.max()) if len(a) else 0.0
    above = np.flatnonzero(a > SETTLING_FRACTION * peak) if peak > 0 else np.array([], dtype=int)
    dt = float(time_s[1] - time_s[0]) if len(time_s) > 1 else 0.0
    beyond = np.abs(susp[mask]) > gap_m
    return {"peak_acc_z1_m_per_s2": peak, "max_susp_travel_m": float(np.abs(susp[mask]).max()),
            "bump_springs_engaged": bool(beyond.any()), "time_beyond_gap_s": float(beyond.sum() * dt),
            "peak_tire_m": float(np.abs(tire[mask]).max()),
            "settling_time_s": float(t[above[-1]] - t[above[0]]) if len(above) else 0.0}


def _finished(metric: Metric, value, values):
    """A mean's or peak's metric value: finish applied (with the run's values where it takes them), a float."""
    if metric.finish is not None:
        value = metric.finish(value, values) if metric.parameters else metric.finish(value)
    return None if value is None else float(value)


def _window_value(metric: Metric, columns: dict, mask, weights, rig, window_s):
    if metric.parameters and rig is None:
        return None
    values = run_values(rig, window_s, metric.parameters) if metric.parameters else None
    signals = [columns[c][mask] for c in metric.columns]
    if metric.peak:
        return float(np.max(np.abs(signals[0])))
    takes_values = metric.parameters and not metric.elementwise
    return _finished(metric, np.mean(metric.integrand(*signals, values if takes_values else weights)), values)


def compute_metrics(trajectory, window_s, weights: CostWeights = CostWeights(), *, gap_m: float | None = None,
                    rig=None) -> dict:
    """Every metric of METRICS, and the diverged flag, over `window_s` = (t0, t1) seconds; with
    `gap_m` (an event road: its class's `event`, qcsim.rig.roads) also the event's metrics. rig: the
    RigParameters the run used, for the metrics that need them (`Metric.parameters`; None without)."""
    result = _header(window_s, trajectory)
    if trajectory.diverged:
        return _diverged(result)
    c = trajectory.columns
    t = trajectory.time_s
    mask = window_mask(t, window_s)
    result.update(_placed({m.name: _window_value(m, c, mask, weights, rig, window_s) for m in WINDOW_METRICS}))
    signal_metrics(result, t, float(t[1] - t[0]) if len(t) > 1 else None, c["acc_z1_m_per_s2"], mask,
                   None if gap_m is None else (c["susp_m"], c["tire_m"], gap_m))
    return result


def user_metrics(trajectory, window_s, specs) -> dict | None:
    """Users' metrics (qcsim.sim.user_code) on the trajectory's columns over the window; None for a
    diverged run (it has no metrics)."""
    from qcsim.sim import user_code

    if trajectory.diverged:
        return None
    mask = window_mask(trajectory.time_s, window_s)
    return user_code.extra_metrics(specs, {k: np.asarray(v)[mask] for k, v in trajectory.columns.items()},
                                   taken={m.name for m in METRICS} | {m.path[-1] for m in METRICS})


def acceleration_psd(trajectory, window_s, *, segment_s: float = 5.12):
    """Welch PSD of body acceleration over the window: (frequency Hz, PSD (m/s²)²/Hz)."""
    t = trajectory.time_s
    mask = window_mask(t, window_s)
    x = trajectory.columns["acc_z1_m_per_s2"][mask]
    fs = 1.0 / (t[1] - t[0])
    nperseg = min(len(x), int(round(segment_s * fs)))
    from scipy.signal import welch  # here: half a second to import, and metrics-only runs (sweeps) need none

    return welch(x, fs=fs, nperseg=nperseg, detrend="constant", scaling="density")


class _SumGroup:
    """Mean metrics whose integrand is evaluated at once each tick (every elementwise metric of one
    integrand stacks its columns; others share one sum when their integrand, columns and the
    values it takes are the same: mean power and energy), and their running sums."""

    def __init__(self, metrics, columns, n: int, values: dict):
        self.metrics = metrics
        self.integrand = metrics[0].integrand
        self.elementwise = metrics[0].elementwise
        self.index = [columns.index(c) for m in (metrics if self.elementwise else metrics[:1]) for c in m.columns]
        self.total = np.zeros((n, len(metrics)) if self.elementwise else n)
        self.values_of = values  # {metric name: its run values, (N,) arrays}
        first = metrics[0]
        self.extra = values[first.name] if first.parameters and not self.elementwise else None

    def add(self, rows, take, weights, everyone: bool = False) -> None:
        """One tick's rows (N, columns) into the sums of the runs `take`; `everyone`: take is all
        True (the common case: no mask, the same arithmetic)."""
        if self.elementwise:
            if everyone:
                self.total += self.integrand(rows[:, self.index])
            else:
                self.total[take] += self.integrand(rows[take][:, self.index])
            return
        value = self.integrand(*rows[:, self.index].T, weights if self.extra is None else self.extra)
        if everyone:
            self.total += value
        else:
            self.total[take] += value[take]

    def values(self, k: int, count) -> dict:
        means = self.total[k] / count if self.elementwise else [self.total[k] / count] * len(self.metrics)
        return {m.name: _finished(m, v, {name: a[k] for name, a in self.values_of.get(m.name, {}).items()})
                for m, v in zip(self.metrics, means, strict=True)}


class RunningSums:
    """The metrics of N runs from running sums over each run's window, tick by tick, when the
    samples are not kept (metrics-only batches, sweeps): each mean metric of METRICS as the sum of
    its integrand (sums of squares for the RMS rows, eq. 8's integrand for J), and the whole signals
    the other metrics need. Equal to compute_metrics to rounding.

    columns: the names of a sampled row's entries (they must include every mean metric's columns).
    rigs: the RigParameters each run used (default each config's rig), for `Metric.parameters`.
    Per tick: one array operation per group of mean metrics, and one running maximum for every
    peak metric at once.
    """

    def __init__(self, configs, dt_s: float, columns, rigs=None):
        columns = list(columns)
        rigs = list(rigs) if rigs is not None else [c.rig for c in configs]
        self.configs, self.dt = configs, dt_s
        self.t0 = np.array([c.window_s[0] for c in configs])
        self.t1 = np.array([c.window_s[1] for c in configs])
        # eq. 8's weights of every run as arrays, so the integrand is one array expression per tick
        self.weights = CostWeights(**{name: np.array([getattr(c.control.weights, name) for c in configs])
                                      for name in ("q1", "q2", "q3", "q4", "r")})
        windows = [c.window_s for c in configs]
        values = {m.name: run_values(rigs, windows, m.parameters) for m in MEAN_METRICS if m.parameters}
        groups: dict = {}
        for metric in MEAN_METRICS:
            integrand_values = metric.parameters if not metric.elementwise else ()
            key = ((metric.integrand, True) if metric.elementwise
                   else (metric.integrand, metric.columns, integrand_values, False))
            groups.setdefault(key, []).append(metric)
        self.groups = [_SumGroup(members, columns, len(configs), values) for members in groups.values()]
        self.peak_index = [columns.index(m.columns[0]) for m in PEAK_METRICS]
        self.peaks = np.zeros((len(configs), len(PEAK_METRICS)))  # running maxima of |column|
        self.count = np.zeros(len(configs))
        # ISO 2631-1's weighting needs the whole acceleration signal: one float a tick per rig
        self.acc_index = columns.index("acc_z1_m_per_s2")
        self.acc = np.zeros((len(configs), round(configs[0].duration_s / dt_s) + 1))
        # an event road's metrics need its suspension and tyre signals too
        self.events = [c.make_road().event for c in configs]
        self.event_index = [columns.index(c) for c in ("susp_m", "tire_m")]
        self.event_rows = np.zeros((len(configs), 2, self.acc.shape[1])) if any(self.events) else None

    def add(self, tick: int, rows, alive) -> None:
        """rows (N, columns) sampled at t = tick·Δt; alive (N,) bool."""
        take = alive & in_window(tick * self.dt, self.t0, self.t1)
        everyone = bool(take.all())
        for group in self.groups:
            group.add(rows, take, self.weights, everyone)
        if everyone:
            np.maximum(self.peaks, np.abs(rows[:, self.peak_index]), out=self.peaks)
        elif take.any():
            self.peaks[take] = np.maximum(self.peaks[take], np.abs(rows[take][:, self.peak_index]))
        self.count[take] += 1
        self.acc[:, tick] = rows[:, self.acc_index]
        if self.event_rows is not None:
            self.event_rows[:, :, tick] = rows[:, self.event_index]

    def metrics(self, k: int, trajectory) -> dict:
        config = self.configs[k]
        out = _header(config.window_s, trajectory)
        if trajectory.diverged:
            return _diverged(out)
        values = {}
        for group in self.groups:
            values.update(group.values(k, self.count[k]))
        values.update({m.name: float(self.peaks[k, j]) for j, m in enumerate(PEAK_METRICS)})
        out.update(_placed(values))
        time_s = np.arange(self.acc.shape[1]) * self.dt
        mask = window_mask(time_s, config.window_s)
        signal_metrics(out, time_s, self.dt, self.acc[k], mask,
                       (*self.event_rows[k], config.rig.a_m) if self.events[k] else None)
        return out
