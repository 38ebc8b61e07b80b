"""The scripted experiments in scripts/ run headless in their --quick mode and write what they say."""

import csv
import pathlib
import runpy

import pytest

SCRIPTS = pathlib.Path(__file__).resolve().parents[1] / "scripts"


def _main(name):
    return runpy.run_path(str(SCRIPTS / name), run_name="qcsim_script")["main"]


@pytest.mark.slow
def test_skyhook_beside_the_paper_methods(tmp_path, capsys):
    assert _main("skyhook_vs_paper.py")(["--out", str(tmp_path), "--quick"]) == 0
    table = (tmp_path / "reproduction" / "table1_sine.md").read_text()
    assert "Skyhook Sim" in table and "A Sim" in table
    # without --explain: none of its files (tests/test_reproduce.py runs it with them)
    from test_reproduce import EXPLAIN_FILES

    assert not EXPLAIN_FILES & {p.name for p in (tmp_path / "reproduction").iterdir()}
    for name in ("fig2_sine_acceleration.png", "fig8_transmissibility.png", "fig8_transmissibility.svg"):
        assert (tmp_path / "reproduction" / name).stat().st_size > 0  # Fig. 8 drawn in the side process
    import json

    summary = json.loads((tmp_path / "reproduction" / "summary.json").read_text())
    assert summary["user_controllers"] == {"Skyhook": {road: {"diverged": False, "diverged_at_s": None,
                                                              "diverged_reason": None} for road in ("sine", "random")}}
    rows = list(csv.DictReader((tmp_path / "gain_scan.csv").open()))
    assert len(rows) == 6 and {r["road"] for r in rows} == {"sine", "random"}
    assert "best skyhook c_sky" in capsys.readouterr().out


def test_observer_T_grid(tmp_path):
    pytest.importorskip("matplotlib")
    assert _main("observer_T_study.py")(["--out", str(tmp_path), "--quick"]) == 0
    rows = list(csv.DictReader((tmp_path / "observer_T.csv").open()))
    assert len(rows) == 12 and all(r["diverged"] == "False" for r in rows)
    assert all(float(r["estimation_error_rms_m"]) > 0 for r in rows)
    assert (tmp_path / "observer_T.png").is_file()


def test_policy_search_improves_on_passive(tmp_path, capsys):
    pytest.importorskip("gymnasium")
    assert _main("policy_search.py")(["--out", str(tmp_path), "--quick"]) == 0
    history = list(csv.DictReader((tmp_path / "policy_search.csv").open()))
    passive, best = float(history[0]["J_of_theta"]), min(float(h["J_of_theta"]) for h in history)
    assert best < passive  # θ = 0 is the passive rig: the search found better
    assert "x B's" in capsys.readouterr().out
