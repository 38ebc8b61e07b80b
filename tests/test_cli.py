"""`qcsim run` and `qcsim bench` end to end, reading the files they write: in this process (fast), and
`qcsim bench` as a separate process through `python -m qcsim.cli`."""

import csv
import json
import math
import subprocess
import sys

import pytest

from conftest import run_cli


def _qcsim(*args, cwd):
    return run_cli(*args, cwd=cwd)


def _process(*args, cwd):
    return subprocess.run([sys.executable, "-m", "qcsim.cli", *args], cwd=cwd, capture_output=True, text=True)


@pytest.mark.parametrize("plant", ["3dof", "2dof"])
def test_run_writes_metrics_and_trajectory(tmp_path, plant):
    out = tmp_path / "run"
    proc = _qcsim("run", "--method", "C", "--road", "sine", "--amplitude", "0.002", "--frequency", "4",
                  "--duration", "4", "--transient", "2", "--plant", plant, "--out", str(out), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["method"] == "C" and metrics["plant"] == plant and metrics["diverged"] is False
    assert metrics["road"] == {"kind": "sine", "amplitude_m": 0.002, "frequency_hz": 4.0, "fade_in_s": 0.5}
    assert metrics["window_s"] == [2.0, 4.0]
    assert set(metrics["rms"]) == {"acc_z1", "vel_z1", "z1", "susp", "tire", "u"}
    assert all(math.isfinite(v) and v >= 0 for v in metrics["rms"].values())
    assert metrics["rms"]["u"] == 0.0 and metrics["rms"]["acc_z1"] > 0.1
    with (out / "trajectory.csv").open() as f:
        rows = list(csv.reader(f))
    header = rows[0]
    assert header[0] == "time_s" and "acc_z1_m_per_s2" in header and "u_applied_N" in header
    assert len(rows) == 1 + 401
    # The RMS in metrics.json is the RMS of the trajectory's own samples over the window.
    t = [float(r[0]) for r in rows[1:]]
    acc = [float(r[header.index("acc_z1_m_per_s2")]) for r in rows[1:]]
    window = [a for ti, a in zip(t, acc, strict=True) if ti >= 2.0 - 1e-9]
    assert math.sqrt(sum(a * a for a in window) / len(window)) == pytest.approx(metrics["rms"]["acc_z1"], rel=1e-12)
    assert (out / "psd.csv").read_text().startswith("frequency_Hz,psd_acc_z1_m2_per_s4_per_Hz")


def test_run_from_config_file_with_overrides(tmp_path):
    cfg = tmp_path / "run.toml"
    cfg.write_text('[run]\nduration_s = 2.0\ntransient_s = 1.0\n[road]\nkind = "random"\nrms_m = 0.001\n'
                   'seed = 4\n[rig]\nm1_kg = 40.0\nforce_limit_N = 100.0\n[noise]\npos_m = 1e-5\n')
    out = tmp_path / "run"
    proc = _qcsim("run", "--config", str(cfg), "--bandwidth", "3", "--out", str(out), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["road"]["kind"] == "random" and metrics["road"]["bandwidth_hz"] == 3.0
    assert metrics["road"]["seed"] == 4 and metrics["rig"]["m1_kg"] == 40.0
    assert metrics["rig"]["force_limit_N"] == 100.0


def test_rerun_replaces_the_directory_whole(tmp_path):
    out = tmp_path / "run"
    for amplitude in ("0.001", "0.002"):
        proc = _qcsim("run", "--amplitude", amplitude, "--duration", "1", "--transient", "0.5", "--out", str(out),
                      cwd=tmp_path)
        assert proc.returncode == 0, proc.stderr
    assert json.loads((out / "metrics.json").read_text())["road"]["amplitude_m"] == 0.002
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


@pytest.mark.slow
def test_bench_json(tmp_path):
    proc = _process("bench", "--json", "--duration", "1", "--repeats", "1", "--batch-rigs", "4",
                    "--batch-duration", "1", "--small-batch-rigs", "3", "--env-rigs", "2", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    for key in ("closed_loop_vs_rollout", "closed_loop_vs_scipy", "realtime_factor", "single_vs_rollout",
                "batch_vs_rollout", "batch_scaling_1_to_n_threads", "small_batch_vs_rollout",
                "vector_env_vs_separate_envs"):
        assert result[key] > 0
    assert result["physics_steps"] == 2000
    # issue 24's keys and the thread counts it ran with
    for key in ("setup_seconds_per_run", "python_us_per_tick", "vector_env_vs_rollout"):
        assert isinstance(result[key], float), key
    assert result["threads"]["cores"] >= 1 and result["threads"]["blas"]
    assert result["threads"]["rollout"]["batch_and_vector_env"] == 2
    # the one-thread runs (the passive closed loop, with its recording, and Method A; one repeat each)
    # by the path they took (qcsim.sim.overlap): which one depends on the machine, not on the bits
    paths = result["threads"]["overlap_paths"]
    assert set(paths) <= {"overlapped", "overlapped, then serial", "serial"} and sum(paths.values()) == 3, paths


@pytest.mark.slow
@pytest.mark.parametrize("plant", ["3dof", "2dof"])
@pytest.mark.parametrize("road", ["sine", "random"])
def test_all_four_methods_from_the_command_line(tmp_path, plant, road):
    """A, B, C and D run from the command line on both roads and both plants."""
    out = tmp_path / "abcd"
    proc = _qcsim("run", "--method", "A,B,C,D", "--road", road, "--amplitude", "0.001", "--duration", "1.5",
                  "--transient", "0.5", "--plant", plant, "--out", str(out), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    for method in "ABCD":
        metrics = json.loads((out / method / "metrics.json").read_text())
        assert metrics["method"] == method and metrics["plant"] == plant and metrics["diverged"] is False
        assert (metrics["rms"]["u"] > 0) == (method != "C")
        assert ("stability" in metrics) == (method != "C")
