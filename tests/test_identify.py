"""`qcsim identify`: known rig parameters recovered from synthetic measurements with noise, an
unidentifiable parameter reported as such, and the command line's files and errors."""

import csv
import json

import numpy as np
import pytest

import qcsim
from conftest import run_cli
from qcsim.studies import identify as ident

COMMANDS = np.repeat(np.random.default_rng(0).uniform(-60, 60, 40), 10)  # held 0.1 s each


class Commands:
    """Replays COMMANDS: a persistent excitation of the actuator."""

    signal_names = ()
    uses_acceleration = False

    def __init__(self, plant):
        self.i = 0

    def reset(self):
        self.i = 0

    def __call__(self, m):
        self.i += 1
        return float(COMMANDS[min(self.i - 1, len(COMMANDS) - 1)])

    def signals(self):
        return ()


def _measure(path, rig, *, road=None, controller=Commands, noise_m=1e-5, duration_s=1.5):
    result = qcsim.run({"run": {"duration_s": duration_s}, "road": road or {"kind": "random", "rms_m": 1e-3, "seed": 1},
                        "rig": rig}, controller=controller)
    columns = dict(result.trajectory)
    rng = np.random.default_rng(1)
    for name in ("z1_m", "z2_m"):  # encoder noise, 10 µm
        columns[name] = columns[name] + rng.normal(0.0, noise_m, len(columns[name]))
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(columns)
        writer.writerows(zip(*columns.values(), strict=True))
    return path


def _counting_rigs(monkeypatch) -> list:
    """The number of rigs of each batch identify simulates, appended as it goes."""
    rigs = []
    simulate = ident.simulate_candidates
    monkeypatch.setattr(ident, "simulate_candidates", lambda base, data, cands, **kw: rigs.append(len(cands))
                        or simulate(base, data, cands, **kw))
    return rigs


def test_damping_and_delay_recovered_from_noisy_measurements(tmp_path):
    """True c = 150 N s/m, d = 30 ms, started from the MJCF's 100 N s/m and 40 ms. Measured: c within
    0.01 %, its 95 % interval ±0.12 %, holding the true value; d exact, alone in its interval."""
    data = ident.read_data(_measure(tmp_path / "run.csv", {"c_Ns_per_m": 150.0, "delay_s": 0.03}))
    result = ident.identify(data, ["c_Ns_per_m", "delay_s"], max_delay_periods=6)
    low, high = result.intervals["c_Ns_per_m"]
    assert result.estimates["c_Ns_per_m"] == pytest.approx(150.0, rel=2e-3) and low < 150.0 < high
    assert high - low < 0.01 * 150.0
    assert (result.estimates["delay_s"] == pytest.approx(0.03)
            and result.intervals["delay_s"] == pytest.approx((0.03, 0.03)))
    assert min(result.delay_profile, key=result.delay_profile.get) == 3
    assert result.relative_residual["z1_m"] < 0.01  # what is left is the 10 µm noise


def test_pole_friction_recovered(tmp_path, monkeypatch):
    """Friction 8 N recovered within 2 %, its interval holding it, in under 80 simulated rigs: the
    refinement's Jacobian takes the scan's differences (with mujoco.minimize's own 1.5e-8 steps,
    below the friction's solver noise, every step was refused and it spent 147 rigs; with the regulariser
    growing 10^0.1 a refused step, a change of the road's last bits once took it to 105)."""
    data = ident.read_data(_measure(tmp_path / "run.csv", {"pole_friction_z1_N": 8.0}))
    rigs = _counting_rigs(monkeypatch)
    result = ident.identify(data, ["pole_friction_z1_N"])
    assert sum(rigs) < 80, rigs
    low, high = result.intervals["pole_friction_z1_N"]
    assert result.identifiable["pole_friction_z1_N"] and low < 8.0 < high
    assert result.estimates["pole_friction_z1_N"] == pytest.approx(8.0, rel=0.02)


def test_friction_with_damping_refined_without_a_long_armijo_search(tmp_path, monkeypatch):
    """Friction 8 N and damping 150 N s/m, in under 120 rigs: started at the optimum the search found,
    the refinement's regulariser growing 10^0.1 a refused step (mujoco.minimize's default) tried 72
    steps in one Armijo search, 148 rigs in all; growing 10× (identify.MU_FACTOR), 13 and 89."""
    data = ident.read_data(_measure(tmp_path / "run.csv", {"pole_friction_z1_N": 8.0, "c_Ns_per_m": 150.0}))
    rigs = _counting_rigs(monkeypatch)
    result = ident.identify(data, ["pole_friction_z1_N", "c_Ns_per_m"])
    assert sum(rigs) < 120, rigs
    assert result.estimates["pole_friction_z1_N"] == pytest.approx(8.0, rel=0.02)
    assert result.estimates["c_Ns_per_m"] == pytest.approx(150.0, rel=0.01)


class Still(Commands):
    def __call__(self, m):
        return 0.0


def test_friction_on_a_run_that_never_moves_is_not_identifiable(tmp_path):
    data = ident.read_data(_measure(tmp_path / "still.csv", {}, road={"kind": "sine", "amplitude_m": 0.0},
                                    controller=Still, noise_m=0.0, duration_s=0.5))
    result = ident.identify(data, ["pole_friction_z1_N", "c_Ns_per_m"])
    assert result.estimates == {"pole_friction_z1_N": None, "c_Ns_per_m": None}
    assert result.identifiable == {"pole_friction_z1_N": False, "c_Ns_per_m": False}


def test_command_line_writes_its_files_and_names_what_is_missing(tmp_path):
    _measure(tmp_path / "run.csv", {"c_Ns_per_m": 120.0}, duration_s=1.0)
    proc = run_cli("identify", "--data", "run.csv", "--fit", "c_Ns_per_m", "--out", "fit", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "c_Ns_per_m = 120" in proc.stdout and "95 % interval" in proc.stdout
    doc = json.loads((tmp_path / "fit" / "identify.json").read_text())
    assert doc["estimates"]["c_Ns_per_m"] == pytest.approx(120.0, rel=2e-3) and "z1_m" in doc["residual_rms"]
    assert (tmp_path / "fit" / "identify.png").stat().st_size > 0
    assert "fitted_z1_m" in (tmp_path / "fit" / "fit.csv").read_text().splitlines()[0]
    (tmp_path / "bad.csv").write_text("time_s,z1_m\n0,0\n")
    for args, words in ((["--data", "bad.csv", "--fit", "c_Ns_per_m"], "missing: road_w_m, u_command_N, z2_m"),
                        (["--data", "run.csv", "--fit", "colour"], "--fit='colour' is invalid"),
                        (["--data", "gone.csv", "--fit", "c_Ns_per_m"], "an existing CSV file")):
        proc = run_cli("identify", *args, "--out", "new", cwd=tmp_path)
        assert proc.returncode == 2 and words in proc.stderr and proc.stderr.count("\n") == 1, proc.stderr
    assert not (tmp_path / "new").exists()
