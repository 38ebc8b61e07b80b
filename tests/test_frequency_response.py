"""Transmissibility: the sampled, delayed linear loop (model) against the engine's stepped sines for
C and B in the linear range, the command line's files, and the describing functions of A and D."""

import csv
import json

import numpy as np
import pytest

from conftest import run_cli
from qcsim.studies import frequency

FREQUENCIES = (0.7, 2.5, 4.0, 12.0)


@pytest.mark.slow
def test_model_and_engine_agree_for_C_and_B_in_the_linear_range():
    """1 % in magnitude and 2° in phase asked; measured 8e-5 and < 0.001° on 24 s runs (the road
    held at each physics step's midpoint costs (ωh)²/24). Here 16 s runs, fitted on the last 8 s."""
    doc = frequency.frequency_response(["B", "C"], frequencies_hz=FREQUENCIES, engine_duration_s=16.0)
    for method in ("B", "C"):
        for output in frequency.OUTPUTS:
            engine, model = doc["engine"][method][output], doc["model"][method][output]
            assert np.all(np.abs(np.abs(engine) / np.abs(model) - 1) < 0.01), (method, output)
            assert np.all(np.abs(np.degrees(np.angle(engine / model))) < 2.0), (method, output)
    # and the loop does something: B lowers the body's response at the body mode against C
    at = FREQUENCIES.index(2.5)
    assert abs(doc["model"]["B"]["acc_z1"][at]) < 0.3 * abs(doc["model"]["C"]["acc_z1"][at])


@pytest.mark.slow
def test_command_line_writes_every_method_with_model_and_engine_rows(tmp_path):
    # Shorter stepped sines: the files are the point.
    proc = run_cli("frequency-response", "--method", "C,D", "--frequencies", "1,4,10", "--sine-duration", "10",
                   "--fit-window", "4", "--out", "fr", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    rows = list(csv.DictReader((tmp_path / "fr" / "frequency_response.csv").open()))
    assert {r["source"] for r in rows} == {"model", "engine"} and len(rows) == 2 * 3
    engine = [r for r in rows if r["source"] == "engine"]
    assert all(float(r["C_acc_z1_gain"]) > 0 and float(r["D_acc_z1_gain"]) > 0 for r in engine)
    assert all(r["D_acc_z1_gain"] == "" for r in rows if r["source"] == "model")  # D has no linear model
    doc = json.loads((tmp_path / "fr" / "frequency_response.json").read_text())
    assert set(doc["engine"]) == {"C", "D"} and set(doc["model"]) == {"C"}
    assert (tmp_path / "fr" / "frequency_response.svg").is_file()
    for flags, name in ((["--amplitude", "0"], "--amplitude"), (["--frequencies", "4,x"], "--frequencies"),
                        (["--frequencies", "60"], "--frequencies")):
        proc = run_cli("frequency-response", *flags, "--out", "bad", cwd=tmp_path)
        assert proc.returncode == 2 and name in proc.stderr and not (tmp_path / "bad").exists(), proc.stderr


def test_the_passive_model_is_the_continuous_transfer_function_at_the_samples(params):
    """With no controller the sampled outputs carry the continuous system's own response."""
    from test_engine_vs_scipy import _linear_3dof_response
    from qcsim.sim.config import build_config

    model = frequency.model_response(params, build_config({"run": {"method": "C"}}), FREQUENCIES)
    for i, f in enumerate(FREQUENCIES):
        _, susp = _linear_3dof_response(params, f)
        assert model["susp"][i] == pytest.approx(susp, rel=1e-9)
