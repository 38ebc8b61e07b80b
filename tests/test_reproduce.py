"""`qcsim reproduce --explain` shortened (a few seconds of simulated time) end to end: every file,
the tables, the recording, the report; the fit to the paper's passive rows, the ablation, the
verdicts per variant and "What it would take". Also the calibration rule and `qcsim tune` on a
tiny budget. (A reproduction without --explain writes none of the explain files: tests/test_scripts.py.)"""

import csv
import json

import pytest

from qcsim.studies import paper
from qcsim.studies.reproduce import explain as explain_mod
from qcsim.studies.calibrate import calibrate_amplitude
from qcsim.sim.config import build_config
from qcsim.sim.batch import run
from qcsim.studies.tune import tune_sliding

EXPECTED_FILES = {"table1_sine.md", "table1_sine.csv", "table1_sine.json", "table2_random.md", "table2_random.csv",
                  "table2_random.json", "fig2_sine_acceleration.png", "fig3_sine_spectral_density.png",
                  "fig4_sine_road_estimate.png", "fig5_random_acceleration.png", "fig6_random_spectral_density.png",
                  "fig7_random_road_estimate.png", "reproduce.rrd", "report.md", "fig8_transmissibility.png",
                  "fig8_transmissibility.svg",
                  *[f"fig{n}.svg" for n in ("2_sine_acceleration", "3_sine_spectral_density", "4_sine_road_estimate",
                                            "5_random_acceleration", "6_random_spectral_density",
                                            "7_random_road_estimate")],
                  "summary.json", "settings", "qcsim-manifest.json", ".qcsim.lock"}


EXPLAIN_FILES = {"explain.json", "frequency_response.csv", "frequency_response.json"}


@pytest.fixture(scope="module")
def reproduction(tmp_path_factory):
    """`qcsim reproduce --explain --duration 2 --transient 0.5 --tune-evals 1`, through the function
    the command calls, with three variants of the ten, one fit iteration and the engine's stepped
    sines at two frequencies, 10 s each, fitted over the last 4 s: the same code, fewer runs."""
    from qcsim.studies.reproduce import reproduce

    out = tmp_path_factory.mktemp("rep") / "reproduce"
    summary = reproduce(out, duration_s=2.0, transient_s=0.5, tune_evals=1, explain=True, fit_iterations=1,
                        variants=("default", "no delay", "pole friction 5 N"), frequencies_hz=(4.0, 12.0),
                        engine_duration_s=10.0, engine_fit_s=4.0,
                        command_line=["reproduce", "--explain", "--out", str(out), "--duration", "2",
                                      "--transient", "0.5", "--tune-evals", "1"])
    assert summary["verdicts"], summary
    return out


@pytest.mark.slow
def test_every_file_is_written(reproduction):
    assert {p.name for p in reproduction.iterdir()} == EXPECTED_FILES | EXPLAIN_FILES
    # Provenance: each run's settings, which `qcsim run --config` accepts.
    from qcsim.sim.config import build_config, load_toml

    settings = sorted(p.name for p in (reproduction / "settings").iterdir())
    assert settings == sorted(f"{road}_{m}.toml" for road in ("sine", "random") for m in "ABCD")
    config = build_config(load_toml(reproduction / "settings" / "random_B.toml"))
    assert config.method == "B" and config.road["kind"] == "random" and config.duration_s == 2.0
    for name in EXPECTED_FILES:
        if name.endswith(".png"):
            data = (reproduction / name).read_bytes()
            assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000, name


@pytest.mark.slow
@pytest.mark.parametrize("stem", ["table1_sine", "table2_random"])
def test_markdown_csv_and_json_tables_hold_the_same_numbers(reproduction, stem):
    doc = json.loads((reproduction / f"{stem}.json").read_text())
    rows = {(r["row"], r["method"]): r for r in doc["rows"]}
    from qcsim.studies.reproduce.tables import COMFORT_ROWS

    assert len(rows) == (len(paper.ROWS) + len(COMFORT_ROWS)) * 4
    assert all(rows["a_w", m]["sim"] > 0 and rows["a_w", m]["paper"] is None for m in "ABCD")  # ISO 2631-1 rows
    with (reproduction / f"{stem}.csv").open() as f:
        for line in csv.DictReader(f):
            entry = rows[line["row"], line["method"]]
            for key in ("paper", "sim", "ratio"):
                assert (line[key] == "" and entry[key] is None) or float(line[key]) == entry[key]
    markdown = (reproduction / f"{stem}.md").read_text()
    for entry in rows.values():
        if entry["sim"] is not None:
            assert f"{entry['sim']:.3g}" in markdown
        if entry["paper"] is not None:
            assert f"{entry['paper']:.3g}" in markdown
    for method, values in (paper.TABLE_1_SINE if stem == "table1_sine" else paper.TABLE_2_RANDOM).items():
        for row, value in values.items():
            assert rows[row, method]["paper"] == value and rows[row, method]["paper_label"] in ("Paper", "—")


@pytest.mark.slow
def test_one_recording_holds_every_run(reproduction):
    from rerun.chunk import RrdReader

    reader = RrdReader(reproduction / "reproduce.rrd")
    paths = {chunk.entity_path for chunk in reader.stream()}
    for road in ("sine", "random"):
        assert f"/{road}/rig/guide_poles" in paths
        for method in "ABCD":
            assert {f"/{road}/{method}/series/acc_z1", f"/{road}/{method}/rig/car_body"} <= paths
    assert len(reader.blueprints()) == 1


@pytest.mark.slow
def test_report_names_every_assumption_and_verdict(reproduction):
    report = (reproduction / "report.md").read_text()
    for phrase in ("Road amplitudes", "LQ weight r for the design", "LQ design variant", "Table damping",
                   "Method D's law", "Table 1's passive suspension entry", "Observer T", "run as printed", "Verdicts",
                   "A's u below B's on the random road", "phase shift", "Tuned in simulation"):
        assert phrase in report, phrase
    for figure in EXPECTED_FILES:
        if figure.endswith(".png"):
            assert f"]({figure})" in report
    summary = json.loads((reproduction / "summary.json").read_text())
    assert set(summary["printed_settings"]) == {f"{r}/{m}/{d}" for r in ("sine", "random") for m in "AB"
                                                for d in ("continuous", "undamped_table")}


@pytest.mark.slow
def test_calibrations_in_lockstep_equal_one_at_a_time_and_hit_their_targets():
    """calibrate_amplitudes batches both roads' Brent steps together: the same amplitudes, bit for bit,
    as calibrating one road at a time; and an independent run at that amplitude hits the target."""
    from qcsim.studies.calibrate import calibrate_amplitudes

    jobs = [(build_config({"run": {"method": "C", "duration_s": 2.0, "transient_s": 1.0}, "road": {"kind": kind}}),
             target)
            for kind, target in (("sine", 1.74), ("random", 1.32))]
    together = calibrate_amplitudes(jobs, nthread=2)
    for (config, target), cal in zip(jobs, together, strict=True):
        assert cal == calibrate_amplitude(config, target)
        field = "amplitude_m" if config.road["kind"] == "sine" else "rms_m"
        check = run(build_config({"run": {"method": "C", "duration_s": 2.0, "transient_s": 1.0},
                                  "road": {"kind": config.road["kind"], field: cal.amplitude_m}}))
        assert check.metrics["rms"]["acc_z1"] == pytest.approx(target, rel=5e-3)


def test_tune_on_a_tiny_budget_improves_J():
    config = build_config({"run": {"method": "A", "duration_s": 6.0, "transient_s": 2.0},
                           "road": {"kind": "sine", "amplitude_m": 2.16e-3}})
    result = tune_sliding(config, max_evals=6)
    assert result.evaluations <= 6
    assert result.best_score < result.start_score
    assert result.start == (1.01, 0.01)


def test_verdicts_survive_a_diverged_run():
    """A diverged run makes every claim it takes part in 'not reproduced', and nothing crashes."""
    import dataclasses

    from qcsim.studies.reproduce import verdicts

    base = run(build_config({"run": {"method": "C", "duration_s": 2.0, "transient_s": 1.0}}))
    diverged = dataclasses.replace(base, metrics={**base.metrics, "diverged": True, "J": None,
                                                  "rms": {k: None for k in base.metrics["rms"]}})
    results = {road: {"A": diverged, "B": base, "C": base, "D": base} for road in ("sine", "random")}
    claims = verdicts(results, None)
    assert claims and not any(c["reproduced"] for c in claims)
    assert all("diverged" in c["numbers"] for c in claims)


def test_verdict_rules_on_known_values():
    """A < B < C is strict; 'A and B both below C' holds when B beats A; 'much better' than D
    needs A at least 20 % lower (1.0 against 1.1 is not)."""
    import dataclasses

    from qcsim.studies.reproduce import verdicts

    base = run(build_config({"run": {"method": "C", "duration_s": 2.0, "transient_s": 1.0}}))
    def with_value(v):
        return dataclasses.replace(base, metrics={**base.metrics, "J": v,
                                                  "rms": {k: v for k in base.metrics["rms"]}})
    results = {"sine": {"A": with_value(1.0), "B": with_value(0.5), "C": with_value(2.0), "D": with_value(3.0)},
               "random": {"A": with_value(1.0), "B": with_value(2.5), "C": with_value(2.0), "D": with_value(1.1)}}
    claims = {c["claim"]: c["reproduced"] for c in verdicts(results, None)}
    assert not claims["A < B < C for acc_z1 on the sine road"]
    assert claims["A and B both below C for acc_z1 on the sine road"]
    assert not claims["A and B both below C for acc_z1 on the random road"]
    assert claims["A much better than the conventional sliding mode D (sine road, z̈1)"]
    assert not claims["A much better than the conventional sliding mode D (random road, z̈1)"]
    assert claims["A's u below B's on the random road"]


@pytest.mark.slow
def test_explain_writes_the_fit_the_ablation_and_the_verdicts(reproduction):
    doc = json.loads((reproduction / "explain.json").read_text())
    fit = doc["fit"]
    assert fit["names"] == list(explain_mod.FIT_NAMES)
    assert set(fit["rows"]) == {"sine", "random"} and all(len(r) == 5 for r in fit["rows"].values())
    assert "not identifiable" in fit["valve_time_constant_s"]
    assert list(doc["variants"]) == ["default", "no delay", "pole friction 5 N", "fitted rig"]
    friction = doc["variants"]["pole friction 5 N"]
    assert friction["amplitudes_m"] != doc["variants"]["default"]["amplitudes_m"]  # recalibrated
    assert doc["variants"]["no delay"]["amplitudes_m"] == doc["variants"]["default"]["amplitudes_m"]
    claims = doc["what_it_would_take"]
    assert len(claims) == 18 and all(set(c["holds_under"]) | set(c["fails_under"]) == set(doc["variants"])
                                     for c in claims)
    assert doc["frequency_ratios"]["paper"]["acc_over_vel_rad_per_s"] == pytest.approx(1.74 / 7.87e-2)


@pytest.mark.slow
def test_report_says_what_it_would_take(reproduction):
    report = (reproduction / "report.md").read_text()
    section = report[report.index("## What it would take"):]
    for heading in ("### The rig fitted to the paper's passive rows", "### Methods A-D under each variant",
                    "### Each claim, variant by variant",
                    "### Does any plausible rig make the sliding mode (A) beat LQ (B)?",
                    "### Tables 1-2 on the fitted rig"):
        assert heading in section
    assert "valve_time_constant_s" in section and "| pole friction 5 N |" in section
    assert section.count("**Table 1**") == 1 and section.count("**Table 2**") == 1
    summary = json.loads((reproduction / "summary.json").read_text())
    assert "A_against_B" in summary["explain"]


@pytest.mark.slow
def test_explain_adds_the_engines_stepped_sines_to_the_transmissibility(reproduction):
    rows = list(csv.DictReader((reproduction / "frequency_response.csv").open()))
    engine = [r for r in rows if r["source"] == "engine"]
    assert [float(r["frequency_Hz"]) for r in engine] == [4.0, 12.0]
    assert all(float(r[f"{m}_acc_z1_gain"]) > 0 for r in engine for m in "ABCD")
    agreement = json.loads((reproduction / "summary.json").read_text())["transmissibility_agreement"]
    assert set(agreement) == {"B", "C"}
    assert all(v["gain_rel"] < 0.01 and v["phase_deg"] < 2.0 for outs in agreement.values() for v in outs.values())
    report = (reproduction / "report.md").read_text()
    assert "engine's stepped sines for every method" in report and "frequency_response.csv" in report


def test_a_figure_rendered_as_bytes_is_the_file_save_writes(tmp_path):
    """The reproduction's side process hands its transmissibility figure back as bytes
    (figures.rendered), written with the other files: the PNG the same bytes `save` writes, and
    its SVG beside it."""
    from qcsim.outputs import figures

    fig = figures.new_figure(figsize=(3, 2))
    fig.subplots().semilogy([1, 2, 3], [1e-3, 1e-1, 2.0], label="x")
    figures.save(fig, tmp_path / "f.png")
    files = figures.rendered(fig, "f.png")
    assert set(files) == {"f.png", "f.svg"} and files["f.png"] == (tmp_path / "f.png").read_bytes()
    assert files["f.svg"].startswith(b"<?xml") and (tmp_path / "f.svg").read_bytes().startswith(b"<?xml")
