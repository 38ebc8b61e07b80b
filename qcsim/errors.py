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

    def __reduce__(self):  # pickled whole: a sweep's worker process hands it back to the parent
        return type(self), (self.name, self.value, self.allowed)


class QcsimWarning(UserWarning):
    """What a run tells its user through the Python API (`warnings.warn`), as `qcsim run` does on
    stderr and metrics.json under "warnings": a road the controller sees aliased, a rig driven
    mostly on its bump springs. Filter it as any warning: `warnings.simplefilter("ignore", QcsimWarning)`."""


class MissingViewer(RuntimeError):
    """The Rerun viewer cannot be started here (no display, no viewer, or its server would not start)."""


def require_finite(name: str, value, allowed: str, ok=lambda v: True) -> None:
    """Raise QcsimInputError unless `value` is a finite number (not a bool, not text) with ok(value) true."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise QcsimInputError(name, value, f"{allowed} (got {_kind(value)})")
    number = float(value)
    if not math.isfinite(number) or not ok(number):
        raise QcsimInputError(name, value, allowed)


def require_text(name: str, value, choices) -> None:
    """Raise QcsimInputError unless `value` is one of the words `choices` (a string)."""
    if not isinstance(value, str) or value not in choices:
        words = ", ".join(f'"{c}"' for c in choices)
        got = f" (got {_kind(value)}; write the word in quotes)" if not isinstance(value, str) else ""
        raise QcsimInputError(name, value, f"one of the words {words}{got}")


def _kind(value) -> str:
    """How a value of the wrong type reads in a message (TOML's names for its types)."""
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, str):
        return "text; write numbers without quotes"
    if isinstance(value, numbers.Real):
        return "a number"
    if isinstance(value, (list, tuple)):
        return "a list"
    if isinstance(value, dict):
        return "a table"
    return f"a {type(value).__name__}"


def require_seed(name: str, value) -> None:
    """Raise QcsimInputError unless `value` is a whole number >= 0 (a seed for default_rng)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 0:
        raise QcsimInputError(name, value, "a whole number >= 0")


def describe_exception(error: BaseException, limit: int = 300) -> str:
    """`Type: message` of a user's exception, on one line and at most `limit` characters, whatever
    its str() does (it may raise, or span lines)."""
    message = one_line(error, limit)
    return f"{type(error).__name__}: {message}" if message else type(error).__name__


def one_line(value, limit: int = 300, text=str) -> str:
    """text(value) (str or repr) on one line (whitespace runs become one space), cut at `limit`
    characters; a text() that raises reads as "<unprintable>"."""
    try:
        words = text(value)
        if not isinstance(words, str):
            raise TypeError
    except KeyboardInterrupt:
        raise
    except BaseException:  # noqa: BLE001 - the user's __str__ / __repr__
        return "<unprintable>"
    words = " ".join(words.split())
    return words if len(words) <= limit else words[:limit - 1] + "…"
