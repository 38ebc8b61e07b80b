"""Metrics of a run, as in the paper's Tables 1-2 and Figures 3/6.

Every RMS and J is taken over the samples t_i in the window [t0, t1] (after the transient):
  acc_z1 (m/s²), vel_z1 (m/s), z1 (m), susp = z1 − z2 (m), tire = z2 − w (m, eq. 5),
  u (N, the force applied), and J of eq. 8 from the same samples.
The PSD of body acceleration is Welch's estimate ((m/s²)²/Hz, one-sided). Ride comfort by
ISO 2631-1 (`iso2631`: a_w, VDV, crest factor, MTVV) is qcsim.sim.comfort's, over the same window.
A diverged run has no metrics: they are None (null in JSON), never NaN.
"""

from __future__ import annotations

import numpy as np
from scipy.signal import welch

from qcsim.rig.equations import CostWeights, cost_integrand, performance_index
from qcsim.sim.comfort import iso2631

RMS_COLUMNS = {"acc_z1": "acc_z1_m_per_s2", "vel_z1": "vel_z1_m_per_s", "z1": "z1_m",
               "susp": "susp_m", "tire": "tire_m", "u": "u_applied_N"}


def rms(x) -> float:
    """Root mean square of the samples."""
    return float(np.sqrt(np.mean(np.square(x))))


def window_mask(time_s, window_s):
    t0, t1 = window_s
    return (time_s >= t0 - 1e-9) & (time_s <= t1 + 1e-9)


SETTLING_FRACTION = 0.05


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


def compute_metrics(trajectory, window_s, weights: CostWeights = CostWeights(), *, gap_m: float | None = None) -> dict:
    """RMS rows, J, ISO 2631-1 comfort and the diverged flag over `window_s` = (t0, t1) seconds;
    with `gap_m` (an event road: its class's `event`, qcsim.rig.roads) also the event's metrics."""
    result = {"window_s": [float(window_s[0]), float(window_s[1])], "diverged": trajectory.diverged,
              "diverged_at_s": trajectory.diverged_at_s, "diverged_reason": trajectory.diverged_reason}
    if trajectory.diverged:
        result.update(rms={k: None for k in RMS_COLUMNS}, J=None, iso2631=None)
        return result
    c = trajectory.columns
    mask = window_mask(trajectory.time_s, window_s)
    result["rms"] = {key: rms(c[col][mask]) for key, col in RMS_COLUMNS.items()}
    result["J"] = performance_index(c["vel_z1_m_per_s"][mask], c["susp_m"][mask], c["vel_z2_m_per_s"][mask],
                                    c["tire_m"][mask], c["u_applied_N"][mask], weights)
    t = trajectory.time_s
    result["iso2631"] = iso2631(c["acc_z1_m_per_s2"], float(t[1] - t[0]), mask) if len(t) > 1 else None
    if gap_m is not None:
        result["event"] = event_metrics(t, c["acc_z1_m_per_s2"], c["susp_m"], c["tire_m"], mask, gap_m)
    return result


def acceleration_psd(trajectory, window_s, *, segment_s: float = 5.12):
    """Welch PSD of body acceleration over the window: (frequency Hz, PSD (m/s²)²/Hz)."""
    t = trajectory.time_s
    mask = window_mask(t, window_s)
    x = trajectory.columns["acc_z1_m_per_s2"][mask]
    fs = 1.0 / (t[1] - t[0])
    nperseg = min(len(x), int(round(segment_s * fs)))
    return welch(x, fs=fs, nperseg=nperseg, detrend="constant", scaling="density")


# The sampled signals in eq. 8's integrand (qcsim.rig.equations.cost_integrand), in its order.
J_COLUMNS = ("vel_z1_m_per_s", "susp_m", "vel_z2_m_per_s", "tire_m", "u_applied_N")


class RunningSums:
    """The metrics of N runs from running sums over each run's window, tick by tick, when the
    samples are not kept (metrics-only batches, sweeps): sums of squares for the RMS rows, and of
    eq. 8's integrand (cost_integrand, the one J) for J. Equal to compute_metrics to rounding.

    columns: the names of a sampled row's entries (they must include RMS_COLUMNS and vel_z2_m_per_s).
    """

    def __init__(self, configs, dt_s: float, columns):
        self.configs, self.dt = configs, dt_s
        self.rms_index = [list(columns).index(c) for c in RMS_COLUMNS.values()]
        self.j_index = [list(columns).index(c) for c in J_COLUMNS]
        self.t0 = np.array([c.window_s[0] for c in configs])
        self.t1 = np.array([c.window_s[1] for c in configs])
        # eq. 8's weights of every run as arrays, so the integrand is one array expression per tick
        self.weights = CostWeights(**{name: np.array([getattr(c.control.weights, name) for c in configs])
                                      for name in ("q1", "q2", "q3", "q4", "r")})
        self.sq = np.zeros((len(configs), len(RMS_COLUMNS)))
        self.j = np.zeros(len(configs))
        self.count = np.zeros(len(configs))
        # ISO 2631-1's weighting needs the whole acceleration signal: one float a tick per rig
        self.acc_index = list(columns).index("acc_z1_m_per_s2")
        self.acc = np.zeros((len(configs), round(configs[0].duration_s / dt_s) + 1))
        # an event road's metrics need its suspension and tyre signals too
        self.events = [c.make_road().event for c in configs]
        self.event_index = [list(columns).index(c) for c in ("susp_m", "tire_m")]
        self.event_rows = np.zeros((len(configs), 2, self.acc.shape[1])) if any(self.events) else None

    def add(self, tick: int, rows, alive) -> None:
        """rows (N, columns) sampled at t = tick·Δt; alive (N,) bool."""
        t = tick * self.dt
        take = alive & (t >= self.t0 - 1e-9) & (t <= self.t1 + 1e-9)
        self.sq[take] += np.square(rows[take][:, self.rms_index])
        self.j[take] += cost_integrand(*rows[:, self.j_index].T, self.weights)[take]
        self.count[take] += 1
        self.acc[:, tick] = rows[:, self.acc_index]
        if self.event_rows is not None:
            self.event_rows[:, :, tick] = rows[:, self.event_index]

    def metrics(self, k: int, trajectory) -> dict:
        config = self.configs[k]
        out = {"window_s": [float(config.window_s[0]), float(config.window_s[1])], "diverged": trajectory.diverged,
               "diverged_at_s": trajectory.diverged_at_s, "diverged_reason": trajectory.diverged_reason}
        if trajectory.diverged:
            out.update(rms={key: None for key in RMS_COLUMNS}, J=None, iso2631=None)
            return out
        out["rms"] = {key: float(np.sqrt(v)) for key, v in zip(RMS_COLUMNS, self.sq[k] / self.count[k])}
        out["J"] = float(self.j[k] / self.count[k])
        time_s = np.arange(self.acc.shape[1]) * self.dt
        mask = window_mask(time_s, config.window_s)
        out["iso2631"] = iso2631(self.acc[k], self.dt, mask)
        if self.events[k]:
            out["event"] = event_metrics(time_s, self.acc[k], *self.event_rows[k], mask, config.rig.a_m)
        return out
