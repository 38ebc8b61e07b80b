"""`qcsim tune`: the paper's experimental tuning, done in simulation with `scipy.optimize`.

  sliding:  u_s* and ε of Method A (eq. 14), minimising J (eq. 8); the paper found 1.01, 0.01.
  observer: T = (T1, T2, T3, T4) of eq. 20-22, minimising the RMS estimation error w − ŵ with
            Method A in the loop; the paper found (0, 0, 0.007, 0.012).
Both use scipy's differential evolution, vectorised: each generation's candidates run together as
one batch (qcsim.sim.batch). The first population is the paper's values plus a Latin hypercube over
the bounds (seeded, so a tuning is reproducible), POPULATION candidates (fewer on a budget of fewer
runs, at least 5); the budget `max_evals` counts runs, whole generations only. No gradients: the
objective is a whole closed-loop run, and a bumpy one. A run that diverges scores PENALTY.
On the reduced model the estimation error obeys ė = −T3·A35·e + ẇ whatever T1, T2, T4 are, so
only T3 moves it there; on the 3-DOF rig, and through the loop, the others can matter a little.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
from scipy.optimize import differential_evolution
from scipy.stats import qmc

from qcsim.sim.config import RunConfig
from qcsim.errors import QcsimInputError
from qcsim.sim.metrics import rms, window_mask

PENALTY = 1e3
# Each candidate runs this long, its objective over [TRANSIENT_S, DURATION_S] (`qcsim tune` and
# `qcsim reproduce` alike): long enough to settle, short enough for a population per generation.
DURATION_S = 12.0
TRANSIENT_S = 4.0
POPULATION = 8
MIN_POPULATION = 5  # scipy's differential evolution needs five members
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


def _optimise(target, names, start, bounds, score_batch, max_evals, objective, progress=None) -> TuneResult:
    """score_batch: (S, n) candidates -> (S,) scores, run as one batch."""
    if isinstance(max_evals, bool) or not isinstance(max_evals, int) or max_evals < 1:
        raise QcsimInputError("max_evals", max_evals, "a whole number >= 1")
    t0 = time.perf_counter()
    x0 = np.asarray(start, dtype=float)
    low, high = np.array([b[0] for b in bounds]), np.array([b[1] for b in bounds])
    size = min(POPULATION, max_evals)
    init = np.vstack([x0, qmc.scale(qmc.LatinHypercube(d=len(x0), seed=0).random(max(size, MIN_POPULATION) - 1),
                                    low, high)])
    seen = {"evaluations": 0, "start": None, "best": (np.inf, None)}

    def scores(candidates):  # candidates: (n, S), as differential_evolution hands them over
        x = np.atleast_2d(np.asarray(candidates, dtype=float).T)
        values = np.asarray(score_batch(x), dtype=float)
        seen["evaluations"] += len(values)
        if seen["start"] is None:
            seen["start"] = float(values[0])  # the first member of the first population is x0
        k = int(np.argmin(values))
        if values[k] < seen["best"][0]:
            seen["best"] = (float(values[k]), tuple(float(v) for v in x[k]))
        if progress is not None:
            progress.update(len(values))
        return values

    if size < MIN_POPULATION:  # too small a budget for evolution: the paper's values and a few samples
        scores(init[:size].T)
    else:
        differential_evolution(scores, list(zip(low, high, strict=True)), init=init, maxiter=max_evals // size - 1,
                               polish=False, vectorized=True, updating="deferred", seed=0, tol=0.0, atol=0.0)
    best_score, best = seen["best"]
    return TuneResult(target, tuple(names), tuple(float(v) for v in start), seen["start"], best, best_score,
                      seen["evaluations"], time.perf_counter() - t0, objective)


def tuning_config(road_name: str, *, amplitude_m: float | None = None, duration_s: float = DURATION_S,
                  transient_s: float = TRANSIENT_S) -> RunConfig:
    """Method A on one of the paper's roads (qcsim.studies.paper.ROADS), at `amplitude_m` (sine amplitude or
    random-road RMS), or else at the calibrated one (qcsim.studies.calibrate: the passive rig has the
    paper's passive body-acceleration RMS over the same run)."""
    from qcsim.studies import paper
    from qcsim.studies.calibrate import AMPLITUDE_FIELD, calibrate_amplitude
    from qcsim.sim.config import build_config

    road = dict(paper.ROADS[road_name])
    run_table = {"method": "A", "duration_s": duration_s, "transient_s": transient_s}
    if amplitude_m is None:
        target = paper.TABLES[road_name]["C"]["acc_z1"]
        amplitude_m = calibrate_amplitude(build_config({"run": run_table, "road": road}), target).amplitude_m
    road[AMPLITUDE_FIELD[road["kind"]]] = amplitude_m
    return build_config({"run": run_table, "road": road})


def _with_settings(config: RunConfig, **changes) -> RunConfig:
    settings = dataclasses.replace(config.control.settings, **changes)
    return dataclasses.replace(config, method="A", control=dataclasses.replace(config.control, settings=settings))


def _run_all(configs, nthread):
    from qcsim.sim.batch import run_batch

    return run_batch(configs, nthread=nthread)


def tune_sliding(config: RunConfig, *, max_evals: int = 20, progress=None, nthread: int = 2) -> TuneResult:
    """u_s*, ε of Method A minimising J over the run's window."""

    def score(x):
        results = _run_all([_with_settings(config, us_star=a, epsilon_N=e) for a, e in x], nthread)
        return [PENALTY if r.metrics["diverged"] else r.metrics["J"] for r in results]

    st = config.control.settings
    return _optimise("sliding", SLIDING_BOUNDS, (st.us_star, st.epsilon_N), list(SLIDING_BOUNDS.values()),
                     score, max_evals, "J (eq. 8) of Method A", progress)


def tune_observer(config: RunConfig, *, max_evals: int = 20, progress=None, nthread: int = 2) -> TuneResult:
    """T minimising the RMS of w − ŵ over the run's window, Method A in the loop."""

    def error(result):
        if result.metrics["diverged"]:
            return PENALTY
        c = result.trajectory.columns
        mask = window_mask(c["time_s"], config.window_s)
        return rms(c["road_w_m"][mask] - c["w_hat_m"][mask])

    def score(x):
        return [error(r) for r in _run_all([_with_settings(config, T=tuple(float(v) for v in t)) for t in x], nthread)]

    return _optimise("observer", OBSERVER_BOUNDS, config.control.settings.T, list(OBSERVER_BOUNDS.values()),
                     score, max_evals, "RMS of w − ŵ [m], Method A", progress)
