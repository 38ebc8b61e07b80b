"""`qcsim reproduce --explain`, shortened: the fit to the paper's passive rows, the ablation, the
verdicts per variant, and the report's "What it would take" section with the fitted rig's tables."""

import json

import pytest

from conftest import run_cli
from qcsim.studies import frequency
from qcsim.studies.reproduce import explain as explain_mod


@pytest.fixture(scope="module")
def explained(tmp_path_factory):
    out = tmp_path_factory.mktemp("explain")
    variants = {k: explain_mod.VARIANTS[k] for k in ("default", "no delay", "pole friction 5 N")}
    full = explain_mod.explain
    with pytest.MonkeyPatch.context() as mp:  # three variants of the ten, one fit iteration: the same code, fewer runs
        mp.setattr(explain_mod, "VARIANTS", variants)
        mp.setattr(explain_mod, "explain", lambda *a, **k: full(*a, **{**k, "fit_iterations": 1}))
        # the engine's stepped sines at two frequencies, 10 s each, fitted over the last 4 s
        for name, value in (("FREQUENCIES_HZ", (4.0, 12.0)), ("ENGINE_DURATION_S", 10.0), ("ENGINE_FIT_S", 4.0)):
            mp.setattr(frequency, name, value)
        proc = run_cli("reproduce", "--explain", "--duration", "2", "--transient", "0.5", "--tune-evals", "1",
                       "--out", "rep", cwd=out)
    assert proc.returncode == 0, proc.stderr
    return out / "rep"


def test_explain_writes_the_fit_the_ablation_and_the_verdicts(explained):
    doc = json.loads((explained / "explain.json").read_text())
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


def test_report_says_what_it_would_take(explained):
    report = (explained / "report.md").read_text()
    section = report[report.index("## What it would take"):]
    for heading in ("### The rig fitted to the paper's passive rows", "### Methods A-D under each variant",
                    "### Each claim, variant by variant", "### Does any plausible rig make the sliding mode (A) beat LQ (B)?",
                    "### Tables 1-2 on the fitted rig"):
        assert heading in section
    assert "valve_time_constant_s" in section and "| pole friction 5 N |" in section
    assert section.count("**Table 1**") == 1 and section.count("**Table 2**") == 1
    summary = json.loads((explained / "summary.json").read_text())
    assert "A_against_B" in summary["explain"]


def test_explain_adds_the_engines_stepped_sines_to_the_transmissibility(explained):
    import csv

    rows = list(csv.DictReader((explained / "frequency_response.csv").open()))
    engine = [r for r in rows if r["source"] == "engine"]
    assert [float(r["frequency_Hz"]) for r in engine] == [4.0, 12.0]
    assert all(float(r[f"{m}_acc_z1_gain"]) > 0 for r in engine for m in "ABCD")
    agreement = json.loads((explained / "summary.json").read_text())["transmissibility_agreement"]
    assert set(agreement) == {"B", "C"}
    assert all(v["gain_rel"] < 0.01 and v["phase_deg"] < 2.0 for outs in agreement.values() for v in outs.values())
    report = (explained / "report.md").read_text()
    assert "engine's stepped sines for every method" in report and "frequency_response.csv" in report
