"""The settings that were module constants are parameters: each is checked before anything runs or
is created, one line naming it, and the command line still hands `--explain` to the reproduction."""

import pytest

from qcsim.errors import QcsimInputError


def test_the_command_line_asks_the_reproduction_for_the_explanation(monkeypatch, capsys, tmp_path):
    """`qcsim reproduce --explain` calls reproduce(explain=True) with the command's own settings
    (tests/test_reproduce.py runs that function with fewer variants and shorter stepped sines)."""
    import qcsim.studies.reproduce as reproduce_mod
    from qcsim.cli import main

    calls = []
    monkeypatch.setattr(reproduce_mod, "reproduce", lambda *a, **k: calls.append((a, k)) or {"verdicts": [],
                                                                                             "seconds": 0.0})
    assert main(["reproduce", "--explain", "--out", str(tmp_path / "r"), "--duration", "2", "--transient", "0.5",
                 "--tune-evals", "1"]) == 0
    (out,), options = calls[0]
    assert out == str(tmp_path / "r") and options["explain"] is True
    assert (options["duration_s"], options["transient_s"], options["tune_evals"]) == (2.0, 0.5, 1)


@pytest.mark.parametrize("options, words", [
    ({"variants": ("default", "no such variant")}, "variants"),
    ({"variants": "default"}, "variants"),
    ({"variants": ("default", "default")}, "each once"),
    ({"frequencies_hz": (4.0, 60.0)}, "frequencies_hz=60.0"),
    ({"engine_duration_s": 4.0, "engine_fit_s": 6.0}, "transient_s"),
])
def test_the_reproductions_explain_settings_are_checked_before_anything_is_made(tmp_path, options, words):
    from qcsim.studies.reproduce import reproduce

    with pytest.raises(QcsimInputError, match=words) as caught:
        reproduce(tmp_path / "r", explain=True, **options)
    assert "\n" not in str(caught.value) and not (tmp_path / "r").exists()


def test_the_stepped_sines_length_is_a_parameter_checked_as_a_runs():
    from qcsim.studies import frequency

    with pytest.raises(QcsimInputError, match="transient_s"):
        frequency.frequency_response(["C"], frequencies_hz=(4.0,), engine_duration_s=4.0, engine_fit_s=6.0)
    configs = frequency.engine_configs({}, (4.0,), duration_s=6.0, fit_s=2.0)
    assert (configs[0].duration_s, configs[0].transient_s) == (6.0, 4.0)


def test_the_divergence_limit_is_a_parameter_of_the_loop():
    import numpy as np

    from qcsim.rig.simulators import COL
    from qcsim.sim.simulation import DIVERGENCE_LIMIT_M, divergence, divergence_bounds

    row = np.zeros((1, len(COL)))
    row[0, COL["z1_m"]] = 2e-3
    assert divergence(row, None) == {}  # within the default DIVERGENCE_LIMIT_M
    assert divergence(row, None, divergence_bounds(1e-3)) == {0: "a displacement beyond 0.001 m"}
    assert divergence(row * 1e3, None) == {0: f"a displacement beyond {DIVERGENCE_LIMIT_M} m"}


def test_stepping_ahead_is_a_parameter_of_the_engine():
    from qcsim.rig.params import RigParameters
    from qcsim.rig.roads import SineRoad
    from qcsim.rig.simulators import MujocoRigs

    rig = [RigParameters.default()]
    assert MujocoRigs(rig, [SineRoad()]).can_step_ahead  # the default rig has a delay to hide behind
    assert not MujocoRigs(rig, [SineRoad()], step_ahead=False).can_step_ahead
