"""The rig as built, beyond the paper's equations: Coulomb friction of the guide poles, the valve's
first-order lag, and the sensors' bias and quantisation. Each is off by default."""

import mujoco
import numpy as np
import pytest

import qcsim
from conftest import StepController
from qcsim.rig.model import build_model, read_parameters
from qcsim.rig.simulators import MujocoPlant
from qcsim.sim.simulation import SensorNoise, simulate


def test_defaults_are_the_papers_model(params):
    assert (params.pole_friction_z1_N, params.pole_friction_z2_N, params.valve_time_constant_s) == (0.0, 0.0, 0.0)
    model = build_model(params)
    assert model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONSTRAINT  # no constraint stage without friction
    changed = params.replace(pole_friction_z1_N=3.0, pole_friction_z2_N=4.0, valve_time_constant_s=0.02)
    back = read_parameters(build_model(changed))
    assert (back.pole_friction_z1_N, back.pole_friction_z2_N, back.valve_time_constant_s) == (3.0, 4.0, 0.02)
    assert not build_model(changed).opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONSTRAINT


def test_pole_friction_against_the_closed_form_of_coulomb_damping(params):
    """A mass on a spring with Coulomb friction F: every half cycle its amplitude falls by 2F/k (4F/k
    a cycle), and it stops inside |x| < F/k. Here the body on k1 over a wheel of 100 t (which barely
    moves), no damper, no bump springs. MuJoCo's friction is a soft constraint (solref 0.02 s):
    measured within 2.2 % of 2F/k per half cycle; bound 4 %."""
    F, x0 = 10.0, 5e-3
    p = params.replace(m2_kg=1e5, k1_bump_N_per_m=0.0, c_Ns_per_m=0.0, pole_friction_z1_N=F)
    model = build_model(p)
    data = mujoco.MjData(model)
    data.qpos[0] = x0
    z1 = []
    for _ in range(int(2.0 / model.opt.timestep)):
        mujoco.mj_step(model, data)
        z1.append(data.qpos[0])
    z1 = np.array(z1)
    turns = [z1[i] for i in range(1, len(z1) - 1) if (z1[i] - z1[i - 1]) * (z1[i + 1] - z1[i]) < 0]
    k = p.k1_N_per_m
    assert len(turns) >= 3
    for before, after in zip([x0] + turns, turns[:3], strict=False):
        assert abs(before) - abs(after) == pytest.approx(2 * F / k, rel=0.04)
        assert np.sign(before) != np.sign(after)
    assert abs(z1[-1]) < F / k and abs(data.qvel[0]) < 1e-4  # at rest inside the stiction band
    assert not any(w.number for w in data.warning)


def test_valve_lag_step_response_after_the_delay(params):
    """A 100 N step commanded at t = 0.1 s is applied from 0.1 s + d as 100(1 − e^(−t'/τ)): at every
    tick (the force column) to 1e-12, and at the midpoint of every physics step of every period (the
    engine's actuator force), so the lag carries over periods and nothing leaks from the next one."""
    tau = 0.03
    p = params.replace(valve_time_constant_s=tau)
    plant = MujocoPlant(p, lambda t: 0.0 * np.asarray(t))
    tr = simulate(plant, StepController(at_tick=10, level_N=100.0), duration_s=0.5)
    t_on = 0.1 + p.delay_s
    t = tr.time_s
    expected = np.where(t >= t_on - 1e-12, 100.0 * (1 - np.exp(-np.clip(t - t_on, 0, None) / tau)), 0.0)
    assert np.max(np.abs(tr.columns["u_applied_N"] - expected)) < 1e-12 * 100
    # the physics steps of the last period, read back from the rollout's actuator-force sensor
    sensor = mujoco.mj_name2id(plant.model, mujoco.mjtObj.mjOBJ_SENSOR, "pneumatic_force")
    h, steps = p.timestep_s, p.steps_per_control
    mids = t[-2] + (np.arange(steps) + 0.5) * h
    got = plant._out_sensor[0, :steps, plant.model.sensor_adr[sensor]]
    assert np.max(np.abs(got - 100.0 * (1 - np.exp(-(mids - t_on) / tau)))) < 1e-10


def test_rig_effects_run_everywhere_and_the_stability_report_says_what_it_omits(tmp_path):
    rig = {"pole_friction_z1_N": 5.0, "pole_friction_z2_N": 5.0, "valve_time_constant_s": 0.02}
    result = qcsim.run({"run": {"method": "A", "duration_s": 2.0}, "rig": rig})
    assert not result.diverged and result.metrics["rig"]["valve_time_constant_s"] == 0.02
    assert len(result.metrics["stability"]["not_in_the_linear_loop"]) == 2
    plain = {"run": {"method": "A", "duration_s": 2.0}}
    rigs = [rig, {"valve_time_constant_s": 0.02}, {"pole_friction_z1_N": 3.0}, {}]
    batch = qcsim.run_batch([{**plain, "rig": r} for r in rigs], nthread=2)
    # A batch mixing rigs with and without each effect equals the single runs.
    for r, b in zip(rigs, batch, strict=True):
        single = qcsim.run({**plain, "rig": r})
        for name in ("z1_m", "u_applied_N", "u_command_N", "acc_z1_m_per_s2"):
            assert np.array_equal(b.trajectory[name], single.trajectory[name]), (r, name)
    assert not np.array_equal(batch[3].trajectory["z1_m"], result.trajectory["z1_m"])
    with pytest.raises(qcsim.QcsimInputError, match="run.plant"):
        qcsim.run({"run": {"plant": "2dof"}, "rig": {"valve_time_constant_s": 0.02}})


def test_sensor_bias_and_encoder_quantisation_reach_the_controller_only():
    seen = []

    class Spy(StepController):
        def __call__(self, m):
            seen.append((m.acc_z1_m_per_s2, m.z1_m, m.z2_m))
            return 0.0

    config = qcsim.config({"run": {"duration_s": 1.0}, "road": {"kind": "sine", "amplitude_m": 3e-3}})
    noise = SensorNoise(acc_bias_m_per_s2=0.25, encoder_resolution_m=1e-4)
    tr = simulate(MujocoPlant(config.rig, config.make_road()), Spy(0, 0.0), duration_s=1.0, noise=noise)
    seen = np.array(seen)
    step = 1e-4
    assert np.allclose(seen[:, 1] / step, np.round(seen[:, 1] / step), atol=1e-9)  # whole encoder steps
    assert np.array_equal(seen[:, 1], np.round(tr.columns["z1_m"] / step) * step)
    assert np.array_equal(seen[:, 2], np.round(tr.columns["z2_m"] / step) * step)
    assert np.array_equal(seen[:, 0], tr.columns["acc_z1_m_per_s2"] + 0.25)
    assert len(np.unique(seen[:, 1])) > 3  # the body moves across several steps


def test_rig_effects_in_a_sweep_and_a_recording(tmp_path):
    from qcsim.outputs.folders import is_qcsim_recording

    plan = {"base": {"run": {"method": "B", "duration_s": 1.0, "transient_s": 0.25}},
            "grid": {"rig.pole_friction_z1_N": [0.0, 5.0], "rig.valve_time_constant_s": [0.0, 0.02]}}
    summary = qcsim.sweep(plan, tmp_path / "sweep", workers=1)
    assert summary["by_method"]["all"]["rows"] == 4 and summary["by_method"]["all"]["diverged"] == 0
    result = qcsim.run({"run": {"method": "A", "duration_s": 1.0}, "rig": {"valve_time_constant_s": 0.02},
                        "noise": {"encoder_resolution_m": 1e-5}})
    assert is_qcsim_recording(result.record(tmp_path / "lag.rrd"))
