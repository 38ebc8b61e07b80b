"""The control pipeline of Methods A, B and D for N rigs at once, as arrays (one row per rig).

One tick: x1 → ŵ (eq. 22, or the true road) → x̂ d ahead (eq. 26/27) → s = gᵀx̂ (eq. 11) →
u_E (eq. 12) → the law of each rig's method → u; then the observer advances (eq. 21) with the
force actually applied, and u enters the mirrored delay line (eq. 23).
Every reduction is an elementwise product summed along the last axis, so each rig's result is
the same floating-point computation whatever N is: a batch of N equals N single runs bit for bit
(the single-run controllers in `controllers.laws` are this pipeline with N = 1).
u_E uses gᵀF(x) = (Aᵀg)ᵀx + (−g1/m1 + g3/m2)·f_bump(z1 − z2), the bump-spring part of eq. 6's ΔF.
"""

from __future__ import annotations

import dataclasses

import numpy as np

METHOD_CODES = {"A": 0, "B": 1, "D": 2}


@dataclasses.dataclass
class PipelineArrays:
    """Per-rig constants (first axis N). Units as in the module docstring; limit is inf if none."""

    g: np.ndarray          # (N, 5) sliding surface / LQ gain
    h: np.ndarray          # (N, 5) Aᵀg
    gb: np.ndarray         # (N,) gᵀb
    q_bump: np.ndarray     # (N,) −g1/m1 + g3/m2
    k_bump: np.ndarray     # (N,) k1'
    gap: np.ndarray        # (N,) a
    T: np.ndarray          # (N, 4)
    decay: np.ndarray      # (N,) e^{−αΔt}
    gain: np.ndarray       # (N,) (1 − e^{−αΔt})/α
    beta: np.ndarray       # (N, 4)
    gamma: np.ndarray      # (N,)
    S: np.ndarray          # (N, 5, 5) predictor state map
    P: np.ndarray          # (N, 5, l) predictor input map
    limit: np.ndarray      # (N,)
    method: np.ndarray     # (N,) METHOD_CODES
    us_star: np.ndarray
    epsilon: np.ndarray
    switch_gain: np.ndarray
    boundary: np.ndarray
    observer_on: np.ndarray  # (N,) bool

    @classmethod
    def stack(cls, rows: list["PipelineArrays"]) -> "PipelineArrays":
        return cls(**{f.name: np.concatenate([getattr(r, f.name) for r in rows]) for f in dataclasses.fields(cls)})


def _dot(a, b):
    return (a * b).sum(-1)


def _matvec(m, v):
    return (m * v[:, None, :]).sum(-1)


class BatchDelayLine:
    """Eq. 23 for N rigs: the force applied on [t_i, t_i+1) is the command of tick i − l, clipped."""

    def __init__(self, n: int, periods: int, limit):
        self.periods = periods
        self.limit = np.broadcast_to(np.asarray(limit, dtype=float), (n,)).copy()
        self.queue = np.zeros((n, periods))
        self.applied = np.zeros(n)

    def reset(self) -> None:
        self.queue[:] = 0.0
        self.applied[:] = 0.0

    def _clip(self, u):
        return np.clip(u, -self.limit, self.limit) if u.ndim == 1 else np.clip(u, -self.limit[:, None], self.limit[:, None])

    def push(self, u_command):
        if self.periods == 0:
            self.applied = self._clip(np.asarray(u_command, dtype=float))
        else:
            self.applied = self._clip(self.queue[:, 0].copy())
            self.queue[:, :-1] = self.queue[:, 1:]
            self.queue[:, -1] = u_command
        return self.applied

    def upcoming(self):
        return self._clip(self.queue[:, 0]) if self.periods else self.applied

    def pending(self):
        return self._clip(self.queue)


class BatchPipeline:
    """N control pipelines (see the module docstring). signals: (N, 8) = ŵ, s, u_E, x̂ (5)."""

    def __init__(self, arrays: PipelineArrays, periods: int):
        self.c = arrays
        self.n = len(arrays.gb)
        self.delay = BatchDelayLine(self.n, periods, arrays.limit)
        self.w_star = np.zeros(self.n)
        self.signals = np.zeros((self.n, 8))

    def reset(self) -> None:
        self.delay.reset()
        self.w_star[:] = 0.0
        self.signals[:] = 0.0

    def step(self, x1, w_true, u_applied):
        """x1 (N, 4) = [ż1, z1, ż2, z2]; w_true, u_applied (N,). Returns the commands u (N,).

        A rig whose run has diverged may feed non-finite values: its rows compute on them without
        warnings (the caller never uses them), and every other row is unaffected."""
        with np.errstate(all="ignore"):
            return self._step(x1, w_true, u_applied)

    def _step(self, x1, w_true, u_applied):
        c = self.c
        w_hat = np.where(c.observer_on, self.w_star + _dot(c.T, x1), w_true)
        x = np.concatenate([x1, w_hat[:, None]], axis=1)
        x_hat = _matvec(c.S, x) + _matvec(c.P, self.delay.pending())
        s = _dot(c.g, x_hat)
        delta = x_hat[:, 1] - x_hat[:, 3]
        bump = np.where(delta > c.gap, c.k_bump * (delta - c.gap),
                        np.where(delta < -c.gap, c.k_bump * (delta + c.gap), 0.0))
        linear = _dot(c.h, x_hat)
        u_E = -(linear + c.q_bump * bump) / c.gb
        sign = np.sign(s)
        u_A = -c.us_star * (np.abs(u_E) + c.epsilon) * sign
        switch = np.where(c.boundary == 0, sign, s / (np.abs(s) + np.where(c.boundary == 0, 1.0, c.boundary)))
        u_D = -linear / c.gb - c.switch_gain * switch
        u = np.where(c.method == 0, u_A, np.where(c.method == 1, -s, u_D))
        self.delay.push(u)
        self.w_star = c.decay * self.w_star - c.gain * (_dot(c.beta, x1) + c.gamma * u_applied)
        self.signals = np.concatenate([np.stack([w_hat, s, u_E], axis=1), x_hat], axis=1)
        return u
