"""The verdicts on the paper's claims (section 6), each rule stated where it is used."""

from __future__ import annotations

import numpy as np

from qcsim.sim.metrics import window_mask
from qcsim.studies import paper
from qcsim.studies.reproduce.tables import _sim_value

MUCH_BETTER = 0.8  # "much better" (section 6): at least 20 % lower

def observer_phase(result, frequency_hz: float, window_s) -> dict:
    """Amplitude ratio and phase lag of ŵ against w at the road frequency (least-squares phasors)."""
    c = result.trajectory.columns
    mask = window_mask(c["time_s"], window_s)
    t = c["time_s"][mask]
    basis = np.column_stack([np.sin(2 * np.pi * frequency_hz * t), np.cos(2 * np.pi * frequency_hz * t)])
    def phasor(x):
        return complex(np.linalg.lstsq(basis, x, rcond=None)[0] @ np.array([1, 1j]))  # sin + j·cos
    ratio = phasor(c["w_hat_m"][mask]) / phasor(c["road_w_m"][mask])
    return {"amplitude_ratio": abs(ratio), "phase_lag_deg": float(-np.degrees(np.angle(ratio)))}

def _ordered(values: dict) -> tuple[bool, str]:
    """Whether the values are strictly increasing in the given order; a diverged run breaks any claim."""
    text = ", ".join(f"{k} {'diverged' if v is None else format(v, '.3g')}" for k, v in values.items())
    numbers = list(values.values())
    ok = None not in numbers and all(x < y for x, y in zip(numbers, numbers[1:], strict=False))
    return ok, text

def verdicts(results: dict, phase: dict | None, extra=()) -> list[dict]:
    """The paper's claims, then for each user controller in `extra` (labels in `results`) whether
    it beats A, B and C on z̈1 and on J, road by road."""
    def value(road, m, row):
        return None if results[road][m].metrics["diverged"] else _sim_value(results[road][m], row)
    out = []
    for road_name in results:
        for row in ("acc_z1", "vel_z1", "z1", "susp", "tire", "J"):
            ok, text = _ordered({m: value(road_name, m, row) for m in "ABC"})
            out.append({"claim": f"A < B < C for {row} on the {road_name} road", "reproduced": ok, "numbers": text})
        # The weaker half of the claim, that both active suspensions beat the passive one (section 6).
        a, b, c = (value(road_name, m, "acc_z1") for m in "ABC")
        _, text = _ordered({"A": a, "B": b, "C": c})
        out.append({"claim": f"A and B both below C for acc_z1 on the {road_name} road",
                    "reproduced": None not in (a, b, c) and a < c and b < c, "numbers": text})
    ok, text = _ordered({m: value("random", m, "u") for m in "AB"})
    out.append({"claim": "A's u below B's on the random road", "reproduced": ok,
                "numbers": f"u [N]: {text} (Paper {paper.TABLE_2_RANDOM['A']['u']:g} N, "
                           f"{paper.TABLE_2_RANDOM['B']['u']:g} N)"})
    if phase is None:
        out.append({"claim": "on the sine road ŵ has w's amplitude, with a slight phase shift (Fig. 4)",
                    "reproduced": False, "numbers": "Method A diverged on the sine road"})
    else:
        out.append({"claim": "on the sine road ŵ has w's amplitude, with a slight phase shift (Fig. 4)",
                    "reproduced": abs(phase["amplitude_ratio"] - 1) < 0.1 and 0 < phase["phase_lag_deg"] < 20,
                    "numbers": f"amplitude ratio {phase['amplitude_ratio']:.3f}, lag {phase['phase_lag_deg']:.1f}° "
                               "(rule: ratio within 10 %, lag between 0 and 20°)"})
    for road_name in results:
        a, d = value(road_name, "A", "acc_z1"), value(road_name, "D", "acc_z1")
        _, text = _ordered({"A": a, "D": d})
        out.append({"claim": f"A much better than the conventional sliding mode D ({road_name} road, z̈1)",
                    "reproduced": None not in (a, d) and a <= MUCH_BETTER * d,
                    "numbers": text + f" m/s² (rule: A at least {1 - MUCH_BETTER:.0%} below D)"})
    for label in extra:
        for road_name in results:
            for row in ("acc_z1", "J"):
                mine = value(road_name, label, row)
                for m, name in (("A", "A (sliding mode)"), ("B", "B (LQ)"), ("C", "C (passive)")):
                    theirs = value(road_name, m, row)
                    _, text = _ordered({label: mine, m: theirs})
                    out.append({"claim": f"{label} below {name} for {row} on the {road_name} road",
                                "reproduced": None not in (mine, theirs) and mine < theirs, "numbers": text,
                                "user_controller": label})
    return out
