"""What the literature's controllers share: option checks (a ValueError naming the option, its
value and what is allowed) and the force limit."""

from __future__ import annotations

import math
import numbers

import numpy as np

# The measurement vector y of `linear_form()`: the Measurement fields in order, without t_s, w_true_m.
Y_FIELDS = ("acc_z1_m_per_s2", "vel_z1_m_per_s", "z1_m", "vel_z2_m_per_s", "z2_m", "u_applied_N")
ACC, VEL_Z1, Z1, VEL_Z2, Z2, U_APPLIED = range(6)


def takes(**defaults):
    """A decorator declaring the options of a factory `factory(plant, **options)`: its signature
    becomes `(plant, *, NAME=default, ...)`, so that qcsim, which reads a factory's options from its
    signature, checks their names and kinds before anything runs, hands each plug-in of a run only
    the options it takes, and records every option in effect, defaults included, in settings.toml
    and a sweep's results.csv. A default of None: one that depends on the plant (left out of
    settings.toml). The factory still checks its options itself (it may be called directly)."""
    import inspect

    def declare(factory):
        parameters = [inspect.Parameter("plant", inspect.Parameter.POSITIONAL_OR_KEYWORD)]
        parameters += [inspect.Parameter(name, inspect.Parameter.KEYWORD_ONLY, default=default)
                       for name, default in defaults.items()]
        returns = inspect.signature(factory).return_annotation
        factory.__signature__ = inspect.Signature(parameters, return_annotation=returns)
        return factory

    return declare


def check_names(options: dict, allowed: tuple[str, ...], who: str) -> None:
    """ValueError naming the first option of `options` not among `allowed`."""
    for name in options:
        if name not in allowed:
            raise ValueError(f"{who}: unknown option {name!r}; allowed: {', '.join(allowed)}")


def real(name: str, value, what: str, ok=lambda v: True) -> float:
    """`value` as a float if it is a finite real number (not a bool, not text) with ok(value);
    else a ValueError "name=value is invalid: what"."""
    if (isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value)
            or not ok(float(value))):
        raise ValueError(f"{name}={value!r} is invalid: {what}")
    return float(value)


def limit_of(plant) -> float:
    """The plant's bound on |u| in newtons, inf if it has none."""
    return math.inf if plant.force_limit_N is None else float(plant.force_limit_N)


def clip(u: float, limit: float) -> float:
    """u clipped to ±limit (the force the rig can apply)."""
    return max(-limit, min(limit, u))


def static_form(gains: dict[int, float]):
    """(Ac, Bc, Cc, Dc) of a static gain u = Σ gains[i]·y[i]: Ac, Bc, Cc of size 0."""
    Dc = np.zeros((1, len(Y_FIELDS)))
    for i, g in gains.items():
        Dc[0, i] = g
    return np.zeros((0, 0)), np.zeros((0, len(Y_FIELDS))), np.zeros((1, 0)), Dc


def y_vector(m) -> np.ndarray:
    """The measurement vector y of `linear_form()` from a Measurement."""
    return np.array([m.acc_z1_m_per_s2, m.vel_z1_m_per_s, m.z1_m, m.vel_z2_m_per_s, m.z2_m, m.u_applied_N])
