"""One list per extension point: the methods (qcsim.controllers.methods), the roads' own rules
(qcsim.rig.roads classes) and the metrics (qcsim.sim.metrics.METRICS), each read by every consumer."""

import dataclasses
import math
import types

import numpy as np
import pytest

from qcsim.controllers.methods import LETTERS, METHODS
from qcsim.rig import roads
from qcsim.sim import metrics as metrics_mod
from qcsim.sim.config import RunConfig, build_config


def test_every_consumer_reads_the_method_table():
    from qcsim.outputs import figures, recording
    from qcsim.sim import config, plugins

    assert LETTERS == ("A", "B", "C", "D") and config.METHODS == LETTERS
    assert all(plugins.is_builtin(m) for m in LETTERS) and not plugins.is_builtin("E")
    # the figures keep matplotlib's tab10 colours; the recording uses the very same, as RGB
    assert figures.COLORS == {"A": "#d62728", "B": "#1f77b4", "C": "#7f7f7f", "D": "#2ca02c"}
    assert recording.METHOD_COLORS == {"A": (214, 39, 40), "B": (31, 119, 180), "C": (127, 127, 127),
                                       "D": (44, 160, 44)}
    assert figures.NAMES["A"] == "A: sliding mode (proposed)" and figures.NAMES["D"] == "D: conventional sliding mode"


def test_each_method_builds_its_law():
    from qcsim.controllers import PassiveController
    from qcsim.controllers import laws
    from qcsim.sim.design import make_controller

    config = RunConfig(duration_s=1.0)
    for letter, method in METHODS.items():
        controller = make_controller(letter, config.rig, config.control)
        assert type(controller) is method.controller
        if method.passive:
            assert isinstance(controller, PassiveController) and method.law == laws.PASSIVE
        else:
            assert int(controller.arrays.method[0]) == method.law


def test_road_classes_carry_their_rules():
    flags = {kind: cls.command_line_flags() for kind, cls in roads.ROADS.items()}
    assert flags == {"sine": {"amplitude": "amplitude_m", "frequency": "frequency_hz"},
                     "random": {"amplitude": "rms_m", "seed": "seed", "bandwidth": "bandwidth_hz"},
                     "iso8608": {"seed": "seed", "iso-class": "road_class", "speed": "speed_m_per_s"},
                     "bump": {"amplitude": "height_m"}, "csv": {"road-file": "path"},
                     "chirp": {"amplitude": "amplitude_m"}}
    assert {k for k, c in roads.ROADS.items() if c.takes_seed()} == {"random", "iso8608"}
    assert {k for k, c in roads.ROADS.items() if c.event} == {"bump", "csv"}
    assert {k for k, c in roads.ROADS.items() if not c.shareable} == {"csv"}
    for kind in ("sine", "random", "iso8608", "bump", "chirp"):
        road = roads.make_road(kind)
        assert road.max_frequency_hz > 0 and hasattr(road, road.frequency_setting)
        assert (road.settings()["kind"] == kind and road.label().lower().startswith(kind[:3])
                and road.label() != f"{kind} road")


@dataclasses.dataclass(frozen=True)
class RampRoad(roads._Road):
    """A test's road kind: w = slope·t up to end_s, then flat; one event."""

    slope_m_per_s: float = 1e-3
    seed: int = 0
    kind = "ramp"
    end_s = math.inf
    amplitude_setting = "slope_m_per_s"
    event = True

    def __call__(self, t_s):
        return self.slope_m_per_s * np.minimum(np.asarray(t_s, dtype=float), 1.0)


def test_a_new_road_kind_is_one_class(monkeypatch):
    """Registered in ROADS, its rules reach the command line, the default window, the seed of the Gym
    environment and the calibration without another file changing."""
    from qcsim import gym
    from qcsim.studies.commands import run as run_command
    from qcsim.studies import calibrate

    monkeypatch.setitem(roads.ROADS, "ramp", RampRoad)
    config = build_config({"run": {"duration_s": 1.0}, "road": {"kind": "ramp"}})
    assert config.transient_s == 0.0  # an event road's window starts at 0
    args = types.SimpleNamespace(amplitude=2e-3, frequency=None, bandwidth=None, seed=5, iso_class=None,
                                 speed=None, road_file=None)
    road = {"kind": "ramp"}
    run_command._apply_road_flags(args, road)
    assert road == {"kind": "ramp", "slope_m_per_s": 2e-3, "seed": 5}
    assert gym._roads([config], [9])[0].seed == 9
    seen = []
    calibrate.calibrate_amplitude(config, 1.0, evaluate=lambda c: seen.append(c.road)
                                  or {"rms": {"acc_z1": 1e3 * c.road["slope_m_per_s"]}})
    assert all("slope_m_per_s" in r for r in seen)


def test_metric_table_is_the_one_list():
    from qcsim.sim.results import metric_rows as _metric_rows
    from qcsim.studies.reproduce.tables import ROW_METRICS
    from qcsim.studies.sweep import RESULT_FIELDS

    names = [m.name for m in metrics_mod.METRICS]
    assert len(set(names)) == len(names)
    assert RESULT_FIELDS[3:] == tuple(m.name for m in metrics_mod.BRIEF_METRICS)
    assert set(ROW_METRICS.values()) <= set(names)
    config = build_config({"run": {"duration_s": 1.0, "transient_s": 0.2}, "road": {"kind": "bump", "start_s": 0.3}})
    from qcsim.sim.batch import run

    m = run(config).metrics
    rows = [row[0] for row in _metric_rows(m)]
    assert rows == [x.label for x in metrics_mod.METRICS]  # an event road: every metric of the table
    assert metrics_mod.METRICS[0].value(m) == m["rms"]["acc_z1"] and metrics_mod.METRICS[6].value(m) == m["J"]


def test_both_paths_give_the_same_document_shape():
    from qcsim.sim.batch import run_batch

    config = build_config({"run": {"method": "A", "duration_s": 1.0, "transient_s": 0.2},
                           "road": {"kind": "bump", "start_s": 0.3}})
    (summed,), (sampled,) = run_batch([config], record=False), run_batch([config], record=True)
    assert list(summed.metrics) == list(sampled.metrics) and list(summed.metrics["rms"]) == list(sampled.metrics["rms"])
    for metric in metrics_mod.MEAN_METRICS:
        assert metric.value(summed.metrics) == pytest.approx(metric.value(sampled.metrics), rel=1e-12)


def test_the_road_flag_names_every_road_kind():
    # The command line builds its parser without numpy (it starts and takes Ctrl-C at once), so its
    # --road help names the kinds in words; this holds it to the registry.
    from qcsim import cli

    road = next(a for a in cli._parser()._subparsers._group_actions[0].choices["run"]._actions
                if "--road" in a.option_strings)
    named = {w.strip(" ,") for w in road.help.split("(")[0].replace(" or ", ", ").split(",")}
    assert named == set(roads.ROADS), road.help
