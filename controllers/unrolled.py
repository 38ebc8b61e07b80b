"""One rig's control pipeline (controllers.pipeline) as a generated Python function of floats, with
that rig's constants written into its code as literals and every dot product written out.

A single run calls the pipeline 100 times a simulated second; as numpy calls on arrays of one row
each tick costs tens of microseconds, as the loops of controllers.rowwise about ten, and written out
here about three. The arithmetic is the pipeline's, operation for operation and in its order
(each sum from 0.0, term by term: rowwise.dot's order, which is numpy's for fewer than eight
terms), so the commands and signals are the same bits as the array pipeline's for N = 1
(tests/test_per_tick.py compares them on random and edge-case inputs, every law).

The generated code holds only numbers formatted here (`repr` of a finite float reads back as the
same float) and names of this module: no user text.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from . import laws


def _literal(x: float) -> str:
    """x as Python source that evaluates to the same float."""
    x = float(x)
    if not math.isfinite(x):
        raise ValueError(f"a pipeline constant {x!r} is not finite")
    return f"({x!r})"


def _dot(coefficients, names) -> str:
    """Σ c_j·x_j from 0.0, term by term (rowwise.dot's order), as source."""
    return "(" + " + ".join(["0.0"] + [f"{_literal(c)} * {v}" for c, v in zip(coefficients, names, strict=True)]) + ")"


def _sign(v: str) -> str:
    """rowwise.sign(v) as an expression."""
    return f"(1.0 if {v} > 0 else -1.0 if {v} < 0 else 0.0 if {v} == 0 else {v})"


def _law(method: int, law_row, gb: str) -> str:
    """The law of `method` (controllers.laws: sliding_mode, lq, conventional_sliding_mode, or 0 for
    a passive rig, as laws.command chooses) as an expression of u_E, s and linear (gb: gᵀb's literal)."""
    us_star, epsilon, switch_gain, boundary = law_row
    if method == laws.SLIDING_MODE:  # −u_s*(|u_E| + ε)·sign(s) (eq. 14, 24)
        return f"{_literal(-us_star)} * (abs(u_E) + {_literal(epsilon)}) * {_sign('s')}"
    if method == laws.LQ:  # −s (eq. 9)
        return "-s"
    if method == laws.CONVENTIONAL_SLIDING_MODE:
        switch = _sign("s") if boundary == 0 else f"(s / (abs(s) + {_literal(boundary)}))"
        return f"-linear / {gb} - {_literal(switch_gain)} * {switch}"
    return "0.0"


def one_rig_pipeline(c, periods: int):
    """The function `block(x1_rows, roads, applied, pending, w_star)` of one rig's pipeline with the
    constants `c` (PipelineArrays of N = 1) and a delay of `periods` control periods.

    x1_rows: m lists [ż1, z1, ż2, z2]; roads: m true road heights (used with observer "true");
    applied: m applied forces; pending: the `periods` clipped commands in the delay line, oldest
    first; w_star: the observer's ŵ*. Ticks in turn, as controllers.pipeline.Pipeline.step:
    ŵ (eq. 22), x̂ (eq. 26/27), s (eq. 11), u_E (eq. 12), the law, the delay line (eq. 23), ŵ* (eq. 21).
    Returns the m commands, the m signal tuples (pipeline.SIGNALS), the new pending list and ŵ*."""
    row = {f: np.asarray(getattr(c, f))[0] for f in ("g", "h", "T", "beta", "S", "P")}
    scalar = {f: float(np.asarray(getattr(c, f))[0]) for f in
              ("gb", "q_bump", "k_bump", "gap", "decay", "gain", "gamma", "limit")}
    method = int(np.asarray(c.method)[0])
    law_row = tuple(float(np.asarray(getattr(c, f))[0]) for f in ("us_star", "epsilon", "switch_gain", "boundary"))
    x1 = ["v1", "z1", "v2", "z2"]
    state = [*x1, "w_hat"]
    ps = [f"p{j}" for j in range(periods)]
    x_hat = [f"e{i}" for i in range(5)]
    gb, kb, a = (_literal(scalar[k]) for k in ("gb", "k_bump", "gap"))
    lines = ["def block(x1_rows, roads, applied, pending, w_star):",
             "    commands, signals = [], []"]
    if ps:
        lines.append(f"    {', '.join(ps)}, = pending")
    lines += ["    for (v1, z1, v2, z2), w_true, u_applied in zip(x1_rows, roads, applied):",
              f"        w_hat = w_star + {_dot(row['T'], x1)}" if bool(np.asarray(c.observer_on)[0])
              else "        w_hat = w_true"]
    for i in range(5):  # x̂ = S x + P p, each row dot(S_i, x) + dot(P_i, p) (eq. 26/27)
        lines.append(f"        {x_hat[i]} = {_dot(row['S'][i], state)} + {_dot(row['P'][i], ps)}")
    lines += [f"        s = {_dot(row['g'], x_hat)}",  # eq. 11
              f"        linear = {_dot(row['h'], x_hat)}",
              "        d = e1 - e3",  # the bump springs of eq. 1 at the predicted deflection
              f"        bump = {kb} * (d - {a}) if d > {a} else {kb} * (d + {a}) if d < -{a} else 0.0",
              f"        u_E = -(linear + {_literal(scalar['q_bump'])} * bump) / {gb}",  # eq. 12
              f"        u = {_law(method, law_row, gb)}"]
    if ps:  # the delay line keeps the command clipped to the force limit (np.clip's value; none: as it is)
        limit = scalar["limit"]
        clipped = "u" if math.isinf(limit) else f"min(max(u, {_literal(-limit)}), {_literal(limit)})"
        lines.append(f"        {', '.join(ps)} = {', '.join(ps[1:] + [clipped])}")
    lines += [f"        w_star = {_literal(scalar['decay'])} * w_star - {_literal(scalar['gain'])} * "
              f"({_dot(row['beta'], x1)} + {_literal(scalar['gamma'])} * u_applied)",  # eq. 21
              "        commands.append(u)",
              f"        signals.append((w_hat, s, u_E, {', '.join(x_hat)}))",
              f"    return commands, signals, [{', '.join(ps)}], w_star"]
    return _compiled("\n".join(lines))


@functools.lru_cache(maxsize=256)
def _compiled(source: str):
    """The function `block` of `source`, compiled once per text (a millisecond each time: a
    batch's runs, a sweep's or a reproduction's methods on one rig share their constants' text)."""
    namespace: dict = {}
    exec(source, namespace)  # noqa: S102 - source of numbers formatted by one_rig_pipeline, no user text
    return namespace["block"]
