"""The MJCF rig: eq. 1 from the compiled model, rest under gravity, parameters read back."""

import mujoco
import numpy as np
import pytest

from qcsim.rig.equations import suspension_force
from qcsim.rig.model import MODEL_DIR, build_model, build_models, read_parameters, spring_preloads_m
from qcsim.rig.params import RigParameters
from qcsim.rig.simulators import MujocoPlant
from qcsim.rig.roads import SineRoad
from qcsim.sim.simulation import simulate
from qcsim.controllers import PassiveController


def _restoring_force(model, data, deflection_m, params):
    """f(z1 − z2) as the engine applies it: m1·g minus the passive force on z1 (the preload)."""
    mujoco.mj_resetData(model, data)
    data.qpos[0] = deflection_m  # z1; z2 = w' = 0
    mujoco.mj_forward(model, data)
    return params.m1_kg * params.gravity_m_per_s2 - data.qfrc_passive[0]


@pytest.mark.parametrize("overrides", [{}, {"a_m": 3e-3, "k1_bump_N_per_m": 5e4, "m1_kg": 30.0}])
def test_bump_spring_law_eq1_in_all_three_regions(overrides):
    # Tolerance 1e-9 N on forces of ~100 N: only floating-point rounding separates them.
    params = RigParameters.default().replace(**overrides)
    model = build_model(params)
    data = mujoco.MjData(model)
    a = params.a_m
    for delta in [-4 * a, -a - 1e-7, -a, -a + 1e-7, -0.5 * a, 0.0, 0.3 * a, a - 1e-7, a, a + 1e-7, 2 * a, 10 * a]:
        engine = _restoring_force(model, data, delta, params)
        if abs(delta) <= a:
            expected = params.k1_N_per_m * delta
        else:
            expected = ((params.k1_N_per_m + params.k1_bump_N_per_m) * delta
                        - np.sign(delta) * a * params.k1_bump_N_per_m)
        assert engine == pytest.approx(expected, abs=1e-9), delta
        assert float(suspension_force(delta, params)) == pytest.approx(expected, abs=1e-12)


def test_model_at_rest_stays_at_rest_without_warnings():
    # Equilibrium is exact up to rounding: after 60 s, displacements stay below 1e-12 m.
    model = build_model()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    assert np.max(np.abs(data.qacc)) < 1e-10
    for _ in range(60_000):
        mujoco.mj_step(model, data)
    assert np.max(np.abs(data.qpos)) < 1e-12
    assert np.max(np.abs(data.qvel)) < 1e-12
    assert all(w.number == 0 for w in data.warning)


def test_long_run_across_the_gap_raises_no_mujoco_warning():
    # 60 s of a 4 Hz sine large enough to engage the bump springs on every cycle.
    plant = MujocoPlant(RigParameters.default(), SineRoad(amplitude_m=4e-3, frequency_hz=4.0))
    tr = simulate(plant, PassiveController(), duration_s=60.0)
    assert not tr.diverged
    assert np.max(np.abs(tr.columns["susp_m"])) > 2 * plant.params.a_m
    assert all(w.number == 0 for w in plant.data.warning)


def test_parameters_round_trip_through_mjspec():
    params = RigParameters.default().replace(m1_kg=40.0, m2_kg=12.0, m3_kg=3.0, c_Ns_per_m=150.0, k1_N_per_m=16e3,
                           k1_bump_N_per_m=25e3, k2_tire_N_per_m=110e3, K_support_N_per_m=90e3, a_m=2e-3,
                           c3_table_Ns_per_m=30.0,
                           timestep_s=5e-4, control_period_s=0.02, delay_s=0.06, force_limit_N=300.0)
    model = build_model(params)
    assert read_parameters(model) == params
    tid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TENDON, "suspension")
    assert model.tendon_lengthspring[tid][0] == pytest.approx(spring_preloads_m(params)["suspension"], rel=1e-15)


# Section 6 of the paper, typed in here as the independent answer; c3 is the models README's Assumed
# 3 % of critical damping of m3 on k2' + K; gravity and the RK4 step are the MJCF's own choices.
PAPER_SECTION_6 = dict(m1_kg=44.3, m2_kg=11.41, m3_kg=2.88, c_Ns_per_m=100.0, k1_N_per_m=15e3, k1_bump_N_per_m=20e3,
                       k2_tire_N_per_m=120e3, K_support_N_per_m=100e3, a_m=1.4e-3, control_period_s=0.01, delay_s=0.04)


def test_default_model_reads_back_the_papers_section_6_values():
    rig = RigParameters.default()
    assert {k: getattr(rig, k) for k in PAPER_SECTION_6} == PAPER_SECTION_6
    critical = 2 * (rig.m3_kg * (rig.k2_tire_N_per_m + rig.K_support_N_per_m)) ** 0.5
    assert rig.c3_table_Ns_per_m == pytest.approx(0.03 * critical, abs=0.05)
    assert (rig.gravity_m_per_s2, rig.timestep_s, rig.force_limit_N) == (9.81, 5e-4, None)
    assert read_parameters(build_model()) == rig  # the preloads recomputed, every parameter kept


def test_scene_compiles_and_holds_the_rig():
    scene = mujoco.MjModel.from_xml_path(str(MODEL_DIR / "scene.xml"))
    assert read_parameters(scene) == RigParameters.default()
    assert mujoco.mj_name2id(scene, mujoco.mjtObj.mjOBJ_GEOM, "floor") >= 0


def test_a_parsed_rig_file_is_reused_until_it_changes(tmp_path):
    """load_spec keeps each file's parse and hands out copies: the same model bit for bit as a fresh
    parse, a caller's edits to its spec never reach the next one, and an edited file is parsed again."""
    import os

    from qcsim.rig.model import RIG_XML, apply_parameters, load_spec, rig_geometry

    xml = tmp_path / "rig.xml"
    xml.write_text(RIG_XML.read_text())
    params = RigParameters.default()
    expected = apply_parameters(mujoco.MjSpec.from_file(str(xml)), params).compile()
    first = build_model(params, xml_path=xml)
    for name in ("body_mass", "tendon_stiffness", "tendon_lengthspring", "body_subtreemass", "dof_invweight0"):
        assert getattr(first, name).tobytes() == getattr(expected, name).tobytes(), name
    load_spec(xml).body("car_body").pos = [0, 0, 0.9]  # a caller's edit to its copy
    assert rig_geometry(build_model(params, xml_path=xml)).heights_m[0] == 0.75
    xml.write_text(RIG_XML.read_text().replace('<body name="car_body" pos="0 0 0.75">',
                                               '<body name="car_body" pos="0 0 0.8">'))
    stat = xml.stat()
    os.utime(xml, ns=(stat.st_atime_ns, stat.st_mtime_ns + 1_000_000))  # a new version even within the clock's tick
    assert rig_geometry(build_model(params, xml_path=xml)).heights_m[0] == 0.8


def test_equal_rigs_share_one_compiled_model_and_its_bits():
    """build_models compiles each distinct rig once (a batch's, a vector environment's): equal rigs
    share the model, a rig one ulp of m1 away gets its own, and a batch stepping the shared model
    (run_batch builds its models so) gives each rig the bits of its run alone."""
    from qcsim.sim.batch import run_batch
    from qcsim.sim.config import build_config

    p = RigParameters.default()
    near = p.replace(m1_kg=float(np.nextafter(p.m1_kg, np.inf)))
    models = build_models([p, near, p.replace()])
    assert models[0] is models[2] and models[1] is not models[0]
    assert models[1].body_mass[1] == near.m1_kg != models[0].body_mass[1]
    configs = [build_config({"run": {"method": method, "duration_s": 0.5, "transient_s": 0.1},
                             "rig": {"m1_kg": m1}})
               for method, m1 in (("A", p.m1_kg), ("A", near.m1_kg), ("C", p.m1_kg))]
    together = run_batch(configs)
    for config, shared in zip(configs, together, strict=True):
        alone = run_batch([config])[0].trajectory.columns
        for name, column in alone.items():
            np.testing.assert_array_equal(shared.trajectory.columns[name], column, err_msg=name)
