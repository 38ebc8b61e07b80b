"""Hostile input across every command, in-process: each case must exit with its code and one line
naming the setting or path, show no traceback, and change nothing on disk (a user's file placed in
the target folder beforehand included). Every case fails before any simulation runs, so the table
is fast."""

import os
import socket

import pytest

from conftest import tree_snapshot
from qcsim.cli import main

SHORT = ["--duration", "1"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _setup(tmp):
    """The user's own files, present before every case."""
    (tmp / "mine.txt").write_text("the user's notes\n")
    (tmp / "mine.rrd").write_bytes(b"not a recording of qcsim's")
    (tmp / "user_dir").mkdir()
    (tmp / "user_dir" / "data.csv").write_text("1,2\n")
    (tmp / "out").mkdir()
    (tmp / "out" / "user.txt").write_text("placed in the target folder beforehand\n")
    (tmp / "binary.csv").write_bytes(bytes(range(256)) * 4)
    (tmp / "nul.csv").write_bytes(b"0,0\n\x00\x00\n1,0\n")
    (tmp / "negative.csv").write_text("t_s,w_m\n-0.5,0\n0,0\n2,0.001\n")
    (tmp / "absurd.csv").write_text("t_s,w_m\n0,0\n0.5,1e300\n2,0\n")
    (tmp / "short.csv").write_text("0,0\n0.5,0.001\n")
    (tmp / "binary.toml").write_bytes(b"\xff\xfe\x00[run]\x00\x81")
    (tmp / "corrupt.rrd").write_bytes(b"this is no recording")
    (tmp / "sweep.toml").write_text('[base]\nrun = { duration_s = 1.0 }\n[grid]\n"run.method" = ["C"]\n')
    (tmp / "not_a_folder").write_text("x")
    os.symlink(tmp / "user_dir", tmp / "link_dir")


def _toml(tmp, text):
    path = tmp / "case.toml"
    path.write_text(text)
    return str(path)


# (id, argv, expected exit code, words the one line must hold). In argv, "{tmp}" is the case's folder,
# "{port}" a loopback port where nothing listens, and "@TOML:..." a settings file with that text.
CASES = [
    # output folders and files
    ("out-dot", ["run", *SHORT, "--out", "."], 2, ["--out", "working folder"]),
    ("out-empty-string", ["run", *SHORT, "--out", ""], 2, ["--out", "not empty"]),
    ("out-dot-slash", ["run", *SHORT, "--out", "./"], 2, ["--out"]),
    ("out-parent", ["run", *SHORT, "--out", ".."], 2, ["--out"]),
    ("out-is-a-file", ["run", *SHORT, "--out", "mine.txt"], 2, ["--out", "existing file"]),
    ("out-user-folder", ["run", *SHORT, "--out", "out"], 2, ["--out", "not qcsim's"]),
    ("out-user-folder-2", ["run", *SHORT, "--out", "user_dir"], 2, ["--out", "not qcsim's"]),
    ("out-under-a-file", ["run", *SHORT, "--out", "mine.txt/run"], 2, ["--out", "is a file"]),
    ("out-symlink", ["run", *SHORT, "--out", "link_dir"], 2, ["--out", "symbolic link"]),
    ("out-multi-user-folder", ["run", "--method", "A,B", *SHORT, "--out", "out"], 2, ["--out"]),
    ("rrd-folder", ["run", *SHORT, "--out", "new", "--rrd", "user_dir"], 2, ["--rrd", "this is a folder"]),
    ("rrd-folder-named-rrd", ["run", *SHORT, "--out", "new", "--rrd", "{tmp}"], 2, ["--rrd", "this is a folder"]),
    ("rrd-not-rrd", ["run", *SHORT, "--out", "new", "--rrd", "mine.txt"], 2, ["--rrd", ".rrd"]),
    ("rrd-user-file", ["run", *SHORT, "--out", "new", "--rrd", "mine.rrd"], 2, ["--rrd", "neither"]),
    ("rrd-under-a-file", ["run", *SHORT, "--out", "new", "--rrd", "mine.txt/x.rrd"], 2, ["--rrd", "is a file"]),
    ("rrd-takes-a-method-folder", ["run", "--method", "A,B", *SHORT, "--out", "new", "--rrd", "new/A/x.rrd"], 2,
     ["--rrd", "does not write itself"]),
    ("connect-malformed", ["run", *SHORT, "--out", "new", "--connect", "localhost"], 2, ["--connect"]),
    ("connect-no-port", ["run", *SHORT, "--out", "new", "--connect", "rerun+http://127.0.0.1/proxy"], 2,
     ["--connect"]),
    ("connect-bad-port", ["run", *SHORT, "--out", "new", "--connect", "rerun+http://127.0.0.1:99999/proxy"], 2,
     ["--connect"]),
    ("connect-nobody-listens", ["run", *SHORT, "--out", "new", "--connect", "rerun+http://127.0.0.1:{port}/proxy"],
     2, ["--connect", "nothing answers"]),
    ("spawn-no-display", ["run", *SHORT, "--out", "new", "--spawn"], 2, ["--spawn", "display"]),
    # numbers and words on the command line
    ("duration-text", ["run", "--duration", "abc", "--out", "new"], 2, ["--duration", "plain decimal"]),
    ("duration-huge", ["run", "--duration", "1e9", "--out", "new"], 2, ["run.duration_s", "GB"]),
    ("duration-1e6", ["run", "--duration", "1e6", "--out", "new"], 2, ["run.duration_s", "GB"]),
    ("duration-nan", ["run", "--duration", "nan", "--out", "new"], 2, ["--duration", "finite"]),
    ("duration-underscore", ["run", "--duration", "1_0", "--out", "new"], 2, ["--duration", "plain decimal"]),
    ("duration-arabic-digit", ["run", "--duration", "\u0661", "--out", "new"], 2, ["--duration", "plain decimal"]),
    ("param-underscore", ["run", "--param", "m1_kg=4_0", "--out", "new"], 2, ["m1_kg", "plain decimal"]),
    ("control-underscore", ["run", "--method", "A", "--control", "us_star=1_0", "--out", "new"], 2,
     ["controller.us_star"]),
    ("count-arabic-digit", ["sweep", "--config", "sweep.toml", "--workers", "\u0662", "--out", "new"], 2,
     ["--workers", "digits"]),
    ("duration-zero", ["run", "--duration", "0", "--out", "new"], 2, ["run.duration_s"]),
    ("transient-too-late", ["run", "--duration", "2", "--transient", "5", "--out", "new"], 2, ["run.transient_s"]),
    ("transient-negative", ["run", *SHORT, "--transient", "-1", "--out", "new"], 2, ["run.transient_s"]),
    ("delay-absurd", ["run", *SHORT, "--param", "delay_s=100", "--out", "new"], 2, ["rig.delay_s"]),
    ("delay-beyond-run", ["run", "--duration", "0.5", "--param", "delay_s=0.6", "--out", "new"], 2, ["rig.delay_s"]),
    ("mass-tiny", ["run", *SHORT, "--param", "m1_kg=1e-300", "--out", "new"], 2, ["rig.m1_kg"]),
    ("stiffness-huge", ["run", *SHORT, "--param", "k1_N_per_m=1e300", "--out", "new"], 2, ["rig.k1_N_per_m"]),
    ("timestep-tiny", ["run", *SHORT, "--param", "timestep_s=1e-9", "--out", "new"], 2, ["rig.timestep_s"]),
    ("control-period-many-steps", ["run", *SHORT, "--param", "control_period_s=0.9", "--out", "new"], 2,
     ["rig.control_period_s"]),
    ("param-text", ["run", *SHORT, "--param", "m1_kg=abc", "--out", "new"], 2, ["param m1_kg"]),
    ("param-no-equals", ["run", *SHORT, "--param", "m1_kg", "--out", "new"], 2, ["param"]),
    ("param-unknown", ["run", *SHORT, "--param", "wheels=4", "--out", "new"], 2, ["rig.wheels"]),
    ("method-unknown", ["run", *SHORT, "--method", "Z", "--out", "new"], 2, ["run.method"]),
    ("method-twice", ["run", *SHORT, "--method", "A,A", "--out", "new"], 2, ["method"]),
    ("road-unknown", ["run", *SHORT, "--road", "gravel", "--out", "new"], 2, ["road.kind"]),
    ("sine-above-physics-nyquist", ["run", *SHORT, "--frequency", "5000", "--out", "new"], 2,
     ["road.frequency_hz", "Nyquist"]),
    ("random-above-physics-nyquist", ["run", *SHORT, "--road", "random", "--bandwidth", "2000", "--out", "new"], 2,
     ["road.bandwidth_hz", "Nyquist"]),
    ("amplitude-metres-not-mm", ["run", *SHORT, "--amplitude", "5", "--out", "new"], 2, ["road.amplitude_m"]),
    ("flag-of-another-road", ["run", *SHORT, "--road", "random", "--frequency", "3", "--out", "new"], 2,
     ["--frequency"]),
    ("csv-road-without-file", ["run", *SHORT, "--road", "csv", "--out", "new"], 2, ["--road-file"]),
    ("csv-road-missing", ["run", *SHORT, "--road", "csv", "--road-file", "gone.csv", "--out", "new"], 2,
     ["road_file"]),
    ("csv-road-binary", ["run", *SHORT, "--road", "csv", "--road-file", "binary.csv", "--out", "new"], 2,
     ["road_file", "text"]),
    ("csv-road-nul", ["run", *SHORT, "--road", "csv", "--road-file", "nul.csv", "--out", "new"], 2,
     ["road_file", "NUL"]),
    ("csv-road-negative-time", ["run", *SHORT, "--road", "csv", "--road-file", "negative.csv", "--out", "new"], 2,
     ["road_file", "starting at 0"]),
    ("csv-road-absurd-value", ["run", *SHORT, "--road", "csv", "--road-file", "absurd.csv", "--out", "new"], 2,
     ["road_file", "metres"]),
    ("csv-road-too-short", ["run", "--duration", "2", "--road", "csv", "--road-file", "short.csv", "--out", "new"], 2,
     ["run.duration_s", "road file's length"]),
    ("csv-road-is-a-folder", ["run", *SHORT, "--road", "csv", "--road-file", "user_dir", "--out", "new"], 2,
     ["road_file"]),
    ("iso-class-unknown", ["run", *SHORT, "--road", "iso8608", "--iso-class", "Z", "--out", "new"], 2,
     ["road.road_class"]),
    ("iso-speed-absurd", ["run", *SHORT, "--road", "iso8608", "--speed", "1e6", "--out", "new"], 2,
     ["road.speed_m_per_s"]),
    ("seed-negative", ["run", *SHORT, "--road", "random", "--seed", "-3", "--out", "new"], 2, ["road.seed"]),
    ("control-T-one-number", ["run", *SHORT, "--method", "A", "--control", "T=0.5", "--out", "new"], 2,
     ["controller.T"]),
    ("control-observer-word", ["run", *SHORT, "--method", "A", "--control", "observer=maybe", "--out", "new"], 2,
     ["controller.observer"]),
    ("control-us-star-text", ["run", *SHORT, "--method", "A", "--control", "us_star=abc", "--out", "new"], 2,
     ["controller.us_star", "plain decimal"]),
    ("unknown-flag", ["run", *SHORT, "--colour", "red"], 2, ["unrecognized arguments"]),
    # settings files
    ("toml-duration-text", ["run", "--config", "@TOML:[run]\nduration_s = \"2\"\n", "--out", "new"], 2,
     ["run.duration_s", "without quotes"]),
    ("toml-mass-text", ["run", "--config", "@TOML:[rig]\nm1_kg = \"44\"\n", "--out", "new"], 2,
     ["rig.m1_kg", "without quotes"]),
    ("toml-method-number", ["run", "--config", "@TOML:[run]\nmethod = 3\n", "--out", "new"], 2, ["run.method"]),
    ("toml-factory-number", ["run", "--config", "@TOML:[controller]\nfactory = 3\n", "--out", "new"], 2,
     ["controller.factory", "in quotes"]),
    ("toml-options-not-table", ["run", "--config", "@TOML:[controller]\noptions = 3\n", "--out", "new"], 2,
     ["controller.options", "keyword arguments"]),
    ("toml-encoder-negative", ["run", "--config", "@TOML:[noise]\nencoder_resolution_m = -1\n", "--out", "new"], 2,
     ["noise.encoder_resolution_m", "encoder step"]),
    ("param-friction-negative", ["run", "--duration", "1", "--param", "pole_friction_z1_N=-1", "--out", "new"], 2,
     ["rig.pole_friction_z1_N"]),
    ("controller-folder", ["run", "--duration", "1", "--controller", "user_dir", "--out", "new"], 2, ["controller="]),
    ("identify-fit-empty", ["identify", "--data", "mine.txt", "--fit", "", "--out", "new"], 2, ["--fit"]),
    ("identify-not-csv", ["identify", "--data", "mine.txt", "--fit", "c_Ns_per_m", "--out", "new"], 2,
     ["--data", "missing: time_s"]),
    ("toml-T-number", ["run", "--config", "@TOML:[run]\nmethod = \"A\"\nduration_s = 1.0\n[controller]\nT = 0.5\n",
                       "--out", "new"], 2, ["controller.T", "list of four"]),
    ("toml-observer-boolean", ["run", "--config", "@TOML:[controller]\nobserver = true\n", "--out", "new"], 2,
     ["controller.observer", "boolean", "in quotes"]),
    ("toml-design-number", ["run", "--config", "@TOML:[controller]\ndesign = 1\n", "--out", "new"], 2,
     ["controller.design"]),
    ("toml-road-kind-number", ["run", "--config", "@TOML:[road]\nkind = 3\n", "--out", "new"], 2, ["road.kind"]),
    ("toml-road-path-number", ["run", "--config", "@TOML:[road]\nkind = \"csv\"\npath = 3\n", "--out", "new"], 2,
     ["road.path"]),
    ("toml-amplitude-list", ["run", "--config", "@TOML:[road]\namplitude_m = [1]\n", "--out", "new"], 2,
     ["road.amplitude_m", "list"]),
    ("toml-noise-seed-float", ["run", "--config", "@TOML:[noise]\nseed = 1.5\n", "--out", "new"], 2, ["noise.seed"]),
    ("toml-unknown-setting", ["run", "--config", "@TOML:[rig]\nwheels = 4\n", "--out", "new"], 2, ["rig.wheels"]),
    ("toml-unknown-table", ["run", "--config", "@TOML:[engine]\nx = 1\n", "--out", "new"], 2, ["config.engine"]),
    ("toml-table-not-table", ["run", "--config", "@TOML:run = 3\n", "--out", "new"], 2, ["config.run"]),
    ("toml-syntax", ["run", "--config", "@TOML:[rig\n", "--out", "new"], 2, ["config", "valid TOML"]),
    ("toml-binary", ["run", "--config", "binary.toml", "--out", "new"], 2, ["config", "not UTF-8"]),
    ("toml-missing", ["run", "--config", "gone.toml", "--out", "new"], 2, ["config"]),
    ("toml-is-a-folder", ["run", "--config", "user_dir", "--out", "new"], 2, ["config"]),
    # reproduce
    ("reproduce-out-dot", ["reproduce", "--out", "."], 2, ["--out"]),
    ("reproduce-user-folder", ["reproduce", "--out", "out"], 2, ["--out", "not qcsim's"]),
    ("reproduce-out-file", ["reproduce", "--out", "mine.txt"], 2, ["--out"]),
    ("reproduce-tune-evals", ["reproduce", "--tune-evals", "0", "--out", "new"], 2, ["--tune-evals"]),
    ("reproduce-duration", ["reproduce", "--duration", "-1", "--out", "new"], 2, ["run.duration_s"]),
    # sweep
    ("sweep-user-folder", ["sweep", "--config", "sweep.toml", "--out", "out"], 2, ["--out", "not qcsim's"]),
    ("sweep-out-dot", ["sweep", "--config", "sweep.toml", "--out", "."], 2, ["--out"]),
    ("sweep-missing-file", ["sweep", "--config", "gone.toml", "--out", "new"], 2, ["config"]),
    ("sweep-binary-file", ["sweep", "--config", "binary.toml", "--out", "new"], 2, ["config", "not UTF-8"]),
    ("sweep-base-not-table", ["sweep", "--config", "@TOML:base = 3\n", "--out", "new"], 2, ["sweep.base"]),
    ("sweep-workers", ["sweep", "--config", "sweep.toml", "--workers", "0", "--out", "new"], 2, ["--workers"]),
    # view, bench, tune, the command itself
    ("view-missing", ["view", "gone.rrd"], 2, ["FILE"]),
    ("view-corrupt", ["view", "corrupt.rrd"], 2, ["FILE", "not one"]),
    ("bench-threads", ["bench", "--threads", "-1"], 2, ["--threads"]),
    ("bench-repeats", ["bench", "--repeats", "0"], 2, ["--repeats"]),
    ("bench-batch-repeats", ["bench", "--batch-repeats", "0"], 2, ["--batch-repeats"]),
    ("bench-duration", ["bench", "--duration", "0"], 2, ["--duration"]),
    ("bench-rigs", ["bench", "--batch-rigs", "-1"], 2, ["--batch-rigs"]),
    ("tune-evals", ["tune", "--max-evals", "0"], 2, ["--max-evals"]),
    ("tune-road", ["tune", "--road", "gravel"], 2, ["--road"]),
    ("no-command", [], 2, ["command"]),
    ("unknown-command", ["fly"], 2, ["fly"]),
]


def _argv(case_argv, tmp):
    port = _free_port()
    out = []
    for arg in case_argv:
        if arg.startswith("@TOML:"):
            out.append(_toml(tmp, arg[len("@TOML:"):]))
        else:
            out.append(arg.replace("{tmp}", str(tmp)).replace("{port}", str(port)))
    return out


@pytest.mark.parametrize("argv, code, words", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_hostile_input_is_one_line_and_changes_nothing(tmp_path, monkeypatch, capsys, argv, code, words):
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    _setup(tmp_path)
    args = _argv(argv, tmp_path)
    before = tree_snapshot(tmp_path)
    assert main(args) == code
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("qcsim: error: "), err
    assert "Traceback" not in err
    for word in words:
        assert word in lines[0], (word, lines[0])
    assert tree_snapshot(tmp_path) == before  # nothing created, changed or removed


def test_the_table_is_large_enough():
    assert len(CASES) >= 60 and len({c[0] for c in CASES}) == len(CASES)
