"""Answers that look right and are not (issue 20): CSV files read loosely, numeric flag lists taken
silently, a diverged stepped sine printed as `nan` with exit 0, a fit that overflows, a truncated
recording served without a word, figures titled with a road they did not run on. Each case asserts
the outcome: the exit code, the one line's words, the files unchanged (tree_snapshot) or marked."""

import csv
import json
import subprocess

import numpy as np
import pytest

import qcsim
from conftest import run_cli, tree_snapshot
from qcsim.errors import QcsimInputError
from qcsim.rig.csv_input import parse_number
from qcsim.rig.roads import CsvRoad
from qcsim.studies import frequency
from qcsim.studies import identify as ident


def _strict_json(path):
    """JSON as the standard has it: NaN and Infinity are errors, not numbers."""
    def refuse(name):
        raise AssertionError(f"{name} in {path}")

    return json.loads(path.read_text(), parse_constant=refuse)


def _one_line(proc, *words):
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("qcsim: error: ") and "Traceback" not in proc.stderr, proc.stderr
    for word in words:
        assert word in lines[0], (word, lines[0])
    return lines[0]


# ---------------------------------------------------------------- the one CSV number reader

@pytest.mark.parametrize("text, value", [("1", 1.0), ("-1.5e-3", -1.5e-3), (" 2. ", 2.0), (".5", 0.5), ("+3E2", 300.0)])
def test_plain_decimal_numbers_are_read(text, value):
    assert parse_number(text) == value


@pytest.mark.parametrize("text", ["1_0", "infinity", "inf", "nan", "-NaN", "0x10", "\u0661", "1e", "1e999", "", " ",
                                  "\u00a01", "1,5", "1.2.3", "e5", "١٠"])
def test_what_float_would_take_is_refused(text):
    assert parse_number(text) is None


def _road(tmp_path, text):
    path = tmp_path / "road.csv"
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize("text, w", [
    ("\ufefft_s,w_m\n0,0\n1,0.001\n2,0\n", [0, 0.001, 0]),       # the BOM does not turn the header into data
    ("\ufeff0,0.001\n1,0.002\n2,0\n", [0.001, 0.002, 0]),        # nor the first row into a header
    ("t_s,w_m\r\n0,0\r\n1,0.001\r\n", [0, 0.001]),
    ('"0","0"\n"1","0.001"\n', [0, 0.001]),
])
def test_csv_road_keeps_every_row(tmp_path, text, w):
    assert list(CsvRoad(str(_road(tmp_path, text)))._w) == w


@pytest.mark.parametrize("text, line, words", [
    ("0,0\n1,1_0e-4\n2,0\n", 2, ["column 2", "'1_0e-4'"]),         # float() reads it as 1e-3
    ("0,0\n\u0661,0\n2,0\n", 2, ["column 1", "'\u0661'"]),          # float() reads it as 1
    ("0,0\n1,infinity\n2,0\n", 2, ["not a finite number"]),
    ("0,0\n1,1e999\n2,0\n", 2, ["beyond the largest finite number"]),
    ("0,0\n1,0x10\n2,0\n", 2, ["'0x10'"]),
    ("0,abc\n1,0\n2,0\n", 1, ["'abc'"]),                             # no longer skipped as a "header"
    ("0,0\n1,0.001\x0b\n2,0\n", 2, ["column 2"]),                    # splitlines() split here
    ("t,t\n0,0\n1,0\n", 1, ["each column once", "t more than once"]),
    ("t_s,\n0,0\n1,0\n", 1, ["none empty"]),
    ("t_s,w_m\n0,0\n1,0,5\n2,0\n", 3, ["two columns per row", "this row has 3"]),
    ("0,0\n1,0\n1,0\n", 3, ["strictly increasing"]),
    ("0,0\n0.5,0.7\n2,0\n", 2, ["within ±0.5 m", "column 2"]),
])
def test_csv_road_refusals_name_the_line_and_column(tmp_path, text, line, words):
    path = _road(tmp_path, text)
    with pytest.raises(QcsimInputError) as e:
        CsvRoad(str(path))
    assert f"{path}:{line}'" in str(e.value) and all(w in str(e.value) for w in words), str(e.value)


def test_a_loose_csv_road_is_one_line_and_changes_nothing(tmp_path):
    _road(tmp_path, "0,0\n1,1_0e-4\n2,0\n")
    before = tree_snapshot(tmp_path)
    proc = run_cli("run", "--road", "csv", "--road-file", "road.csv", "--duration", "1", "--out", "new", cwd=tmp_path)
    assert proc.returncode == 2
    _one_line(proc, "road_file", "road.csv:2", "plain decimal")
    assert tree_snapshot(tmp_path) == before


# ---------------------------------------------------------------- identify --data

COLUMNS = ("time_s", "road_w_m", "u_command_N", "z1_m", "z2_m")


def _data(path, n=30, *, header=COLUMNS, edit=None, prefix=""):
    """A measured run by hand: still rig, small commands (the reader is the point, not the fit)."""
    t = np.arange(n) * 0.01
    rows = [[repr(float(v)) for v in (t[i], 0.0, 5.0 * np.sin(7 * t[i]), 0.0, 0.0)] for i in range(n)]
    if edit:
        edit(rows)
    with open(path, "w", newline="", encoding="utf-8") as f:
        f.write(prefix)
        writer = csv.writer(f)
        writer.writerow(header)
        writer.writerows(rows)
    return path


def _set(row, column, text):
    def edit(rows):
        rows[row][COLUMNS.index(column)] = text
    return edit


def test_identify_data_with_a_bom_keeps_its_header(tmp_path):
    data = ident.read_data(_data(tmp_path / "bom.csv", prefix="\ufeff"))
    assert len(data.time_s) == 30 and set(data.signals) == {"z1_m", "z2_m"}


def test_twenty_rows_are_enough_and_nineteen_are_not(tmp_path):
    assert len(ident.read_data(_data(tmp_path / "twenty.csv", 20)).time_s) == 20
    with pytest.raises(QcsimInputError, match="at least 20 rows .this file has 19."):
        ident.read_data(_data(tmp_path / "nineteen.csv", 19))


def _jitter(rows):
    for i, row in enumerate(rows[1:], start=1):
        row[0] = repr(i * 0.01 + (1e-5 if i % 2 else -1e-5))


def _drift(rows):  # every step within 1e-6 of the first (the old check passed it); the sum walks off i·Δt
    for i, row in enumerate(rows):
        row[0] = repr(0.01 * i + 0.01 * 9e-7 * max(i - 1, 0))


@pytest.mark.parametrize("kwargs, line, words", [
    ({"edit": _set(4, "z1_m", "1_0e-4")}, 6, ["column z1_m", "'1_0e-4'"]),
    ({"edit": _set(4, "z1_m", "nan")}, 6, ["column z1_m", "not a finite number"]),
    ({"edit": _set(4, "u_command_N", "\u0665")}, 6, ["column u_command_N"]),
    ({"edit": _set(3, "z1_m", "1e300")}, 5, ["within ±1 m", "column z1_m", "check the unit"]),
    ({"edit": _set(3, "z2_m", "-2.5")}, 5, ["within ±1 m", "column z2_m"]),
    ({"edit": _set(3, "road_w_m", "0.7")}, 5, ["within ±0.5 m", "column road_w_m"]),
    ({"edit": _set(3, "u_command_N", "3e10")}, 5, ["within ±1e+10 N", "column u_command_N"]),
    ({"header": ("time_s", "road_w_m", "u_command_N", "z1_m", "z1_m")}, 1, ["z1_m more than once"]),
    ({"header": ("time_s", "road_w_m", "u_command_N", "z1_m", "z2_m", "")}, 1, ["none empty"]),
    ({"edit": lambda rows: rows[7].append("0")}, 9, ["5 cells in every row", "this row has 6"]),
    ({"edit": _jitter}, 4, ["time_s uniform"]),   # 1e-5 s on 10 ms: the first row off is named
    ({"edit": _drift}, 5, ["time_s uniform"]),
    ({"edit": _set(0, "time_s", "0.5")}, 2, ["from t = 0"]),
])
def test_identify_data_refusals_name_the_line_and_column(tmp_path, kwargs, line, words):
    path = _data(tmp_path / "run.csv", **kwargs)
    with pytest.raises(QcsimInputError) as e:
        ident.read_data(path)
    assert f"{path}:{line}'" in str(e.value) and all(w in str(e.value) for w in words), str(e.value)


def test_absurd_magnitudes_are_refused_before_any_fit(tmp_path, monkeypatch):
    def no_fit(*args, **kwargs):
        raise AssertionError("the fit ran")

    monkeypatch.setattr(ident, "_fit", no_fit)
    _data(tmp_path / "huge.csv", edit=_set(3, "z1_m", "1e300"))
    before = tree_snapshot(tmp_path)
    proc = run_cli("identify", "--data", "huge.csv", "--fit", "c_Ns_per_m", "--out", "fit", cwd=tmp_path)
    assert proc.returncode == 2
    _one_line(proc, "--data", "huge.csv:5", "within ±1 m")
    assert tree_snapshot(tmp_path) == before
    # the Python door: data built by hand, not read from a file
    data = ident.Measured(np.arange(30) * 0.01, np.zeros(30), np.zeros(30), {"z1_m": np.full(30, np.nan)})
    with pytest.raises(QcsimInputError, match="finite values in column z1_m"):
        ident.identify(data, ["c_Ns_per_m"])


def test_a_numeric_failure_inside_the_fit_is_one_line(tmp_path, monkeypatch):
    def overflow(*args, **kwargs):
        raise FloatingPointError("overflow encountered in square")

    monkeypatch.setattr(ident, "_fit", overflow)
    _data(tmp_path / "run.csv")
    proc = run_cli("identify", "--data", "run.csv", "--fit", "c_Ns_per_m", "--out", "fit", cwd=tmp_path)
    assert proc.returncode == 2
    _one_line(proc, "--data", "least-squares fit", "FloatingPointError")
    assert not (tmp_path / "fit").exists()


def test_a_fit_whose_rig_diverges_on_the_data_is_no_answer(tmp_path):
    """Before: a tiny residual over the few samples before the divergence, c = 100 ± 1.6e12, exit 0."""
    _data(tmp_path / "push.csv", edit=lambda rows: [row.__setitem__(2, "1e9") for row in rows])
    proc = run_cli("identify", "--data", "push.csv", "--fit", "c_Ns_per_m", "--max-iter", "2", "--out", "fit",
                   cwd=tmp_path)
    assert proc.returncode == 2
    _one_line(proc, "--data", "diverges on them at t =")
    assert not (tmp_path / "fit").exists()


def test_a_signal_the_fit_cannot_follow_is_named(tmp_path):
    """z1 and z2 measured constant while the commands move the rig: the fit's numbers mean little,
    and the warning says so (the result is still written: it is the data's answer; a fit that does
    not explain the data exits 1, issue 22)."""
    _data(tmp_path / "stuck.csv")
    proc = run_cli("identify", "--data", "stuck.csv", "--fit", "c_Ns_per_m", "--max-iter", "2", "--out", "fit",
                   cwd=tmp_path)
    assert proc.returncode == 1, proc.stderr
    for name in ("z1_m", "z2_m"):
        assert f"qcsim: warning: the fit does not follow {name} (the measured column is constant)" in proc.stderr
    doc = _strict_json(tmp_path / "fit" / "identify.json")
    assert len(doc["warnings"]) == 2


# ---------------------------------------------------------------- frequency-response

@pytest.mark.parametrize("text, words", [
    ("", ["an empty item"]), (",", ["an empty item"]), ("4,,10", ["an empty item"]), ("4,", ["an empty item"]),
    ("4,4", ["4 Hz twice"]), ("4,4.0", ["4 Hz twice"]), ("inf", ["'inf' is not a plain decimal number"]),
    ("nan", ["'nan'"]), ("1_0", ["'1_0'"]), ("\u0664", ["plain decimal"]), ("0x4", ["'0x4'"]),
    ("-1", ["-1 Hz is not"]), ("0", ["0 Hz is not"]), ("50", ["Nyquist frequency 50 Hz", "50 Hz is not"]),
    ("4;10", ["'4;10'"]),
])
def test_bad_frequency_lists_are_one_line_and_run_nothing(tmp_path, monkeypatch, text, words):
    monkeypatch.setattr(frequency, "frequency_response", lambda *a, **k: pytest.fail("ran"))
    before = tree_snapshot(tmp_path)
    proc = run_cli("frequency-response", "--method", "C", "--frequencies", text, "--out", "fr", cwd=tmp_path)
    assert proc.returncode == 2
    _one_line(proc, "--frequencies", *words)
    assert tree_snapshot(tmp_path) == before


@pytest.mark.parametrize("flags, words", [
    (["--fit-window", "30"], ["--fit-window", "below the stepped sines' 24 s"]),
    (["--sine-duration", "4", "--fit-window", "4"], ["--fit-window", "below the stepped sines' 4 s"]),
    (["--sine-duration", "0"], ["--sine-duration", "> 0"]),
    (["--sine-duration", "1.234", "--fit-window", "1"], ["run.duration_s", "whole number of control periods"]),
    (["--fit-window", "1_0"], ["--fit-window", "plain decimal"]),
])
def test_bad_stepped_sine_lengths_are_one_line_and_run_nothing(tmp_path, monkeypatch, flags, words):
    monkeypatch.setattr(frequency, "frequency_response", lambda *a, **k: pytest.fail("ran"))
    before = tree_snapshot(tmp_path)
    proc = run_cli("frequency-response", "--method", "C", *flags, "--out", "fr", cwd=tmp_path)
    assert proc.returncode == 2
    _one_line(proc, *words)
    assert tree_snapshot(tmp_path) == before


def test_the_nyquist_bound_is_the_configured_rigs(tmp_path, monkeypatch):
    monkeypatch.setattr(frequency, "frequency_response", lambda *a, **k: pytest.fail("ran"))
    (tmp_path / "slow.toml").write_text("[rig]\ncontrol_period_s = 0.02\ndelay_s = 0.04\n")
    proc = run_cli("frequency-response", "--method", "C", "--config", "slow.toml", "--frequencies", "30",
                   "--out", "fr", cwd=tmp_path)
    assert proc.returncode == 2
    _one_line(proc, "Nyquist frequency 25 Hz", "30 Hz is not")


def test_the_python_door_checks_frequencies_too():
    for bad, words in (((), "at least one"), ([4, 4], "4 Hz twice"), ([float("nan")], "nan is not"), (["4"], "text")):
        with pytest.raises(QcsimInputError, match=words):
            frequency.frequency_response(["C"], frequencies_hz=bad)


@pytest.mark.slow
def test_a_stepped_sine_that_diverges_is_named_marked_and_exits_1(tmp_path):
    """0.5 m of road: C survives 1 Hz and diverges at 4 Hz. Before: `nan` printed, exit 0."""
    proc = run_cli("frequency-response", "--method", "C", "--amplitude", "0.5", "--frequencies", "4,1",
                   "--sine-duration", "4", "--fit-window", "2", "--out", "fr", cwd=tmp_path)  # short: the marks matter
    assert proc.returncode == 1, proc.stderr
    line = proc.stderr.strip()
    assert line.startswith("qcsim: method C DIVERGED at 4 Hz (t = ") and "displacement beyond" in line, line
    assert "1 Hz" not in line and "nan" not in proc.stdout + proc.stderr
    rows = list(csv.DictReader((tmp_path / "fr" / "frequency_response.csv").open()))
    engine = {r["frequency_Hz"]: r for r in rows if r["source"] == "engine"}
    assert list(engine) == ["1.0", "4.0"]  # run and written in increasing order
    assert engine["4.0"]["C_acc_z1_gain"] == "diverged" and float(engine["1.0"]["C_acc_z1_gain"]) > 0
    doc = _strict_json(tmp_path / "fr" / "frequency_response.json")
    (entry,) = doc["diverged"]["C"]
    assert entry["frequency_hz"] == 4.0 and 0 < entry["diverged_at_s"] < 4.0 and entry["reason"]
    assert doc["engine"]["C"]["acc_z1"]["gain"][1] is None and doc["engine"]["C"]["acc_z1"]["gain"][0] > 0
    # the agreement is over the frequency both sources have, a number, not NaN
    assert "C: engine against model" in proc.stdout and "nan" not in proc.stdout


def test_an_unstable_model_loop_has_no_steady_state_to_show():
    """B with eq. 10 exactly as printed (design=continuous) does not settle on the sampled, delayed
    loop: a linear solve would still give gains that look right. Before: finite numbers."""
    from qcsim.sim.config import build_config

    unstable = build_config({"run": {"method": "B"}, "controller": {"design": "continuous"}})
    stable = build_config({"run": {"method": "B"}})
    assert frequency.spectral_radius(unstable.rig, unstable) > 1 > frequency.spectral_radius(stable.rig, stable)
    assert np.isnan(frequency.model_response(unstable.rig, unstable, [1.0, 4.0])["acc_z1"]).all()
    assert np.isfinite(frequency.model_response(stable.rig, stable, [1.0, 4.0])["acc_z1"]).all()


# ---------------------------------------------------------------- view

@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    """A good recording, and copies cut short, without their footer, and corrupted in the middle."""
    tmp = tmp_path_factory.mktemp("rrd")
    proc = run_cli("run", "--duration", "0.5", "--transient", "0.1", "--out", "run", "--rrd", "good.rrd", cwd=tmp)
    assert proc.returncode == 0, proc.stderr
    data = (tmp / "good.rrd").read_bytes()
    middle = len(data) // 2
    (tmp / "half.rrd").write_bytes(data[:middle])
    (tmp / "no_footer.rrd").write_bytes(data[:-10])
    (tmp / "corrupt.rrd").write_bytes(data[:middle] + bytes(b ^ 0xFF for b in data[middle:middle + 64])
                                      + data[middle + 64:])
    (tmp / "magic_only.rrd").write_bytes(data[:4])
    return tmp


@pytest.mark.parametrize("name, words", [
    ("half.rrd", ["Rerun's reader refuses this one", "exceeds file size"]),
    ("no_footer.rrd", ["without its footer"]),
    ("corrupt.rrd", ["Rerun's reader refuses this one"]),
    ("magic_only.rrd", ["too small"]),
])
@pytest.mark.slow
def test_a_broken_recording_is_one_line_before_any_viewer(recordings, monkeypatch, name, words):
    from qcsim.outputs import web_viewer

    monkeypatch.setattr(web_viewer.WebViewer, "start", lambda self: pytest.fail("a viewer was started"))
    before = tree_snapshot(recordings)
    for argv in (["view", name], ["view", "--web", name]):
        proc = run_cli(*argv, cwd=recordings)
        assert proc.returncode == 2
        _one_line(proc, f"FILE='{name}'", *words)
    assert tree_snapshot(recordings) == before


def test_a_good_recording_is_checked_and_passed_as_an_absolute_path(recordings, monkeypatch, tmp_path):
    from qcsim.outputs import recording, web_viewer

    weird = tmp_path / "--version"
    weird.write_bytes((recordings / "good.rrd").read_bytes())
    assert recording.check_recording_file(weird) == weird.resolve()
    real_run, launched = subprocess.run, []

    def fake_viewer(argv, **kwargs):
        if argv[1:3] == ["-m", "rerun"]:
            launched.append(argv)
            return subprocess.CompletedProcess(argv, 0)
        return real_run(argv, **kwargs)  # the check's own child

    monkeypatch.setattr(recording, "has_display", lambda: True)
    monkeypatch.setattr(subprocess, "run", fake_viewer)
    assert run_cli("view", "--", "--version", cwd=tmp_path).returncode == 0
    assert launched[0][-1] == str(weird.resolve())  # a file, never the option --version

    class Started(Exception):
        pass

    def capture(command, **kwargs):
        launched.append(command)
        raise Started

    monkeypatch.setattr(subprocess, "Popen", capture)
    with pytest.raises(Started):
        web_viewer.WebViewer(__import__("pathlib").Path("--version")).start()
    assert launched[-1][-1].startswith("/") and launched[-1][-1].endswith("/--version")


# ---------------------------------------------------------------- figures

@pytest.mark.slow
def test_figures_take_the_public_results_and_name_their_road():
    """Before: `qcsim.figures.time_response` needed `.run`, and titled a random road "(sine road)"."""
    runs = qcsim.run_batch([{"run": {"duration_s": 0.5, "transient_s": 0.1, "method": m},
                             "road": {"kind": "random", "rms_m": 1e-3, "seed": 2}} for m in "AC"])
    public = {r.config.label: r for r in runs}
    internal = {r.config.label: r.run for r in runs}
    road = "random road, RMS 1 mm up to 5 Hz, seed 2"
    for results in (public, internal):
        assert qcsim.figures.time_response(results).axes[0].get_title().endswith(f"({road})")
        assert qcsim.figures.spectral_density(results).axes[0].get_title().endswith(f"({road})")
    assert road in qcsim.figures.road_estimate(public["A"]).axes[0].get_title()
    with pytest.raises(QcsimInputError, match="road='sine'.*random"):
        qcsim.figures.time_response(public, road="sine")
    with pytest.raises(QcsimInputError, match="w_hat_m"):
        qcsim.figures.road_estimate(public["C"])


def test_figures_mark_a_diverged_run_and_several_roads():
    runs = qcsim.run_batch([{"run": {"duration_s": 1.0, "transient_s": 0.1, "method": "B"},
                             "controller": {"design": "continuous"}},
                            {"run": {"duration_s": 1.0, "transient_s": 0.1, "method": "C"},
                             "road": {"kind": "bump", "start_s": 0.2}}])
    assert runs[0].diverged
    fig = qcsim.figures.spectral_density({r.config.label: r for r in runs})
    legend = [t.get_text() for t in fig.axes[0].get_legend().texts]
    assert fig.axes[0].get_title().endswith("(several roads)")
    assert legend[0].startswith("B: LQ (sine road") and "diverged at" in legend[0] and "no spectrum" in legend[0]
    assert legend[1] == "C: passive (bump road, 5 mm high, 0.1 s long at 0.2 s)"
