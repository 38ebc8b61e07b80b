"""TOML text from settings tables (settings.toml of a run, a sweep's sweep.toml, a reproduction's
settings/*.toml): Python's tomllib reads TOML but writes none."""

from __future__ import annotations


def toml_writable(value) -> bool:
    """Whether `to_toml` has a form for `value` (TOML has no None, and only text keys)."""
    if isinstance(value, (bool, int, float, str)):
        return True
    if isinstance(value, (list, tuple)):
        return all(toml_writable(v) for v in value)
    if isinstance(value, dict):
        return all(isinstance(k, str) and toml_writable(v) for k, v in value.items())
    return False


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value) if value == value and abs(value) != float("inf") else str(value)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in value.items()) + " }"
    raise TypeError(f"no TOML form for {value!r}")


def _toml_key(key: str) -> str:
    """A bare key as it is, any other quoted ("run.method" is one key, not a dotted path)."""
    return key if key and all(c.isalnum() or c in "_-" for c in key) else _toml_value(key)


def to_toml(tables: dict, header: str = "") -> str:
    """Tables of scalars, lists and inline tables as TOML text (settings and sweep files)."""
    lines = [f"# {line}" for line in header.splitlines()]
    for table, values in tables.items():
        lines += ["", f"[{table}]"] + [f"{_toml_key(key)} = {_toml_value(v)}" for key, v in values.items()]
    return "\n".join(lines).lstrip("\n") + "\n"
