"""A run that blows up is reported as diverged with its time; outputs never hold NaN or inf;
a failure while writing leaves nothing behind."""

import json

import pytest

from qcsim.sim.config import RunConfig
from qcsim.outputs.run_files import write_run
from qcsim.sim.results import RunResult
from qcsim.sim.metrics import compute_metrics
from qcsim.outputs.folders import check_output_dir, output_dir
from qcsim.rig.params import RigParameters
from qcsim.rig.simulators import MujocoPlant, ScipyPlant
from qcsim.rig.roads import SineRoad
from qcsim.sim.simulation import simulate


class Unstable:
    """Positive velocity feedback, strong enough to blow the rig up within a second."""

    signal_names = ()

    def reset(self):
        pass

    def __call__(self, m):
        return 5e4 * m.vel_z1_m_per_s + 1.0

    def signals(self):
        return ()


@pytest.mark.parametrize("make_plant", [lambda p, r: MujocoPlant(p, r), lambda p, r: ScipyPlant(p, r, dof=2)])
def test_divergence_is_reported_with_its_time(make_plant):
    plant = make_plant(RigParameters.default(), SineRoad(amplitude_m=1e-3))
    tr = simulate(plant, Unstable(), duration_s=5.0)
    assert tr.diverged and 0 < tr.diverged_at_s < 5.0
    assert len(tr.time_s) == round(tr.diverged_at_s / 0.01)
    metrics = compute_metrics(tr, (1.0, 5.0))
    assert metrics["diverged"] is True and metrics["J"] is None and set(metrics["rms"].values()) == {None}


def test_diverged_run_writes_valid_json(tmp_path):
    config = RunConfig(duration_s=5.0, transient_s=1.0)
    trajectory = simulate(MujocoPlant(config.rig, config.make_road()), Unstable(), duration_s=5.0)
    write_run(RunResult(config, config.rig, trajectory, compute_metrics(trajectory, config.window_s), ()),
              tmp_path / "out")
    doc = json.loads((tmp_path / "out" / "metrics.json").read_text())  # strict JSON: no NaN
    assert doc["diverged"] is True and doc["diverged_at_s"] > 0


def test_failure_while_writing_leaves_nothing(tmp_path):
    with pytest.raises(RuntimeError), output_dir(check_output_dir(tmp_path / "out")) as tmp:
        (tmp / "metrics.json").write_text("{}")
        raise RuntimeError("interrupted")
    assert not any(tmp_path.iterdir())
