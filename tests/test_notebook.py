"""Notebook manners: a result's repr is one short line (its method, duration, key metrics, whether
it diverged) and its `_repr_html_` a small table; `Result.to_pandas()` is the trajectory as a
DataFrame (pandas an optional extra); a run's warnings reach API users through `warnings.warn`
(QcsimWarning) as well as in its metrics; `-q`/`-v` choose what the command line writes
(qcsim.outputs.terminal, through `logging`)."""

from __future__ import annotations

import html.parser
import sys
import warnings

import numpy as np
import pytest

import qcsim
from qcsim.cli import main
from qcsim.errors import QcsimInputError, QcsimWarning
from qcsim.outputs import terminal
from qcsim.sim.metrics import value_text

RUN = {"duration_s": 0.5, "transient_s": 0.1}
ALIASED = {"kind": "random", "rms_m": 1e-3, "bandwidth_hz": 60.0}  # above the controller's 50 Hz Nyquist


class Fails:
    """A controller that raises at t = 0.2 s, with markup in its message (escaped in the table)."""

    signal_names, uses_acceleration = (), False

    def __init__(self, plant):
        self.t = 0.0

    def reset(self):
        self.t = 0.0

    def __call__(self, m):
        if m.t_s >= 0.2:
            raise RuntimeError("<b>broken</b> & gone")
        return 0.0

    def signals(self):
        return ()


@pytest.fixture(scope="module")
def result():
    return qcsim.run({"run": {**RUN, "method": "B"}})


class _Table(html.parser.HTMLParser):
    def __init__(self):
        super().__init__()
        self.cells, self.tags = [], []

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)

    def handle_data(self, data):
        self.cells.append(data)


def test_the_repr_is_one_short_line_of_the_runs_essentials(result):
    text = repr(result)
    assert "\n" not in text and len(text) <= 320, text
    m = result.metrics
    for words in ("method B", "duration 0.5 s", f"RMS acc_z1 {value_text(m['rms']['acc_z1'])} m/s²",
                  f"J (eq. 8) {value_text(m['J'])}", "diverged no"):
        assert words in text, (words, text)
    assert "array" not in text and len(repr(result.run)) <= 320  # the batch's RunResult too: no arrays


def test_the_html_is_a_small_table_with_the_same_values(result):
    table = _Table()
    table.feed(result._repr_html_())
    assert table.tags.count("table") == 1 and table.tags.count("tr") <= 12
    assert "B" in table.cells and f"{value_text(result.metrics['rms']['u'])} N" in table.cells


def test_a_diverged_run_says_when_and_why_escaped_in_html():
    failed = qcsim.run({"run": RUN}, controller=Fails)
    assert failed.diverged
    assert f"diverged yes, at t = {failed.metrics['diverged_at_s']:.3f} s" in repr(failed)
    page = failed._repr_html_()
    assert "<b>" not in page and "&lt;b&gt;broken&lt;/b&gt; &amp; gone" in page
    table = _Table()
    table.feed(page)
    assert any("<b>broken</b> & gone" in cell for cell in table.cells)  # read back as written


def test_to_pandas_is_the_trajectory_with_its_si_column_names(result):
    pandas = pytest.importorskip("pandas")
    frame = result.to_pandas()
    assert isinstance(frame, pandas.DataFrame)
    assert list(frame.columns) == list(result.trajectory) and "acc_z1_m_per_s2" in frame.columns
    for name, values in result.trajectory.items():
        assert np.array_equal(frame[name].to_numpy(), values), name
    assert len(frame) == round(RUN["duration_s"] / result.config.rig.control_period_s) + 1


def test_to_pandas_without_pandas_or_a_trajectory_is_one_line(result, monkeypatch):
    unrecorded = qcsim.run_batch([{"run": RUN}], record=False)[0]
    with pytest.raises(QcsimInputError, match="record=False"):
        unrecorded.to_pandas()
    monkeypatch.setitem(sys.modules, "pandas", None)  # as if it were not installed
    with pytest.raises(ImportError) as error:
        result.to_pandas()
    assert "\n" not in str(error.value) and "qcsim-rig[pandas]" in str(error.value)


def test_api_warnings_are_warned_and_kept_in_the_metrics():
    with pytest.warns(QcsimWarning, match="Nyquist frequency 50 Hz") as caught:
        warned = qcsim.run({"run": RUN, "road": ALIASED})
    assert [str(w.message) for w in caught] == [f"method C: {w}" for w in warned.metrics["warnings"]]
    assert caught[0].filename == __file__  # it points at the caller's line
    with pytest.warns(QcsimWarning):
        qcsim.run_batch([{"run": RUN, "road": ALIASED}, {"run": RUN}], record=False)
    with warnings.catch_warnings():
        warnings.simplefilter("error", QcsimWarning)
        quiet = qcsim.run({"run": RUN})  # nothing to tell: no warning
    assert quiet.metrics["warnings"] == [] and issubclass(QcsimWarning, UserWarning)


@pytest.mark.parametrize("where", ["before", "after"])
def test_quiet_hides_the_report_lines_and_keeps_warnings(tmp_path, capsys, where):
    flags = ["run", "--duration", "0.5", "--road", "random", "--bandwidth", "60", "--out", str(tmp_path / "q")]
    argv = ["-q", *flags] if where == "before" else [*flags, "--quiet"]
    assert main(argv) == 0
    out, err = capsys.readouterr()
    assert out == "" and (tmp_path / "q" / "metrics.json").is_file()
    assert err.startswith("qcsim: warning: method C: the road reaches 60 Hz") and err.count("\n") == 1


def test_the_normal_run_reports_and_verbose_adds_debug_lines(tmp_path, capsys):
    assert main(["run", "--duration", "0.5", "--out", str(tmp_path / "n")]) == 0
    out, err = capsys.readouterr()
    assert out.startswith("method C on 3dof") and f"wrote {tmp_path / 'n'}" in out and err == ""
    config = tmp_path / "run.toml"
    config.write_text('[run]\nmethod = "B"\n')
    assert main(["-v", "run", "--duration", "0.5", "--config", str(config), "--out", str(tmp_path / "v")]) == 0
    out, err = capsys.readouterr()
    assert out.startswith("method B on 3dof")
    lines = err.splitlines()
    assert f"qcsim: debug: settings file: {config.resolve()}" in lines
    assert any(line.startswith("qcsim: debug: method B: 0.5 s simulated in ") for line in lines)
    assert any(line.startswith("qcsim: debug: run finished with exit code 0 in ") for line in lines)


def test_quiet_and_verbose_at_once_is_a_usage_error(tmp_path, capsys):
    assert main(["-q", "run", "-v", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "-q/--quiet and -v/--verbose" in err and not (tmp_path / "x").exists()


def test_progress_bars_follow_quiet(monkeypatch):
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True, raising=False)
    previous = terminal.set_verbosity(0)
    try:
        assert terminal.show_progress()
        terminal.set_verbosity(-1)
        assert not terminal.show_progress() and terminal.quiet()
        terminal.set_verbosity(1)
        assert terminal.show_progress()
    finally:
        terminal.set_verbosity(previous)
    monkeypatch.setattr(sys.stderr, "isatty", lambda: False, raising=False)
    assert not terminal.show_progress()  # not on a terminal: no bar, as before


def test_a_command_leaves_the_verbosity_as_it_found_it(tmp_path, capsys):
    before = terminal.set_verbosity(None)
    terminal.set_verbosity(before)
    assert main(["-q", "run", "--duration", "0.5", "--out", str(tmp_path / "a")]) == 0
    assert terminal.set_verbosity(before) == before
    capsys.readouterr()
