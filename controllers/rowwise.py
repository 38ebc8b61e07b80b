"""Row-wise arithmetic with the same bits on one rig's Python floats as numpy's on N rigs' arrays.

The control pipeline runs as arrays (one row per rig) for batches, and as plain Python floats for
a single rig, where a numpy call costs more than the arithmetic it does. Both must give the same
floating-point result: products and sums are IEEE operations either way, and numpy sums fewer than
eight terms in order from 0.0 (pairwise summation starts at eight), which `dot` repeats.
"""

from __future__ import annotations

import numpy as np

# numpy's pairwise summation adds blocks of this many terms in order: up to here `dot` is exact.
SEQUENTIAL_TERMS = 7


def dot(a, b):
    """Σ a_j b_j along the last axis: (a * b).sum(-1) for arrays, in numpy's order for lists."""
    if type(b) is list:
        total = 0.0
        for x, y in zip(a, b, strict=True):
            total += x * y
        return total
    return (a * b).sum(-1)


def sign(x):
    """np.sign: −1, 0 or 1 (NaN stays NaN), as a float for a float."""
    if type(x) is float:
        return 1.0 if x > 0 else -1.0 if x < 0 else 0.0 if x == 0 else x  # np.sign(−0.0) is 0.0; NaN stays
    return np.sign(x)


def unrolled_predictor(state_map, input_map):
    """x̂ = S x + P p (eq. 26/27) for one rig as a function of Python floats, with the constants of S
    (5 × 5) and P (5 × l) bound and every product written out: dot(S_i, x) + dot(P_i, p) in `dot`'s
    order, term by term, the same bits at a quarter of the cost of the loops (the single run's hot
    path). Generated once per delay length l, since a Python function has a fixed number of terms."""
    S, P = np.asarray(state_map, dtype=float), np.asarray(input_map, dtype=float)
    rows, periods = S.shape[0], P.shape[1]

    def terms(names):
        return "(" + " + ".join(["0.0"] + [f"{{c}}{j} * {v}" for j, v in enumerate(names)]) + ")"

    xs, ps = [f"x{j}" for j in range(S.shape[1])], [f"p{j}" for j in range(periods)]
    state, pending = terms(xs), terms(ps)
    # the rows of S and P as default arguments: locals, the fastest names to read
    lines = [f"def predict(x, p, {', '.join(f's{i}=S{i}, q{i}=Q{i}' for i in range(rows))}):"]
    lines.append(f"    {', '.join(xs)}, = x" if xs else "    pass")
    if ps:
        lines.append(f"    {', '.join(ps)}, = p")
    for i in range(rows):
        lines.append(f"    {', '.join(f's{i}{j}' for j in range(S.shape[1]))}, = s{i}")
        if ps:
            lines.append(f"    {', '.join(f'q{i}{j}' for j in range(periods))}, = q{i}")
    lines.append("    return [" + ", ".join(f"{state.format(c=f's{i}')} + {pending.format(c=f'q{i}')}"
                                           for i in range(rows)) + "]")
    namespace = {**{f"S{i}": tuple(S[i].tolist()) for i in range(rows)},
                 **{f"Q{i}": tuple(P[i].tolist()) for i in range(rows)}}
    exec("\n".join(lines), namespace)  # noqa: S102 - code built here from the shapes alone, no user text
    return namespace["predict"]
