"""`qcsim benchmark`: its numbers are `qcsim run --config`'s bit for bit, the ranking rule on
synthetic scores, the scenario files (built-in and hostile), the shipped controllers found at run
time, and the one-line refusals of every other command."""

import importlib
import importlib.metadata
import json
import os
import pathlib
import sys
import types

import pytest

from qcsim import cli
from qcsim.studies.benchmark import ranking, scenarios
from qcsim.studies.benchmark import run as bench_run

ROOT = pathlib.Path(__file__).resolve().parents[1]
SKYHOOK = f"{ROOT / 'scripts' / 'skyhook.py'}:Skyhook"
TINY = """
[scenario.tiny_bump]
group = "tiny"
run = { duration_s = 0.6 }
road = { kind = "bump", height_m = -0.004, duration_s = 0.1, start_s = 0.1 }

[scenario.tiny_sine]
group = "tiny"
seeds = [3]
run = { duration_s = 0.6, transient_s = 0.2 }
road = { kind = "random", rms_m = 0.001 }
"""


def _cli(capsys, *argv):
    code = cli.main(list(argv))
    return code, capsys.readouterr()


@pytest.fixture
def tiny(tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text(TINY)
    return path


@pytest.fixture(scope="module")
def benchmarked(tmp_path_factory):
    """A tiny benchmark: B, C and the user's skyhook on two short scenarios, in this process."""
    folder = tmp_path_factory.mktemp("bench")
    (folder / "tiny.toml").write_text(TINY)
    out = folder / "out"
    code = cli.main(["benchmark", "--method", "B,C", "--controller", SKYHOOK, "--no-shipped", "--scenarios",
                     str(folder / "tiny.toml"), "--scenario", "tiny", "--workers", "1", "--out", str(out)])
    assert code == 0
    return out


@pytest.mark.slow  # a benchmark of its own: a few seconds
def test_the_benchmark_writes_what_the_issue_lists(benchmarked):
    names = {p.name for p in benchmarked.iterdir()}
    assert {"leaderboard.csv", "leaderboard.json", "leaderboard.md", "pareto_comfort_road_holding.png",
            "pareto_comfort_travel.png", "benchmark_tiny.rrd", "settings", "qcsim-manifest.json"} <= names
    assert sorted(p.name for p in (benchmarked / "settings" / "tiny_sine_s3").iterdir()) == [
        "B.toml", "C.toml", "Skyhook.toml"]
    header, *rows = (benchmarked / "leaderboard.csv").read_text().splitlines()
    assert header == "controller,scenario,metric,value"
    assert len(rows) == 3 * 2 * (len(ranking.SCORES) + 2)
    doc = json.loads((benchmarked / "leaderboard.json").read_text())
    assert [c["name"] for c in doc["controllers"]] == ["B", "C", "Skyhook"]
    assert [p["controller"] for p in doc["ranking"]["overall"]][0] in ("B", "C", "Skyhook")
    md = (benchmarked / "leaderboard.md").read_text()
    assert "## Ranking rule" in md and "## Group tiny" in md and "## Divergences" in md


@pytest.mark.slow  # a benchmark of its own: a few seconds
def test_every_number_is_qcsim_run_configs_bit_for_bit(benchmarked, tmp_path, capsys):
    """Each settings file, run alone by `qcsim run --config`, gives the leaderboard's numbers exactly
    (the JSON's floats and the CSV's repr both)."""
    from qcsim.sim.metrics import METRICS

    by_name = {m.name: m for m in METRICS}
    doc = json.loads((benchmarked / "leaderboard.json").read_text())
    csv_values = {tuple(line.split(",")[:3]): line.split(",")[3]
                  for line in (benchmarked / "leaderboard.csv").read_text().splitlines()[1:]}
    for scenario, controller in (("tiny_sine_s3", "Skyhook"), ("tiny_bump", "B"), ("tiny_bump", "C")):
        out = tmp_path / f"{scenario}_{controller}"
        code, _ = _cli(capsys, "run", "--config", str(benchmarked / "settings" / scenario / f"{controller}.toml"),
                       "--out", str(out))
        assert code == 0
        metrics = json.loads((out / "metrics.json").read_text())
        row = next(r for r in doc["runs"] if r["scenario"] == scenario and r["controller"] == controller)
        for name in ranking.SCORES:
            assert row["scores"][name] == by_name[name].value(metrics), name
            assert float(csv_values[controller, scenario, name]) == by_name[name].value(metrics), name


def test_competition_ranks_tie_to_four_digits_and_put_diverged_runs_last():
    assert ranking.competition_ranks({"a": 2.0, "b": 1.0, "c": 1.00001, "d": None, "e": 3.0, "f": None}) == {
        "b": 1, "c": 1, "a": 3, "e": 4, "d": 5, "f": 5}


def _row(controller, scenario, a_w, dtlr, susp, diverged=False):
    scores = {name: None for name in ranking.SCORES}
    if not diverged:
        scores.update(iso2631_a_w_m_per_s2=a_w, dynamic_tyre_load_ratio=dtlr, susp_rms_m=susp)
    return {"controller": controller, "scenario": scenario, "scores": scores, "diverged": diverged,
            "diverged_at_s": 1.0 if diverged else None}


def test_the_ranking_rule_on_synthetic_scores():
    """Group g (s1, s2) and group h (s3). s1: X best everywhere, Y and Z tie on comfort. s2: Z
    diverged (last on all three, rank 3). s3: X and Y tie everywhere, Z best."""
    rows = [_row("X", "s1", 1.0, 0.1, 1e-3), _row("Y", "s1", 2.0, 0.2, 3e-3), _row("Z", "s1", 2.0, 0.3, 2e-3),
            _row("X", "s2", 2.0, 0.1, 2e-3), _row("Y", "s2", 1.0, 0.2, 1e-3), _row("Z", "s2", 0, 0, 0, diverged=True),
            _row("X", "s3", 2.0, 0.2, 2e-3), _row("Y", "s3", 2.0, 0.2, 2e-3), _row("Z", "s3", 1.0, 0.1, 1e-3)]
    out = ranking.ranking(rows, ["X", "Y", "Z"], {"s1": "g", "s2": "g", "s3": "h"})
    # s1 ranks: X (1,1,1), Y (2,2,3), Z (2,3,2); s2: X (2,1,2), Y (1,2,1), Z (3,3,3)
    g = {p["controller"]: p for p in out["groups"]["g"]["places"]}
    assert g["X"]["score"] == pytest.approx((1 + 5 / 3) / 2) and g["X"]["place"] == 1
    assert g["Y"]["score"] == pytest.approx((7 / 3 + 4 / 3) / 2)
    assert g["Z"]["score"] == pytest.approx((7 / 3 + 3) / 2) and g["Z"]["diverged_in"] == ["s2"]
    h = {p["controller"]: p for p in out["groups"]["h"]["places"]}
    assert h["Z"]["place"] == 1 and h["X"]["place"] == h["Y"]["place"] == 2  # a tie shares its place
    overall = {p["controller"]: p["score"] for p in out["overall"]}
    assert overall["X"] == pytest.approx(((1 + 5 / 3) / 2 + 2) / 2)
    assert overall["Z"] == pytest.approx(((7 / 3 + 3) / 2 + 1) / 2)
    assert out["rule"] == ranking.RANKING_RULE


def test_the_pareto_front_and_points():
    points = {"a": (1.0, 3.0), "b": (2.0, 2.0), "c": (3.0, 1.0), "d": (3.0, 3.0), "e": (2.0, 2.0)}
    assert ranking.pareto_front(points) == ["a", "b", "e", "c"]  # d is beaten by b; b and e are equal
    rows = [_row("X", "s1", 1.0, 0.1, 1.0), _row("X", "s2", 4.0, 0.4, 1.0), _row("Y", "s1", 1.0, 0.1, 1.0),
            _row("Y", "s2", 0, 0, 0, diverged=True)]
    got = ranking.pareto_points(rows, ["X", "Y"], ["s1", "s2"], "iso2631_a_w_m_per_s2", "dynamic_tyre_load_ratio")
    assert list(got) == ["X"] and got["X"] == pytest.approx((2.0, 0.2))  # geometric means; Y diverged


def test_the_built_in_scenarios_are_the_stated_set():
    built = scenarios.load_scenarios()
    names = [s.name for s in built]
    assert names[:2] == ["paper_sine", "paper_random"] and all(s.calibrated for s in built[:2])
    iso = [s for s in built if s.group.startswith("iso8608_")]
    assert len(iso) == 4 * 3 * 3 and {s.tables["road"]["seed"] for s in iso} == {0, 1, 2}
    assert {(s.tables["road"]["road_class"], s.tables["road"]["speed_m_per_s"]) for s in iso} == {
        (c, v) for c in "ABCD" for v in (10.0, 20.0, 30.0)}
    by = {s.name: s for s in built}
    assert by["bump"].tables["road"]["height_m"] == -by["pothole"].tables["road"]["height_m"] == 0.005
    assert (by["chirp"].tables["road"]["f_start_hz"], by["chirp"].tables["road"]["f_end_hz"]) == (0.5, 15.0)
    assert [s.name for s in scenarios.choose(built, quick=True)] == [
        "paper_sine", "paper_random", "iso_C_20_s0", "bump", "pothole", "chirp"]


def test_the_paper_roads_are_calibrated_as_the_reproduction_does(monkeypatch):
    """The calibration jobs are the reproduction's own (the same configs and targets), so the
    amplitudes are its amplitudes."""
    from qcsim.studies import calibrate as calibrate_mod
    from qcsim.studies.reproduce import run as reproduce_run

    seen = {}

    def fake(jobs, **kwargs):
        seen.setdefault("jobs", []).append(jobs)
        return [calibrate_mod.Calibration(c.road["kind"], t, 1.234e-3, t, 1) for c, t in jobs]

    monkeypatch.setattr(calibrate_mod, "calibrate_amplitudes", fake)
    monkeypatch.setattr(reproduce_run, "calibrate_amplitudes", fake)
    paper = [s for s in scenarios.load_scenarios() if s.calibrated]
    done, calibrations = scenarios.calibrate(paper)
    reproduce_run._calibrate_roads({"duration_s": 25.0, "transient_s": 5.0})
    ours, theirs = seen["jobs"]
    assert [(c, t) for c, t in ours] == [(c, t) for c, t in theirs]
    assert done[0].tables["road"] == {"kind": "sine", "frequency_hz": 4.0, "amplitude_m": 1.234e-3}
    assert set(calibrations) == {"paper_sine", "paper_random"}


@pytest.mark.parametrize("text, named", [
    ("[scenario.x]\nrun = { method = 'A' }\n", "scenario.x.run.method"),
    ("[scenario.x]\ncolour = 'red'\n", "scenario.x.colour"),
    ("[scenario.'a b']\n", "scenario"),
    ("[scenario.x]\nroad = { kind = 'bump', height_m = 2.0 }\n", "road.height_m"),
    ("[scenario.x]\ncalibrated = 'moon'\n", "scenario.x.calibrated"),
    ("[scenario.x]\nseeds = [1, 1]\n", "scenario.x.seeds"),
    ("[other]\n", "scenarios"),
    ("[scenario.bump]\n", "scenario.bump"),
    ("not = [toml\n", "--scenarios"),
])
def test_a_bad_scenarios_file_is_one_line_and_nothing_is_made(text, named, tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    code, out = _cli(capsys, "benchmark", "--scenarios", str(path), "--out", str(tmp_path / "out"))
    assert code == 2 and out.err.startswith(f"qcsim: error: {named}") and out.err.count("\n") == 1
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("argv, named", [
    (["--controller", "no_such_module:Nothing"], "controller"),
    (["--method", "A,E"], "--method"),
    (["--scenario", "nowhere"], "--scenario"),
    (["--scenarios", "missing.toml"], "--scenarios"),
    (["--workers", "0"], "--workers"),
])
def test_bad_flags_are_one_line_and_nothing_is_made(argv, named, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out = _cli(capsys, "benchmark", *argv, "--out", "out")
    assert code == 2 and out.err.startswith(f"qcsim: error: {named}") and out.err.count("\n") == 1
    assert not (tmp_path / "out").exists()


def test_out_a_link_or_someone_elses_folder_is_refused(tmp_path, capsys, tiny):
    theirs = tmp_path / "theirs"
    theirs.mkdir()
    (theirs / "notes.md").write_text("mine")
    link = tmp_path / "link"
    os.symlink(theirs, link)
    for out in (theirs, link):
        code, got = _cli(capsys, "benchmark", "--scenarios", str(tiny), "--scenario", "tiny", "--no-shipped",
                         "--method", "C", "--workers", "1", "--out", str(out))
        assert code == 2 and got.err.startswith("qcsim: error: --out") and got.err.count("\n") == 1
    assert sorted(p.name for p in theirs.iterdir()) == ["notes.md"]


def _fake_shipped(monkeypatch):
    """A controller 'shipped' with qcsim: an entry point of group qcsim.controllers whose module is in
    qcsim.controllers.literature (scripts/skyhook.py's class as that module), and one that is not."""
    spec = importlib.util.spec_from_file_location("qcsim_test_skyhook", ROOT / "scripts" / "skyhook.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    fake = types.ModuleType("qcsim.controllers.literature.test_sky")
    fake.Skyhook = module.Skyhook
    monkeypatch.setitem(sys.modules, "qcsim.controllers.literature.test_sky", fake)
    fake_eps = [importlib.metadata.EntryPoint("test_sky", "qcsim.controllers.literature.test_sky:Skyhook",
                                              "qcsim.controllers"),
                importlib.metadata.EntryPoint("elsewhere", "qcsim_test_skyhook:Skyhook", "qcsim.controllers")]
    real = importlib.metadata.entry_points

    def entry_points(**kwargs):
        if kwargs.get("group") == "qcsim.controllers":
            return importlib.metadata.EntryPoints(fake_eps)
        return real(**kwargs)

    monkeypatch.setattr(importlib.metadata, "entry_points", entry_points)


@pytest.mark.slow  # a benchmark of its own: a few seconds
def test_shipped_controllers_are_found_when_the_benchmark_runs(monkeypatch, tmp_path, tiny):
    _fake_shipped(monkeypatch)
    assert bench_run.shipped_controllers() == ["test_sky"]
    who = bench_run.contenders("C", [SKYHOOK])
    assert [(c.name, c.source) for c in who] == [("C", "built-in"), ("test_sky", "shipped"), ("Skyhook", "yours")]
    assert [c.name for c in bench_run.contenders("C", ["test_sky"])] == ["C", "test_sky"]  # named again: once
    doc = bench_run.benchmark(tmp_path / "out", methods="C", scenarios_file=tiny, only=["tiny_bump"], workers=1,
                              progress=False)
    assert [c["name"] for c in doc["controllers"]] == ["C", "test_sky"]
    assert (tmp_path / "out" / "settings" / "tiny_bump" / "test_sky.toml").is_file()


def test_names_that_differ_only_in_case_are_refused(tmp_path):
    from qcsim.errors import QcsimInputError

    copy = tmp_path / "other.py"
    copy.write_text((ROOT / "scripts" / "skyhook.py").read_text().replace("class Skyhook", "class SKYHOOK"))
    with pytest.raises(QcsimInputError, match="ignoring case"):
        bench_run.contenders("C", [SKYHOOK, f"{copy}:SKYHOOK"], shipped=False)


def test_the_api_checks_its_arguments(tmp_path):
    import qcsim
    from qcsim.errors import QcsimInputError

    for kwargs, name in (({"quick": "yes"}, "quick"), ({"workers": 0}, "workers"),
                         ({"controllers": "x"}, "controllers"), ({"methods": 5}, "methods"),
                         ({"methods": ["Z"]}, "--method"), ({"only": [3]}, "only"), ({"scenarios": 7}, "--scenarios")):
        with pytest.raises(QcsimInputError, match=name):
            qcsim.benchmark(tmp_path / "out", **kwargs)
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_the_benchmark_runs_on_a_dask_cluster_with_the_same_numbers(benchmarked, tmp_path, tiny):
    """--scheduler's path (an in-process LocalCluster): the same leaderboard numbers as in-process."""
    distributed = pytest.importorskip("dask.distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        doc = bench_run.benchmark(tmp_path / "out", methods="B,C", controllers=[SKYHOOK], shipped=False,
                                  scenarios_file=tiny, only=["tiny"], executor=client.get_executor(), progress=False)
    mine = json.loads((benchmarked / "leaderboard.json").read_text())
    assert [r["scores"] for r in doc["runs"]] == [r["scores"] for r in mine["runs"]]
