"""Hostile and careless input through the doors of issues 22 and 23 (the benchmark, the shipped
controllers' options, the linear models), each a case that once went wrong: a Ctrl-C during a
calibration that crashed the process, scenario names one file apart on a case-insensitive file
system, shipped controllers whose options qcsim could not see, linear models of plug-ins that
python-control refused or that silently dropped numbers."""

from __future__ import annotations

import subprocess
import sys
import textwrap
import threading

import numpy as np
import pytest

import qcsim
from qcsim.cli import main
from qcsim.errors import QcsimInputError


def _cli(capsys, *argv) -> tuple[int, str]:
    code = main(list(argv))
    return code, capsys.readouterr().err.strip()


# --- Ctrl-C during a calibration ------------------------------------------------------------

def test_an_interrupted_calibration_ends_its_threads_and_raises(monkeypatch):
    """A Ctrl-C inside a calibration's batch (in the caller's thread) reaches the caller, and every
    calibration thread has ended by then: none is left inside MuJoCo for the interpreter's shutdown."""
    import qcsim.sim.batch as batch
    from qcsim.sim.config import build_config
    from qcsim.studies.calibrate import calibrate_amplitudes

    calls = []

    def interrupted(configs, **kwargs):
        calls.append(threading.current_thread())
        raise KeyboardInterrupt

    monkeypatch.setattr(batch, "run_batch", interrupted)
    before = set(threading.enumerate())
    jobs = [(build_config({"run": {"method": "C", "duration_s": 1.0}, "road": {"kind": kind}}), 1.0)
            for kind in ("sine", "random")]
    with pytest.raises(KeyboardInterrupt):
        calibrate_amplitudes(jobs, nthread=1)
    assert calls == [threading.main_thread()]  # the batch ran in the caller's thread, where signals land
    assert set(threading.enumerate()) <= before  # the calibration threads are gone


@pytest.mark.slow
def test_sigint_during_a_calibration_exits_cleanly_not_by_a_segfault():
    """The real engine, a real SIGINT 3 s into the reproduction's calibration: the process ends by
    its own handler (exit 0 here), not by a segmentation fault (exit -11, once)."""
    script = textwrap.dedent("""
        import os, signal, threading
        # Ctrl-C as a terminal's process has it, whatever the test runner's worker process handed
        # down (a child inherits an ignored or blocked SIGINT)
        signal.signal(signal.SIGINT, signal.default_int_handler)
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
        from qcsim.sim.config import build_config
        from qcsim.studies.calibrate import calibrate_amplitudes
        from qcsim.studies.reproduce.spec import ROADS
        # runs of 100 s (the reproduction's are 25 s): the calibration lasts far beyond 3 s on any
        # machine. (With 25 s runs, once in a full suite, the signal never landed: exit 0, no output,
        # no error; not seen again in 9 runs alone, under load or with the suite's signal state watched.)
        jobs = [(build_config({"run": {"method": "C", "duration_s": 100.0, "transient_s": 5.0},
                               "road": dict(road["road"])}), road["paper"]["C"]["acc_z1"]) for road in ROADS.values()]
        threading.Timer(3.0, lambda: os.kill(os.getpid(), signal.SIGINT)).start()
        try:
            calibrate_amplitudes(jobs, nthread=2)
        except KeyboardInterrupt:
            print("interrupted", flush=True)
    """)
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and proc.stdout.strip() == "interrupted", (proc.returncode, proc.stderr[-2000:])


# --- benchmark scenarios: names are files -----------------------------------------------------

def _scenario(name, **extra):
    return {"scenario": {name: {"road": {"kind": "sine"}, **extra}}}


@pytest.mark.parametrize("tables, words", [
    ({"scenario": {"x": {"road": {"kind": "sine"}}, "X": {"road": {"kind": "sine"}}}}, "ignoring case"),
    (_scenario("BUMP"), "ignoring case"),
    ({"scenario": {"g1": {"group": "mine", "road": {"kind": "sine"}},
                   "g2": {"group": "MINE", "road": {"kind": "sine"}}}}, "differ by more than case"),
    (_scenario("x", group="Paper"), "differ by more than case"),
])
def test_scenario_and_group_names_one_case_apart_are_refused(tables, words):
    """settings/x/ and settings/X/ (or benchmark_g.rrd and benchmark_G.rrd) are one file on macOS's
    and Windows' file systems: one run's settings would replace the other's. Refused, as the
    controllers' names are."""
    from qcsim.studies.benchmark.scenarios import load_scenarios, merged, scenarios_from_tables

    with pytest.raises(QcsimInputError, match=words):
        merged(load_scenarios(), scenarios_from_tables(tables, "mine.toml"))


def test_a_scenario_in_a_builtin_group_spelt_alike_is_kept():
    from qcsim.studies.benchmark.scenarios import load_scenarios, merged, scenarios_from_tables

    mine = scenarios_from_tables(_scenario("x", group="paper"), "mine.toml")
    assert merged(load_scenarios(), mine)[-1].group == "paper"


def test_benchmark_refuses_case_twins_before_anything_is_written(tmp_path, capsys):
    path = tmp_path / "s.toml"
    path.write_text('[scenario.x]\nroad = { kind = "sine" }\n[scenario.X]\nroad = { kind = "sine" }\n')
    out = tmp_path / "out"
    code, err = _cli(capsys, "benchmark", "--no-shipped", "--method", "C", "--workers", "1", "--scenarios",
                     str(path), "--out", str(out))
    assert code == 2 and len(err.splitlines()) == 1 and "scenario.X" in err and "ignoring case" in err, err
    assert not out.exists()


# --- shipped controllers' options: visible to qcsim -------------------------------------------

SHIPPED_DEFAULTS = {
    "skyhook": {"c_sky_Ns_per_m": 1250.0},
    "groundhook": {"c_gnd_Ns_per_m": 50.0},
    "hybrid": {"alpha": 0.85, "c_sky_Ns_per_m": 1500.0, "c_gnd_Ns_per_m": 50.0},
    "pid": {"Kp_Ns_per_m": 1250.0, "Ki_N_per_m": 1000.0, "Kd_kg": 5.0, "tau_d_s": 0.02},
    "lqg": {"road_rate_std_m_per_s": 0.05, "force_noise_std_N": 200.0, "vel_noise_std_m_per_s": 3e-3,
            "pos_noise_std_m": 1e-6, "delay": "augmented"},
}


@pytest.mark.parametrize("name", sorted(SHIPPED_DEFAULTS))
def test_shipped_factories_declare_their_options(name):
    """Each factory's signature lists exactly the options it checks itself (its OPTIONS) with the
    defaults it uses, so qcsim checks names and kinds up front and records the defaults."""
    import importlib

    from qcsim.sim.plugins import effective_options, factory_options

    taken = factory_options(name)
    module = importlib.import_module(f"qcsim.controllers.literature.{name}")
    assert not taken.any_name and tuple(taken.defaults) == module.OPTIONS
    assert effective_options(name, {}) == SHIPPED_DEFAULTS[name]  # lqg's Q and r: the plant's (None)


def test_lqg_with_Q_and_r_none_is_the_plants_design():
    from qcsim.controllers.literature.lqg import LQG
    from qcsim.rig.equations import CostWeights
    from qcsim.rig.params import RigParameters
    from qcsim.sim.design import plant_description

    plant = plant_description(RigParameters.default(), CostWeights())
    a, b = LQG(plant), LQG(plant, Q=None, r=None)
    assert all(np.array_equal(x, y) for x, y in zip(a.linear_form(), b.linear_form(), strict=True))


def test_settings_toml_records_a_shipped_controllers_defaults(tmp_path, capsys):
    import tomllib

    code, err = _cli(capsys, "run", "--controller", "skyhook", "--duration", "0.3", "--out", str(tmp_path / "r"))
    assert code == 0, err
    settings = tomllib.loads((tmp_path / "r" / "settings.toml").read_text())
    assert settings["controller"]["options"] == {"c_sky_Ns_per_m": 1250.0}


def test_each_shipped_plugin_gets_the_options_it_takes(tmp_path, capsys):
    """`--controller skyhook --controller lqg --control c_sky_Ns_per_m=800`: the skyhook's option,
    not an error of the LQG's (as the docs say of several plug-ins)."""
    import tomllib

    out = tmp_path / "r"
    code, err = _cli(capsys, "run", "--controller", "skyhook", "--controller", "lqg", "--control",
                     "c_sky_Ns_per_m=800", "--duration", "0.3", "--out", str(out))
    assert code == 0, err
    sky = tomllib.loads((out / "skyhook" / "settings.toml").read_text())["controller"]["options"]
    lqg = tomllib.loads((out / "lqg" / "settings.toml").read_text())["controller"]["options"]
    assert sky == {"c_sky_Ns_per_m": 800.0} and "c_sky_Ns_per_m" not in lqg


@pytest.mark.parametrize("grid, words", [
    ('"run.method" = ["skyhook"]\n"controller.options.nosuch" = [1.0]', "controller.options.nosuch"),
    ('"run.method" = ["skyhook"]\n"controller.options.c_sky_Ns_per_m" = ["soft"]', "a number"),
    ('"run.method" = ["skyhook", "lqg"]\n"controller.options.c_sky_Ns_per_m" = [100.0]', "an option lqg takes"),
])
def test_a_sweep_over_a_shipped_option_is_checked_before_anything_runs(tmp_path, capsys, grid, words):
    """Once every row failed at run time (exit 1, a folder of failures); now exit 2, one line, nothing written."""
    path = tmp_path / "s.toml"
    path.write_text(f"[base]\nrun = {{ duration_s = 0.3 }}\n[grid]\n{grid}\n")
    out = tmp_path / "out"
    code, err = _cli(capsys, "sweep", "--config", str(path), "--workers", "1", "--out", str(out))
    assert code == 2 and len(err.splitlines()) == 1 and words in err, err
    assert not out.exists()


# --- linear models of plug-ins ----------------------------------------------------------------

class _Static:
    """A static plug-in u = −500·ż1 with its linear form (or a broken one, by subclassing)."""

    signal_names = ()

    def __init__(self, plant):
        pass

    def reset(self):
        pass

    def __call__(self, m):
        return -500.0 * m.vel_z1_m_per_s

    def signals(self):
        return ()

    def linear_form(self):
        Dc = np.zeros((1, 6))
        Dc[0, 1] = -500.0
        return np.zeros((0, 0)), np.zeros((0, 6)), np.zeros((1, 0)), Dc


class _Raises(_Static):
    def linear_form(self):
        raise RuntimeError("no form today")


class _Complex(_Static):
    def linear_form(self):
        Ac, Bc, Cc, Dc = super().linear_form()
        return Ac, Bc, Cc, Dc + 1j  # the cast to float would drop the imaginary parts


def test_closed_loop_model_of_a_spec_with_dots():
    """`package.module:NAME` and `path/file.py:NAME` hold a '.', which python-control refuses in a
    system's name: once a ValueError of python-control's, for the shipped skyhook by its module SPEC."""
    by_module = qcsim.closed_loop_model({"run": {"method": "qcsim.controllers.literature.skyhook:Skyhook"}})
    by_entry_point = qcsim.closed_loop_model({"run": {"method": "skyhook"}})
    assert np.array_equal(by_module.A, by_entry_point.A) and "." not in by_module.name
    cut = qcsim.closed_loop_model({"run": {"method": "qcsim.controllers.literature.skyhook:Skyhook"}}, cut=True)
    assert np.allclose(np.sort_complex(cut.feedback(1).poles()), np.sort_complex(by_module.poles()))


@pytest.mark.parametrize("factory, words", [(_Raises, "it raised RuntimeError: no form today"),
                                            (_Complex, "finite arrays")])
def test_a_broken_linear_form_is_one_line(factory, words):
    with pytest.raises(QcsimInputError, match=words):
        qcsim.closed_loop_model(None, controller=factory)


@pytest.mark.parametrize("dof", [1, "3", True, 3.0, None])
def test_dof_is_the_whole_number_2_or_3(dof):
    with pytest.raises(QcsimInputError, match="dof="):
        qcsim.linear_model(dof=dof)
    with pytest.raises(QcsimInputError, match="dof="):
        qcsim.closed_loop_model({"run": {"method": "B"}}, dof=dof)


@pytest.mark.parametrize("rig, words", [({"pole_friction_z1_N": 8.0}, "pole friction"),
                                        ({"valve_time_constant_s": 0.01}, "valve lag")])
def test_the_linear_models_say_what_of_the_rig_they_leave_out(rig, words):
    """As the stability report's `not_in_the_linear_loop` does: a QcsimWarning naming it."""
    from qcsim.errors import QcsimWarning

    for build in (lambda: qcsim.linear_model({"rig": rig}),
                  lambda: qcsim.closed_loop_model({"run": {"method": "B"}, "rig": rig}),
                  lambda: qcsim.closed_loop_model({"run": {"method": "B"}, "rig": rig}, cut=True)):
        with pytest.warns(QcsimWarning, match=words):
            build()


def test_a_plain_rig_has_nothing_left_out():
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        qcsim.linear_model()
        qcsim.closed_loop_model({"run": {"method": "B"}})


# --- frequency-response of a controller that is not linear ------------------------------------

@pytest.mark.slow
def test_frequency_response_says_why_a_controller_has_no_model(tmp_path, capsys):
    """`--controller mpc`: the engine's gains only, and the line and the JSON say why (not linear),
    where once the model and the margins were silently missing."""
    import json

    out = tmp_path / "fr"
    code = main(["frequency-response", "--method", "A", "--controller", "mpc", "--frequencies", "4",
                 "--sine-duration", "1", "--fit-window", "0.5", "--out", str(out)])
    cap = capsys.readouterr()
    assert code == 0, cap.err
    doc = json.loads((out / "frequency_response.json").read_text())
    assert set(doc["no_model"]) == {"A", "mpc"} and "mpc" not in doc["model"] and "mpc" not in doc["margins"]
    line = next(x for x in cap.out.splitlines() if x.startswith("mpc:"))
    assert "no model curve or margins: not linear" in line, line
