"""The public Python API and users' controllers (factories named by a SPEC) in run, batch, sweep,
the command line and the recording."""

import json
import math
import pathlib

import numpy as np
import pytest

import qcsim
from conftest import run_cli
from qcsim.controllers.lq import design_lq
from qcsim.controllers.pipeline import LQController
from qcsim.outputs.folders import is_qcsim_recording

SHORT = {"run": {"duration_s": 2.0, "transient_s": 0.5}, "road": {"kind": "random", "rms_m": 1e-3, "seed": 2}}
ROOT = pathlib.Path(__file__).resolve().parents[1]
SKYHOOK = f"{ROOT / 'scripts' / 'skyhook.py'}:Skyhook"


def lq_factory(plant):
    """Method B rebuilt by a user: the built-in LQ controller on the plant description it is handed."""
    return LQController(plant, design_lq(plant, "discrete"))


class NaNAt:
    """Commands 0 N, then NaN from t = 0.5 s on."""

    signal_names = ()

    def __init__(self, plant):
        pass

    def reset(self):
        pass

    def __call__(self, m):
        return math.nan if m.t_s >= 0.5 else 0.0

    def signals(self):
        return ()


class RaisesAt(NaNAt):
    def __call__(self, m):
        if m.t_s >= 0.3:
            raise ZeroDivisionError("my bug")
        return 0.0


def test_run_from_a_dict_equals_the_command_line_bit_for_bit(tmp_path):
    settings = {"run": {"method": "B", "duration_s": 2.0, "transient_s": 0.5},
                "road": {"kind": "sine", "amplitude_m": 0.002, "frequency_hz": 4.0}}
    result = qcsim.run(settings)
    assert isinstance(result.trajectory["acc_z1_m_per_s2"], np.ndarray) and result.metrics["rms"]["acc_z1"] > 0
    proc = run_cli("run", "--method", "B", "--duration", "2", "--transient", "0.5", "--amplitude", "0.002",
                   "--out", tmp_path / "cli", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert json.loads((tmp_path / "cli" / "metrics.json").read_text()) == json.loads(json.dumps(result.metrics))
    saved = result.save(tmp_path / "api")
    assert (saved / "trajectory.csv").read_text() == (tmp_path / "cli" / "trajectory.csv").read_text()
    # ... and from the settings file it wrote, and from a RunConfig.
    again = qcsim.run(saved / "settings.toml")
    assert np.array_equal(again.trajectory["acc_z1_m_per_s2"], result.trajectory["acc_z1_m_per_s2"])
    assert qcsim.run(result.config).metrics == result.metrics


def test_a_user_factory_rebuilding_lq_equals_method_b_bit_for_bit():
    builtin = qcsim.run({**SHORT, "run": {**SHORT["run"], "method": "B"}})
    user = qcsim.run(SHORT, controller=lq_factory)
    assert user.config.label == "lq_factory" and user.metrics["controller"]
    for name in ("acc_z1_m_per_s2", "z1_m", "u_command_N", "u_applied_N", "w_hat_m", "s"):
        assert np.array_equal(user.trajectory[name], builtin.trajectory[name]), name
    batch = qcsim.run_batch([{**SHORT, "run": {**SHORT["run"], "method": m}} for m in "AC"]
                            + [qcsim.config(SHORT, controller=lq_factory)])
    assert np.array_equal(batch[2].trajectory["u_command_N"], builtin.trajectory["u_command_N"])
    assert batch[0].config.method == "A" and batch[1].metrics["rms"]["u"] == 0


def test_factory_options_from_a_file_and_settings_rerun_it(tmp_path):
    (tmp_path / "run.toml").write_text(f'[run]\nduration_s = 2.0\n[controller]\nfactory = "{SKYHOOK}"\n'
                                       "options = { c_sky_Ns_per_m = 250.0 }\n")
    proc = run_cli("run", "--config", "run.toml", "--out", "out", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "method Skyhook" in proc.stdout
    first = (tmp_path / "out" / "trajectory.csv").read_text()
    proc = run_cli("run", "--config", tmp_path / "out" / "settings.toml", "--out", "again", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "again" / "trajectory.csv").read_text() == first
    u = qcsim.run(tmp_path / "run.toml").trajectory
    assert np.allclose(u["u_command_N"], -250.0 * u["vel_z1_m_per_s"])  # the option reached the factory


@pytest.mark.parametrize("spec, words", [
    ("no_such_module_here:X", ["controller='no_such_module_here:X'", "ModuleNotFoundError"]),
    (f"{ROOT / 'scripts' / 'skyhook.py'}:Nope", ["Nope is missing"]),
    ("missing/file.py:X", ["an existing Python file"]),
    ("no_such_entry_point", ["entry point", "qcsim.controllers"]),
    (f"{ROOT / 'scripts' / 'skyhook.py'}:DEFAULT_C_SKY_NS_PER_M", ["is not callable"]),
])
def test_a_bad_spec_is_one_line_naming_it(tmp_path, spec, words):
    proc = run_cli("run", "--duration", "1", "--controller", spec, "--out", "new", cwd=tmp_path)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
    assert all(w in proc.stderr for w in words), proc.stderr
    assert not (tmp_path / "new").exists()


def test_a_factory_that_raises_or_returns_no_controller_is_one_line(tmp_path):
    (tmp_path / "bad.py").write_text("def raises(plant):\n    raise RuntimeError('no gains')\n"
                                     "def nothing(plant):\n    return 3\n")
    for name, words in (("raises", "RuntimeError: no gains"), ("nothing", "missing: reset, __call__, signals")):
        proc = run_cli("run", "--duration", "1", "--controller", f"bad.py:{name}", "--out", "new", cwd=tmp_path)
        assert proc.returncode == 2 and words in proc.stderr and proc.stderr.count("\n") == 1, proc.stderr


@pytest.mark.parametrize("factory, at, words", [(NaNAt, 0.5, "commanded u = nan"),
                                                (RaisesAt, 0.3, "raised ZeroDivisionError: my bug")])
def test_a_controller_failing_mid_run_ends_that_run_only(factory, at, words):
    results = qcsim.run_batch([qcsim.config(SHORT, controller=factory), qcsim.config(SHORT, controller=factory),
                               {**SHORT, "run": {**SHORT["run"], "method": "A"}}])
    for r in results[:2]:
        m = r.metrics
        assert m["diverged"] and m["diverged_at_s"] == pytest.approx(at) and words in m["diverged_reason"]
        assert factory.__name__ in m["diverged_reason"]  # the SPEC is named
    assert not results[2].diverged


def test_failing_controller_on_the_command_line_exits_1_with_files_written(tmp_path):
    (tmp_path / "nan.py").write_text("import math\nclass C:\n    signal_names = ()\n"
                                     "    def __init__(self, plant): pass\n"
                                     "    def reset(self): pass\n    def __call__(self, m): return math.nan\n"
                                     "    def signals(self): return ()\n")
    proc = run_cli("run", "--duration", "1", "--controller", "nan.py:C", "--out", "out", cwd=tmp_path)
    assert proc.returncode == 1 and "DIVERGED at t = 0.000 s" in proc.stderr and "nan.py:C" in proc.stderr
    assert json.loads((tmp_path / "out" / "metrics.json").read_text())["diverged"] is True


def test_an_installed_entry_point_is_a_spec(monkeypatch):
    import importlib.metadata

    from qcsim.sim import plugins

    point = importlib.metadata.EntryPoint(name="lq-from-a-package", value="test_api_and_plugins:lq_factory",
                                          group=plugins.ENTRY_POINT_GROUP)
    real = importlib.metadata.entry_points
    monkeypatch.setattr(importlib.metadata, "entry_points",
                        lambda **kw: [point] if kw.get("group") == plugins.ENTRY_POINT_GROUP else real(**kw))
    result = qcsim.run({**SHORT, "run": {**SHORT["run"], "method": "lq-from-a-package"}})
    builtin = qcsim.run({**SHORT, "run": {**SHORT["run"], "method": "B"}})
    assert np.array_equal(result.trajectory["u_command_N"], builtin.trajectory["u_command_N"])


def test_sweep_mixes_methods_and_factories_and_records(tmp_path):
    plan = {"base": {"run": {"duration_s": 1.0, "transient_s": 0.25}, "road": {"kind": "random", "rms_m": 1e-3}},
            "grid": {"run.method": ["A", "C", SKYHOOK], "road.seed": [0, 1]}}
    summary = qcsim.sweep(plan, tmp_path / "sweep", workers=1)
    assert set(summary["by_method"]) == {"A", "C", SKYHOOK} and not summary["failed_rows"]
    assert all(s["rows"] == 2 and s["diverged"] == 0 for s in summary["by_method"].values())
    assert "run.method" in (tmp_path / "sweep" / "sweep.toml").read_text()
    # the user's controller in a Rerun recording, beside a paper method
    results = qcsim.run_batch([qcsim.config(SHORT, controller=SKYHOOK),
                               {**SHORT, "run": {**SHORT["run"], "method": "C"}}])
    path = qcsim.record(results, tmp_path / "mixed.rrd")
    assert is_qcsim_recording(path) and b"Skyhook" in path.read_bytes()
    assert results[0].record(tmp_path / "one.rrd").is_file()


@pytest.mark.slow
def test_figures_are_matplotlib_figures():
    from matplotlib.figure import Figure

    results = {r.config.label: r.run for r in qcsim.run_batch(
        [{**SHORT, "run": {**SHORT["run"], "method": m}} for m in "AC"] + [qcsim.config(SHORT, controller=SKYHOOK)])}
    for fig in (qcsim.figures.time_response(results), qcsim.figures.spectral_density(results),
                qcsim.figures.road_estimate(results["A"])):
        assert isinstance(fig, Figure) and fig.axes[0].lines
    assert len(qcsim.figures.time_response(results).axes[0].lines) == 3
    marked = qcsim.figures.time_response(results, paper_rms={"A": 0.476, "B": 0.521})  # B is not in results: unmarked
    legend = [t.get_text() for t in marked.axes[0].get_legend().texts]
    assert len(marked.axes[0].lines) == 3 + 2 and "Paper RMS of A" in legend[3]


def test_every_public_name_is_documented():
    for name in qcsim.__all__:
        if name != "__version__":
            assert getattr(qcsim, name).__doc__, name
