"""A plug-in controller's options as first-class settings: checked against its factory's signature
at every door (an unknown name, a value of the wrong kind, options for a paper method: one line),
set by `--control NAME=VALUE`, swept as `controller.options.NAME`, a column each in results.csv,
and every option in effect (defaults included) in settings.toml, so that the file reruns the run
bit for bit. The test plug-in is scripts/skyhook.py:Skyhook (u = -c_sky ż1, option c_sky_Ns_per_m,
default DEFAULT_C_SKY_NS_PER_M)."""

from __future__ import annotations

import csv
import importlib.util
import pathlib
import tomllib

import numpy as np
import pytest

import qcsim
from qcsim.cli import main
from qcsim.errors import QcsimInputError
from qcsim.sim import plugins
from qcsim.studies.sweep import plan_from_tables, run_sweep

ROOT = pathlib.Path(__file__).resolve().parents[1]
SKYHOOK = f"{ROOT / 'scripts' / 'skyhook.py'}:Skyhook"
RUN = {"duration_s": 0.5, "transient_s": 0.1}
ROAD = {"kind": "random", "rms_m": 1e-3, "seed": 3}


def _default_c_sky() -> float:
    spec = importlib.util.spec_from_file_location("skyhook_for_tests", ROOT / "scripts" / "skyhook.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.DEFAULT_C_SKY_NS_PER_M


def _settings(folder: pathlib.Path) -> dict:
    return tomllib.loads((folder / "settings.toml").read_text())


def _one_line_error(capsys) -> str:
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("qcsim: error: ") and "Traceback" not in err, err
    return err


# --- the factory's signature -------------------------------------------------------------------


def test_the_options_are_read_from_the_factorys_signature():
    taken = plugins.factory_options(SKYHOOK)
    assert taken.known and not taken.any_name
    assert taken.defaults == {"c_sky_Ns_per_m": _default_c_sky()}

    def open_ended(plant, gain=2, *, label="x", **rest):
        raise AssertionError("never called here")

    taken = plugins.factory_options(plugins.spec_of(open_ended))
    assert taken.any_name and taken.defaults == {"gain": 2, "label": "x"}


@pytest.mark.parametrize("text, value", [("800", 800.0), ("1e3", 1000.0), ("-2.5", -2.5)])
def test_a_command_line_option_is_read_by_its_defaults_kind(text, value):
    got = plugins.option_from_text(SKYHOOK, "c_sky_Ns_per_m", text)
    assert got == value and type(got) is float  # the default is a float: 800 is 800.0


def test_a_command_line_option_without_a_float_default_follows_the_plain_rules():
    def factory(plant, count=3, flag=False, name="a", free=None):
        raise AssertionError("never called here")

    spec = plugins.spec_of(factory)
    read = plugins.option_from_text
    assert read(spec, "count", "7") == 7 and type(read(spec, "count", "7")) is int
    assert read(spec, "count", "7.5") == 7.5  # then refused by the check, as "a whole number"
    assert read(spec, "flag", "true") is True and read(spec, "flag", "False") is False
    assert read(spec, "name", "12") == "12"  # a text option keeps its text
    assert read(spec, "free", "true") is True and read(spec, "free", "4") == 4 and read(spec, "free", "2.") == 2.0
    assert read(spec, "free", "hello") == "hello"
    for name, text in (("flag", "yes"), ("count", "1_0"), ("count", "nan")):
        with pytest.raises(QcsimInputError, match=f"controller.options.{name}"):
            read(spec, name, text)


# --- every door: the API and a settings file ---------------------------------------------------


@pytest.mark.parametrize("options, words", [
    ({"c_sky": 800.0}, ["controller.options.c_sky=800.0", "takes: c_sky_Ns_per_m"]),
    ({"c_sky_Ns_per_m": "800"}, ["controller.options.c_sky_Ns_per_m='800'", "a number", "got text"]),
    ({"c_sky_Ns_per_m": True}, ["controller.options.c_sky_Ns_per_m=True", "a number", "a boolean"]),
    ({"c_sky_Ns_per_m": [800.0]}, ["controller.options.c_sky_Ns_per_m=[800.0]", "a list"]),
])
def test_the_api_refuses_an_option_the_factory_does_not_take_in_one_line(options, words):
    with pytest.raises(QcsimInputError) as error:
        qcsim.config({"run": RUN, "controller": {"options": options}}, controller=SKYHOOK)
    message = str(error.value)
    assert "\n" not in message and all(w in message for w in words), message


def test_options_for_a_paper_method_are_refused():
    with pytest.raises(QcsimInputError, match=r"controller.options.c_sky_Ns_per_m=800.0 is invalid: options for a "
                                              r"plug-in controller \(a SPEC\); method B takes none"):
        qcsim.config({"run": {**RUN, "method": "B"}, "controller": {"options": {"c_sky_Ns_per_m": 800.0}}})


def test_a_required_option_left_out_is_named():
    def needs(plant, gain_N_per_m_per_s):
        raise AssertionError("never called here")

    with pytest.raises(QcsimInputError, match="controller.options.gain_N_per_m_per_s=None is invalid: given"):
        qcsim.config({"run": RUN}, controller=needs)


def test_settings_record_every_option_in_effect_and_rerun_the_run_bit_for_bit(tmp_path, capsys):
    assert main(["run", "--controller", SKYHOOK, "--duration", "0.5", "--road", "random", "--seed", "3",
                 "--out", str(tmp_path / "first")]) == 0
    options = _settings(tmp_path / "first")["controller"]["options"]
    assert options == {"c_sky_Ns_per_m": _default_c_sky()}  # the default, though none was given
    assert main(["run", "--config", str(tmp_path / "first" / "settings.toml"), "--out", str(tmp_path / "again")]) == 0
    for name in ("trajectory.csv", "settings.toml", "psd.csv"):
        assert (tmp_path / "first" / name).read_bytes() == (tmp_path / "again" / name).read_bytes(), name
    capsys.readouterr()


def test_a_kwargs_factory_records_what_was_given():
    class Open:
        signal_names, uses_acceleration = (), False

        def __init__(self, plant, **options):
            self.gain = options.get("gain", 0.0)

        def reset(self):
            pass

        def __call__(self, m):
            return -self.gain * m.vel_z1_m_per_s

        def signals(self):
            return ()

    result = qcsim.run({"run": RUN, "controller": {"options": {"gain": 50.0, "note": "free"}}}, controller=Open)
    assert result.run.settings_tables()["controller"]["options"] == {"gain": 50.0, "note": "free"}
    bare = qcsim.run({"run": RUN}, controller=Open)
    assert "options" not in bare.run.settings_tables()["controller"]


# --- --control NAME=VALUE ----------------------------------------------------------------------


def test_control_sets_a_plug_in_option_as_the_api_does(tmp_path, capsys):
    assert main(["run", "--controller", SKYHOOK, "--control", "c_sky_Ns_per_m=300", "--duration", "0.5",
                 "--road", "random", "--seed", "3", "--out", str(tmp_path / "cli")]) == 0
    capsys.readouterr()
    assert _settings(tmp_path / "cli")["controller"]["options"] == {"c_sky_Ns_per_m": 300.0}
    api = qcsim.run({"run": {"duration_s": 0.5}, "road": {"kind": "random", "seed": 3},
                     "controller": {"options": {"c_sky_Ns_per_m": 300.0}}}, controller=SKYHOOK)
    default = qcsim.run({"run": {"duration_s": 0.5}, "road": {"kind": "random", "seed": 3}}, controller=SKYHOOK)
    with (tmp_path / "cli" / "trajectory.csv").open(newline="") as f:
        u = np.array([float(r["u_command_N"]) for r in csv.DictReader(f)])
    assert np.array_equal(u, api.trajectory["u_command_N"])  # CSV floats are written exactly (repr)
    assert not np.array_equal(u, default.trajectory["u_command_N"])  # the option took effect


def test_control_gives_options_to_the_plug_ins_only_beside_paper_methods(tmp_path, capsys):
    assert main(["run", "--method", "C", "--controller", SKYHOOK, "--control", "c_sky_Ns_per_m=300",
                 "--control", "us_star=1.02", "--duration", "0.5", "--out", str(tmp_path / "both")]) == 0
    capsys.readouterr()
    c, sky = _settings(tmp_path / "both" / "C"), _settings(tmp_path / "both" / "Skyhook")
    assert "options" not in c["controller"] and c["controller"]["us_star"] == 1.02
    assert sky["controller"]["options"] == {"c_sky_Ns_per_m": 300.0} and sky["controller"]["us_star"] == 1.02


@pytest.mark.parametrize("args, words", [
    (["--controller", SKYHOOK, "--control", "c_sky=300"], ["controller.c_sky='300'", "Skyhook takes c_sky_Ns_per_m"]),
    (["--controller", SKYHOOK, "--control", "c_sky_Ns_per_m=fast"], ["controller.options.c_sky_Ns_per_m='fast'",
                                                                       "plain decimal"]),
    (["--controller", SKYHOOK, "--control", "c_sky_Ns_per_m=true"], ["controller.options.c_sky_Ns_per_m='true'",
                                                                       "plain decimal"]),
    (["--method", "B", "--control", "c_sky_Ns_per_m=300"], ["controller.c_sky_Ns_per_m='300'",
                                                             "none runs here"]),
])
def test_control_refuses_a_bad_option_in_one_line_and_writes_nothing(tmp_path, capsys, args, words):
    out = tmp_path / "out"
    assert main(["run", *args, "--duration", "0.5", "--out", str(out)]) == 2
    line = _one_line_error(capsys)
    assert all(w in line for w in words), line
    assert not out.exists()


def test_an_option_for_a_paper_method_in_a_settings_file_is_refused(tmp_path, capsys):
    path = tmp_path / "run.toml"
    path.write_text('[run]\nmethod = "A"\n[controller]\noptions = { c_sky_Ns_per_m = 300.0 }\n')
    assert main(["run", "--config", str(path), "--duration", "0.5", "--out", str(tmp_path / "out")]) == 2
    assert "method A takes none" in _one_line_error(capsys)
    assert not (tmp_path / "out").exists()


# --- sweeps ------------------------------------------------------------------------------------


class _Inline:
    """An executor that runs the batches in this process (fast: no worker start-up)."""

    def submit(self, fn, *args):
        import concurrent.futures

        future = concurrent.futures.Future()
        future.set_result(fn(*args))
        return future


def _rows(folder):
    with (folder / "results.csv").open(newline="") as f:
        return sorted(csv.DictReader(f), key=lambda r: int(r["row"]))


def test_a_sweep_varies_an_option_with_a_column_per_option(tmp_path):
    plan = plan_from_tables({"base": {"run": {**RUN, "method": SKYHOOK}, "road": ROAD},
                             "grid": {"controller.options.c_sky_Ns_per_m": [0.0, 300.0]}})
    run_sweep(plan, tmp_path / "out", executor=_Inline(), progress=False)
    rows = _rows(tmp_path / "out")
    assert [r["controller.options.c_sky_Ns_per_m"] for r in rows] == ["0.0", "300.0"]
    alone = qcsim.run_batch([{"run": RUN, "road": ROAD, "controller": {"options": {"c_sky_Ns_per_m": c}}}
                             for c in (0.0, 300.0)], controller=SKYHOOK, record=False)
    for row, run in zip(rows, alone, strict=True):  # each row is that run, bit for bit
        assert float(row["rms_acc_z1"]) == run.metrics["rms"]["acc_z1"]
    assert rows[0]["rms_u"] == "0.0" and float(rows[1]["rms_u"]) > 0


def test_a_mixed_sweep_gives_options_to_plug_in_rows_only_and_columns_hold_defaults(tmp_path):
    plan = plan_from_tables({"base": {"run": RUN, "road": ROAD},
                             "grid": {"run.method": ["C", SKYHOOK]},
                             "random": {"samples": 2, "seed": 1,
                                        "controller.options.c_sky_Ns_per_m": {"uniform": [500.0, 1000.0]}}})
    assert plan.option_columns == ()  # the swept option is its own column already
    run_sweep(plan, tmp_path / "out", executor=_Inline(), progress=False)
    rows = _rows(tmp_path / "out")
    assert [r["controller.options.c_sky_Ns_per_m"] for r in rows[:2]] == ["", ""]  # method C takes none
    drawn = [float(r["controller.options.c_sky_Ns_per_m"]) for r in rows[2:]]
    assert len(set(drawn)) == 2 and all(500.0 <= c <= 1000.0 for c in drawn)
    relative = plan_from_tables({"base": {"run": {**RUN, "method": SKYHOOK}, "road": ROAD},
                                 "random": {"samples": 4, "controller.options.c_sky_Ns_per_m": {
                                     "uniform": [0.5, 1.0], "relative": True}}})
    drawn = [s["controller.options.c_sky_Ns_per_m"] for _, s in relative.rows]
    assert all(0.5 * _default_c_sky() <= c <= _default_c_sky() for c in drawn)  # relative to the default

    defaults = plan_from_tables({"base": {"run": {**RUN, "method": SKYHOOK}, "road": ROAD},
                                 "grid": {"road.seed": [1, 2]}})
    assert defaults.option_columns == ("controller.options.c_sky_Ns_per_m",)
    run_sweep(defaults, tmp_path / "defaults", executor=_Inline(), progress=False)
    header = next(csv.reader((tmp_path / "defaults" / "results.csv").open()))
    assert header[:4] == ["row", "road.seed", "controller.options.c_sky_Ns_per_m", "diverged"]
    assert {r["controller.options.c_sky_Ns_per_m"] for r in _rows(tmp_path / "defaults")} == {str(_default_c_sky())}


@pytest.mark.parametrize("tables, words", [
    ({"base": {"run": {**RUN, "method": SKYHOOK}}, "grid": {"controller.options.c_sky": [1.0]}},
     ["controller.options.c_sky=1.0", "takes: c_sky_Ns_per_m"]),
    ({"base": {"run": {**RUN, "method": SKYHOOK}}, "grid": {"controller.options.c_sky_Ns_per_m": ["fast"]}},
     ["controller.options.c_sky_Ns_per_m='fast'", "a number"]),
    ({"base": {"run": RUN}, "grid": {"run.method": ["A", "C"], "controller.options.c_sky_Ns_per_m": [1.0]}},
     ["controller.options.c_sky_Ns_per_m", "no row of this sweep runs one"]),
    ({"base": {"run": {**RUN, "method": SKYHOOK}}, "grid": {"controller.options.1x": [1.0]}},
     ["controller.options.1x", "Python identifier"]),
    ({"base": {"run": {**RUN, "method": SKYHOOK}},
      "random": {"samples": 2, "controller.options.c_sky": {"uniform": [0.0, 1.0]}}},
     ["controller.options.c_sky", "takes"]),
])
def test_a_sweep_refuses_an_option_no_factory_of_it_takes(tables, words):
    with pytest.raises(QcsimInputError) as error:
        plan_from_tables(tables)
    assert all(w in str(error.value) for w in words), str(error.value)


def test_shared_settings_give_a_paper_method_no_options_and_still_check_them():
    from qcsim.sim.config import side_by_side

    shared = {"controller": {"us_star": 1.02, "options": {"c_sky_Ns_per_m": 300.0}}}
    paper = side_by_side({**shared, "run": {"method": "B"}})
    assert paper["controller"] == {"us_star": 1.02} and shared["controller"]["options"]  # a copy
    mine = {**shared, "run": {"method": SKYHOOK}}
    assert side_by_side(mine) is mine
    with pytest.raises(QcsimInputError, match="controller.options.gain"):
        side_by_side({"run": {"method": "B"}, "controller": {"options": {"gain": None}}})


def test_a_swept_options_table_is_written_as_json_not_a_python_repr(tmp_path):
    import json

    plan = plan_from_tables({"base": {"run": {**RUN, "method": SKYHOOK}, "road": ROAD},
                             "grid": {"controller.options": [{"c_sky_Ns_per_m": 100.0}]}})
    run_sweep(plan, tmp_path / "out", executor=_Inline(), progress=False)
    (row,) = _rows(tmp_path / "out")
    assert json.loads(row["controller.options"]) == {"c_sky_Ns_per_m": 100.0}
    assert row["controller.options.c_sky_Ns_per_m"] == "100.0"
