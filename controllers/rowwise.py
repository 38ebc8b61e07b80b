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
