"""One exception type for every bad input, so the command line can turn it into one line and exit 2."""

import math
import numbers


class QcsimInputError(ValueError):
    """A parameter, file or option has a value qcsim cannot use.

    The message always names the parameter, the value given, and what is allowed.
    """

    def __init__(self, name: str, value: object, allowed: str):
        self.name, self.value, self.allowed = name, value, allowed
        super().__init__(f"{name}={value!r} is invalid: {allowed}")


def require_finite(name: str, value, allowed: str, ok=lambda v: True) -> None:
    """Raise QcsimInputError unless `value` is a finite number (not a bool) with ok(value) true."""
    if isinstance(value, bool):
        raise QcsimInputError(name, value, allowed)
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise QcsimInputError(name, value, allowed) from None
    if not math.isfinite(number) or not ok(number):
        raise QcsimInputError(name, value, allowed)


def require_seed(name: str, value) -> None:
    """Raise QcsimInputError unless `value` is a whole number >= 0 (a seed for default_rng)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 0:
        raise QcsimInputError(name, value, "a whole number >= 0")
