"""Outputs never cost a user a file: qcsim writes only into new, empty or its own folders, replaces
only its own files, commits a recording only with the outputs, and leaves nothing half-written
when writing fails or is interrupted. Also: provenance (settings.toml reruns a run exactly, the
manifest names the versions), silent failures made loud, and the default metrics window.
In-process (`qcsim.cli.main`), 1 s runs."""

import json
import os

import numpy as np
import pytest

import qcsim.outputs.run_files as run_files
import qcsim.sim.batch as batch
import qcsim.outputs.folders as output
from qcsim.cli import main
from qcsim.outputs.folders import LOCK, MANIFEST, read_manifest

SHORT = ["--duration", "1"]


def _tree(root):
    return sorted(os.path.relpath(os.path.join(d, f), root) for d, _, files in os.walk(root) for f in files)


def _run(capsys, *argv):
    code = main(list(argv))
    return code, capsys.readouterr()


def test_own_folder_keeps_the_users_files_and_replaces_only_qcsims(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert _run(capsys, "run", *SHORT, "--amplitude", "0.001", "--out", "out")[0] == 0
    (tmp_path / "out" / "my_notes.md").write_text("mine")
    assert _run(capsys, "run", *SHORT, "--amplitude", "0.002", "--out", "out")[0] == 0
    assert (tmp_path / "out" / "my_notes.md").read_text() == "mine"
    assert json.loads((tmp_path / "out" / "metrics.json").read_text())["road"]["amplitude_m"] == 0.002
    # From one method to several: qcsim's old files go, the user's stay, nothing temporary is left.
    assert _run(capsys, "run", "--method", "B,C", *SHORT, "--out", "out")[0] == 0
    assert _tree(tmp_path) == sorted(["out/my_notes.md", f"out/{MANIFEST}", f"out/{LOCK}",
                                      *[f"out/{m}/{f}" for m in "BC" for f in run_files.RUN_FILES]])
    manifest = read_manifest(tmp_path / "out")
    assert manifest["complete"] and manifest["command"] == "run" and "my_notes.md" not in manifest["files"]
    assert set(manifest["versions"]) == {"qcsim", "mujoco", "numpy", "scipy", "python"}


def test_a_user_file_in_the_way_of_a_new_one_stops_the_run(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert _run(capsys, "run", *SHORT, "--out", "out")[0] == 0
    (tmp_path / "out" / "A").write_text("the user's file named A")
    before = {p: (tmp_path / p).read_bytes() for p in _tree(tmp_path)}
    code, cap = _run(capsys, "run", "--method", "A,C", *SHORT, "--out", "out")
    assert code == 2 and "A" in cap.err and len(cap.err.strip().splitlines()) == 1
    assert {p: (tmp_path / p).read_bytes() for p in _tree(tmp_path)} == before


def test_recording_inside_the_output_folder_is_one_of_its_files(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    for _ in range(2):  # the second time it replaces its own recording
        assert _run(capsys, "run", *SHORT, "--out", "out", "--rrd", "out/run.rrd")[0] == 0
    assert "run.rrd" in read_manifest(tmp_path / "out")["files"]
    assert output.is_qcsim_recording(tmp_path / "out" / "run.rrd")
    assert _tree(tmp_path) == sorted([f"out/{f}" for f in (*run_files.RUN_FILES, MANIFEST, LOCK, "run.rrd")])


def test_recording_outside_may_replace_only_a_qcsim_recording(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert _run(capsys, "run", *SHORT, "--out", "a", "--rrd", "r.rrd")[0] == 0
    assert _run(capsys, "run", *SHORT, "--out", "b", "--rrd", "r.rrd")[0] == 0  # qcsim's own: replaced
    (tmp_path / "theirs.rrd").write_bytes(b"RRF2 a recording of another program")
    code, cap = _run(capsys, "run", *SHORT, "--out", "c", "--rrd", "theirs.rrd")
    assert code == 2 and "--rrd" in cap.err and not (tmp_path / "c").exists()


def test_failed_writing_commits_neither_outputs_nor_recording(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)

    def broken(result, folder):
        folder.mkdir(exist_ok=True)
        (folder / "metrics.json").write_text("{")
        raise OSError(28, "No space left on device", str(folder / "trajectory.csv"))

    monkeypatch.setattr(run_files, "write_run_files", broken)
    code, cap = _run(capsys, "run", *SHORT, "--out", "deep/er/out", "--rrd", "rec/r.rrd")
    assert code == 2 and "No space left" in cap.err and len(cap.err.strip().splitlines()) == 1
    assert "Traceback" not in cap.err and list(tmp_path.iterdir()) == []  # no folder made, no temporary left


@pytest.mark.parametrize("stage", ["while simulating", "while writing"])
def test_ctrl_c_in_run_exits_130_and_leaves_the_folder_as_it_was(tmp_path, monkeypatch, capsys, stage):
    monkeypatch.chdir(tmp_path)
    assert _run(capsys, "run", *SHORT, "--out", "out")[0] == 0
    (tmp_path / "out" / "mine.txt").write_text("mine")
    before = {p: (tmp_path / p).read_bytes() for p in _tree(tmp_path)}

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    target = (batch, "run") if stage == "while simulating" else (run_files, "write_run_files")
    monkeypatch.setattr(*target, interrupted)
    code, cap = _run(capsys, "run", *SHORT, "--amplitude", "0.003", "--out", "out")
    assert code == 130 and cap.err.strip().splitlines() == ["qcsim: interrupted; nothing half-written was left"]
    assert {p: (tmp_path / p).read_bytes() for p in _tree(tmp_path)} == before
    assert sorted(os.listdir(tmp_path)) == ["out"]


def test_os_error_while_moving_into_place_changes_nothing(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert _run(capsys, "run", *SHORT, "--out", "out")[0] == 0
    before = {p: (tmp_path / p).read_bytes() for p in _tree(tmp_path)}

    def read_only(src, dst):
        raise PermissionError(13, "Permission denied", str(dst))

    monkeypatch.setattr(output.os, "replace", read_only)
    code, cap = _run(capsys, "run", *SHORT, "--amplitude", "0.003", "--out", "out")
    assert code == 2 and "Permission denied" in cap.err and len(cap.err.strip().splitlines()) == 1
    assert {p: (tmp_path / p).read_bytes() for p in _tree(tmp_path)} == before


def test_settings_toml_reruns_the_run_bit_for_bit(tmp_path, monkeypatch, capsys):
    road = tmp_path / "road.csv"
    t = np.arange(0, 1.51, 0.005)
    road.write_text("t_s,w_m\n" + "".join(f"{float(a)!r},{float(1e-3 * np.sin(9 * a))!r}\n" for a in t))
    monkeypatch.chdir(tmp_path)
    args = ["run", "--method", "A", "--road", "csv", "--road-file", "road.csv", "--duration", "1.5",
            "--control", "us_star=1.2", "--param", "m1_kg=41.5", "--out", "first"]
    toml = tmp_path / "noise.toml"
    toml.write_text("[noise]\npos_m = 1e-5\nseed = 4\n")
    assert _run(capsys, *args, "--config", str(toml))[0] == 0
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)  # the CSV road is recorded with its absolute path
    assert _run(capsys, "run", "--config", str(tmp_path / "first" / "settings.toml"), "--out", "again")[0] == 0
    first = json.loads((tmp_path / "first" / "metrics.json").read_text())
    again = json.loads((elsewhere / "again" / "metrics.json").read_text())
    assert first == again  # every number, the settings, the rig and the controller, exactly
    assert first["controller"]["us_star"] == 1.2 and first["noise"]["seed"] == 4
    assert (tmp_path / "first" / "trajectory.csv").read_bytes() == (elsewhere / "again" / "trajectory.csv").read_bytes()


def test_default_window_fits_the_run_and_an_explicit_one_is_strict(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert _run(capsys, "run", "--duration", "2", "--out", "out")[0] == 0
    assert json.loads((tmp_path / "out" / "metrics.json").read_text())["window_s"] == [0.5, 2.0]
    code, cap = _run(capsys, "run", "--duration", "2", "--transient", "2", "--out", "out2")
    assert code == 2 and "run.transient_s" in cap.err


def test_a_force_mujoco_would_discard_ends_the_run_as_diverged():
    from qcsim.sim.config import RunConfig
    from qcsim.rig.simulators import MujocoPlant
    from qcsim.sim.simulation import simulate

    class Huge:
        signal_names = ()

        def reset(self):
            pass

        def __call__(self, m):
            return 1e11 if m.t_s >= 0.3 else 0.0

        def signals(self):
            return ()

    config = RunConfig(duration_s=1.0)
    tr = simulate(MujocoPlant(config.rig, config.make_road()), Huge(), duration_s=1.0)
    assert tr.diverged and tr.diverged_at_s == pytest.approx(0.3) and "1e+11" in tr.diverged_reason
    # And MuJoCo's own warnings are read back, never passed over: a control it discards.
    plant = MujocoPlant(config.rig, config.make_road())
    plant.reset(10)
    plant.advance(np.zeros(1))
    assert plant.failures() is None
    for _ in range(plant.params.delay_periods + 1):
        plant.advance(np.array([1e12]))
    assert "mjWARN_BADCTRL" in plant.failures()[0]
    plant.close()


def test_view_reports_a_failing_viewer(tmp_path, monkeypatch, capsys):
    import subprocess

    import qcsim.outputs.recording as recording

    monkeypatch.chdir(tmp_path)
    assert _run(capsys, "run", *SHORT, "--out", "out", "--rrd", "out/r.rrd")[0] == 0
    monkeypatch.setattr(recording, "has_display", lambda: True)
    real_run = subprocess.run  # the recording's check (a child reading it) runs; the viewer fails
    monkeypatch.setattr(subprocess, "run", lambda argv, **k: subprocess.CompletedProcess(argv, 3)
                        if argv[1:3] == ["-m", "rerun"] else real_run(argv, **k))
    code, cap = _run(capsys, "view", "out/r.rrd")
    assert code == 1 and "exited with code 3" in cap.err


def test_version_and_exit_codes_in_help(capsys):
    from qcsim import __version__

    assert main(["--version"]) == 0 and capsys.readouterr().out.strip() == f"qcsim {__version__}"
    assert main(["--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    for code in ("0 success", "1 a run diverged", "2 bad input", "70 an internal error", "130 interrupted"):
        assert code in text
