"""`qcsim tune`: the paper's experimental tuning, done in simulation with `scipy.optimize`.

  sliding:  u_s* and ε of Method A (eq. 14), minimising J (eq. 8); the paper found 1.01, 0.01.
  observer: T = (T1, T2, T3, T4) of eq. 20-22, minimising the RMS estimation error w − ŵ with
            Method A in the loop; the paper found (0, 0, 0.007, 0.012).
Both start from the paper's values and use Nelder-Mead with bounds (no gradients: the objective is
a whole closed-loop run, and a bumpy one), its first simplex a tenth of each bound's width from
the start, with a hard budget of evaluations. A run that diverges scores PENALTY.
On the reduced model the estimation error obeys ė = −T3·A35·e + ẇ whatever T1, T2, T4 are, so
only T3 moves it there; on the 3-DOF rig, and through the loop, the others can matter a little.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
from scipy.optimize import minimize

from qcsim.config import RunConfig
from qcsim.experiments import run
from qcsim.metrics import rms, window_mask

PENALTY = 1e3
SLIDING_BOUNDS = {"us_star": (1.0, 3.0), "epsilon_N": (0.0, 20.0)}
OBSERVER_BOUNDS = {"T1": (-0.05, 0.05), "T2": (-1.0, 1.0), "T3": (1e-3, 0.1), "T4": (-0.1, 0.1)}


@dataclasses.dataclass(frozen=True)
class TuneResult:
    target: str
    names: tuple
    start: tuple
    start_score: float
    best: tuple
    best_score: float
    evaluations: int
    seconds: float
    objective: str

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


class _Budget(Exception):
    pass


def _optimise(target, names, start, bounds, score, max_evals, objective, progress=None) -> TuneResult:
    if max_evals < 1:
        from qcsim.errors import QcsimInputError
        raise QcsimInputError("max_evals", max_evals, "a whole number >= 1")
    evaluations, best, seen = [], [np.inf, None], {}

    def wrapped(x):
        key = tuple(float(v) for v in x)
        if key in seen:  # Nelder-Mead asks for its start vertex again: no second run
            return seen[key]
        if len(evaluations) >= max_evals:
            raise _Budget
        value = float(score(np.asarray(x, dtype=float)))
        seen[key] = value
        evaluations.append(value)
        if value < best[0]:
            best[0], best[1] = value, tuple(float(v) for v in x)
        if progress is not None:
            progress.update(1)
        return value

    t0 = time.perf_counter()
    x0 = np.asarray(start, dtype=float)
    start_score = wrapped(x0)
    widths = np.array([hi - lo for lo, hi in bounds])
    simplex = [x0] + [np.clip(x0 + 0.1 * widths[i] * np.eye(len(x0))[i], [b[0] for b in bounds],
                              [b[1] for b in bounds]) for i in range(len(x0))]
    try:
        minimize(wrapped, x0, method="Nelder-Mead", bounds=bounds,
                 options={"maxfev": max_evals, "initial_simplex": np.array(simplex), "xatol": 1e-4, "fatol": 1e-7})
    except _Budget:
        pass
    return TuneResult(target, tuple(names), tuple(float(v) for v in start), start_score, best[1], best[0],
                      len(evaluations), time.perf_counter() - t0, objective)


def _with_settings(config: RunConfig, **changes) -> RunConfig:
    settings = dataclasses.replace(config.control.settings, **changes)
    return dataclasses.replace(config, method="A", control=dataclasses.replace(config.control, settings=settings))


def tune_sliding(config: RunConfig, *, max_evals: int = 20, progress=None) -> TuneResult:
    """u_s*, ε of Method A minimising J over the run's window."""

    def score(x):
        metrics = run(_with_settings(config, us_star=x[0], epsilon_N=x[1])).metrics
        return PENALTY if metrics["diverged"] else metrics["J"]

    st = config.control.settings
    return _optimise("sliding", SLIDING_BOUNDS, (st.us_star, st.epsilon_N), list(SLIDING_BOUNDS.values()),
                     score, max_evals, "J (eq. 8) of Method A", progress)


def tune_observer(config: RunConfig, *, max_evals: int = 20, progress=None) -> TuneResult:
    """T minimising the RMS of w − ŵ over the run's window, Method A in the loop."""

    def score(x):
        result = run(_with_settings(config, T=tuple(x)))
        if result.metrics["diverged"]:
            return PENALTY
        c = result.trajectory.columns
        mask = window_mask(c["time_s"], config.window_s)
        return rms(c["road_w_m"][mask] - c["w_hat_m"][mask])

    return _optimise("observer", OBSERVER_BOUNDS, config.control.settings.T, list(OBSERVER_BOUNDS.values()),
                     score, max_evals, "RMS of w − ŵ [m], Method A", progress)
