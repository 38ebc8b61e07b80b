"""Every invalid input is a one-line error naming the parameter, the value and what is allowed,
with a non-zero exit, and no output directory is left behind."""

import math

import pytest

from conftest import run_cli
from qcsim.errors import QcsimInputError
from qcsim.rig.params import RigParameters
from qcsim.rig.roads import CsvRoad, make_road


@pytest.mark.parametrize("field, value", [("m1_kg", 0.0), ("m2_kg", -1.0), ("m3_kg", math.nan),
                                          ("k1_N_per_m", 0.0), ("k2_tire_N_per_m", -5.0),
                                          ("K_support_N_per_m", math.inf), ("a_m", -1e-3),
                                          ("c_Ns_per_m", -1.0), ("force_limit_N", 0.0)])
def test_bad_physical_parameters(field, value):
    with pytest.raises(QcsimInputError, match=field):
        RigParameters.default().replace(**{field: value})


def test_control_period_must_be_whole_steps_and_delay_whole_periods():
    with pytest.raises(QcsimInputError, match="control_period_s.*whole multiple of timestep_s"):
        RigParameters.default().replace(timestep_s=3e-4)
    with pytest.raises(QcsimInputError, match="delay_s.*whole multiple of control_period_s"):
        RigParameters.default().replace(delay_s=0.035)


def test_unknown_road_and_setting():
    with pytest.raises(QcsimInputError, match="road='gravel'.*sine, random"):
        make_road("gravel")
    with pytest.raises(QcsimInputError, match="road.depth"):
        make_road("sine", depth=1.0)


@pytest.mark.parametrize("text, problem", [
    ("t_s,w_m\n0,0\n0.1,abc\n", "numbers"),
    ("0,0\n0.1,nan\n", "finite"),
    ("0,0\n0.1\n", "two columns"),
    ("0,0\n0.2,1e-3\n0.1,0\n", "increasing"),
    ("0,0\n", "at least two rows"),
])
def test_malformed_csv_roads(tmp_path, text, problem):
    path = tmp_path / "road.csv"
    path.write_text(text)
    with pytest.raises(QcsimInputError, match=problem):
        CsvRoad(str(path))


def _qcsim(*args, cwd):
    return run_cli(*args, cwd=cwd)


@pytest.mark.parametrize("args, named", [
    (["--method", "Z"], "method"),
    (["--method", "A", "--control", "design=exact"], "controller.design"),
    (["--road", "gravel"], "road"),
    (["--duration", "0"], "duration"),
    (["--duration", "-3"], "duration"),
    (["--param", "m1_kg=-4"], "m1_kg"),
    (["--param", "a_m=-0.001"], "a_m"),
    (["--param", "timestep_s=0.0003"], "control_period_s"),
    (["--param", "delay_s=0.033"], "delay_s"),
    (["--param", "mass=3"], "rig.mass"),
    (["--road", "csv", "--road-file", "missing.csv"], "road_file"),
    (["--road", "random", "--frequency", "3"], "--frequency"),
    (["--plant", "4dof"], "plant"),
    (["--method", "B", "--control", "gain=3"], "controller.gain"),
    (["--method", "A", "--control", "T=0,0,-0.007,0.012"], "controller.T3"),
    (["--method", "A", "--control", "T=0,0,0.007"], "controller.T"),
    (["--method", "B", "--control", "predictor=psychic"], "controller.predictor"),
    (["--method", "B", "--control", "observer=maybe"], "controller.observer"),
    (["--method", "B", "--control", "design_r=0"], "controller.design_r"),
    (["--method", "A", "--control", "us_star=nan"], "controller.us_star"),
    (["--param", "c3_table_Ns_per_m=-1"], "c3_table_Ns_per_m"),
    (["--transient", "30"], "transient"),
])
def test_cli_rejects_bad_input_in_one_line(tmp_path, args, named):
    out = tmp_path / "out"
    # Short defaults first; a flag repeated in `args` overrides them (argparse keeps the last).
    proc = _qcsim("run", "--duration", "1", "--transient", "0.5", *args, "--out", str(out), cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("qcsim: error: ") and named in lines[0], proc.stderr
    assert not any(tmp_path.iterdir())  # neither the output nor a temporary folder


@pytest.mark.parametrize("text, duration, expected", [
    ("t_s,w_m\n0,0\n0.5,nan\n1.0,0\n", "1", ("road_file", "finite")),   # NaN in the file
    ("0,0\n2.0,0.001\n", "3", ("duration", "2.0 s")),                      # shorter than the run
])
def test_cli_rejects_unusable_csv_road(tmp_path, text, duration, expected):
    road = tmp_path / "road.csv"
    road.write_text(text)
    proc = _qcsim("run", "--road", "csv", "--road-file", str(road), "--duration", duration, "--transient", "0.5",
                  "--out", str(tmp_path / "out"), cwd=tmp_path)
    assert proc.returncode == 2 and all(word in proc.stderr for word in expected), proc.stderr
    assert not (tmp_path / "out").exists()


def test_bad_config_file(tmp_path):
    cfg = tmp_path / "bad.toml"
    cfg.write_text("[rig]\nm1_kg = 40\nwheels = 4\n")
    proc = _qcsim("run", "--config", str(cfg), "--out", str(tmp_path / "out"), cwd=tmp_path)
    assert proc.returncode == 2 and "rig.wheels" in proc.stderr
    cfg.write_text("[rig\n")
    proc = _qcsim("run", "--config", str(cfg), "--out", str(tmp_path / "out"), cwd=tmp_path)
    assert proc.returncode == 2 and "valid TOML" in proc.stderr
