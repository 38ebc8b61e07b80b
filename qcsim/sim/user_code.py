"""Users' roads and metrics, named by a SPEC like a user's controller (qcsim.sim.plugins loads all three).

A road SPEC (`[road] kind = "SPEC"`, `[road] options = {...}`, `--road SPEC`; entry-point group
`qcsim.roads`) names a factory called once per run as `factory(**options)`. It returns an object
whose `w_m(t_s)` gives the road displacement w in metres (eq. 5's excitation) for a numpy array of
times in seconds (the same shape back), and whose `bandwidth_hz` is the highest frequency the road
contains (the Nyquist checks of qcsim.sim.config.road_rate_warnings). Every w must be finite and
within ±MAX_ROAD_M (qcsim.rig.roads); the road is evaluated once on the run's control ticks when
the settings are checked, so a road that fails does so before anything runs. A user's road is
not shared between rigs (qcsim.rig.roads.shareable) and has no seed of qcsim's (its options may).

A metric SPEC (`[metrics] extra = ["SPEC", ...]`, `--metric SPEC`; group `qcsim.metrics`) names a
callable given the windowed trajectory, {column: numpy array} with the trajectory.csv columns
(time_s, the rig's signals, the controller's) over the metrics window, and returning
{name: value}, each name a Python identifier that is no built-in metric's (METRICS) and no other
user metric's, each value a finite real number. The values go to metrics.json under `extra`, to
a sweep's results.csv (a column per name) and summary, and to the recordings' metrics tables. A
diverged run has none (`extra` is null). Every failure is one line naming the SPEC.
"""

from __future__ import annotations

import math
import numbers
import re

import numpy as np

from qcsim.errors import QcsimInputError
from qcsim.rig.roads import MAX_ROAD_M, ROADS as BUILTIN_ROADS, UserRoad
from qcsim.sim import plugins

ROADS = plugins.Group("road.kind", "qcsim.roads",
                      "one of the words " + ", ".join(f'"{k}"' for k in BUILTIN_ROADS) + " (qcsim's roads)")
METRICS = plugins.Group("metrics.extra", "qcsim.metrics", "a metric")
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


def make_road(spec: str, options: dict, probe_t_s) -> UserRoad:
    """The user's road of `spec` built with `options`, checked (module docstring) on `probe_t_s`."""
    source = plugins.call_factory(spec, ROADS, "a road", **options)
    def fail(allowed):
        return QcsimInputError(ROADS.setting, spec, allowed)
    try:
        w_m, bandwidth = getattr(source, "w_m", None), getattr(source, "bandwidth_hz", None)
    except KeyboardInterrupt:
        raise
    except BaseException as e:  # noqa: BLE001 - a property of the user's that raises
        raise fail(f"a road with w_m(t_s) and bandwidth_hz; reading them raised "
                   f"{plugins.describe_exception(e)}") from None
    if not callable(w_m):
        raise fail("a factory returning a road with a method w_m(t_s) (metres for an array of seconds)")
    if isinstance(bandwidth, bool) or not isinstance(bandwidth, numbers.Real) or not math.isfinite(bandwidth) \
            or bandwidth <= 0:
        raise fail(f"a road whose bandwidth_hz is a finite number > 0 "
                   f"(hertz; got {plugins.one_line(bandwidth, 40, repr)})")

    def w(t_s):
        t = np.asarray(t_s, dtype=float)
        try:
            out = np.asarray(w_m(t), dtype=float)
        except KeyboardInterrupt:
            raise
        except BaseException as e:  # noqa: BLE001 - the user's code: one line, never a traceback
            raise fail(f"a road whose w_m(t_s) gives numbers; it raised {plugins.describe_exception(e)}") from None
        if out.shape != t.shape:
            raise fail(f"a road whose w_m(t_s) returns one displacement per time (shape {t.shape}, got {out.shape})")
        bad = ~np.isfinite(out) | (np.abs(out) > MAX_ROAD_M)
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            raise fail(f"a road whose w_m(t_s) is finite and within ±{MAX_ROAD_M} m (metres; at t = "
                       f"{float(t.reshape(-1)[k]):g} s it is {float(out.reshape(-1)[k])!r})")
        return out

    road = UserRoad.wrapping(spec, options, w, float(bandwidth))
    road(np.asarray(probe_t_s, dtype=float))
    return road


def check_metric(spec) -> str:
    """A metric SPEC normalised (a file path made absolute) and loaded: its NAME must be callable."""
    return plugins.normalise(spec, METRICS)


def extra_metrics(specs, columns: dict, taken=()) -> dict:
    """{name: value} of every user metric of `specs` on the windowed trajectory `columns`, checked
    (module docstring); `taken`: names that are not theirs to use (the built-in metrics')."""
    out: dict = {}
    for spec in specs:
        def fail(allowed, spec=spec):
            return QcsimInputError(METRICS.setting, spec, allowed)
        metric = plugins.load_factory(spec, METRICS)
        try:
            values = metric({k: v.copy() for k, v in columns.items()})  # copies: the run's own stay as they are
            items = list(values.items()) if isinstance(values, dict) else None
        except KeyboardInterrupt:
            raise
        except BaseException as e:  # noqa: BLE001 - the user's code, sys.exit() too
            raise fail(f"a metric that runs on the windowed trajectory; it raised "
                       f"{plugins.describe_exception(e)}") from None
        if items is None:
            raise fail(f"a metric returning a dict of name: number (got {type(values).__name__})")
        for name, value in items:
            if not isinstance(name, str) or not _NAME.fullmatch(name):
                raise fail(f"a metric whose names are Python identifiers (a results.csv column each; got "
                           f"{plugins.one_line(name, 40, repr)})")
            if name in taken or name in out:
                whose = "a built-in metric's" if name in taken else "another user metric's"
                raise fail(f"a metric whose names are its own ({name} is {whose})")
            if isinstance(value, (bool, np.bool_)) or not isinstance(value, (numbers.Real, np.number)) \
                    or not math.isfinite(float(value)):
                raise fail(f"a metric whose values are finite numbers ({name} is "
                           f"{plugins.one_line(value, 40, repr)})")
            out[name] = float(value)
    return out
