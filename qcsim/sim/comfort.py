"""Ride comfort by ISO 2631-1 (1997): the frequency weighting Wk of vertical whole-body vibration
and the measures built on it, from the body acceleration z̈1 (the seat is the car body here).

Wk is the product of the standard's stages (ISO 2631-1 Annex A; parameters as in ISO 8041):
  band limiting  Hh = s² / (s² + ω1 s/Q1 + ω1²),  Hl = ω2² / (s² + ω2 s/Q2 + ω2²),  Q1 = Q2 = 1/√2
  a–v transition Ht = (1 + s/ω3) / (1 + s/(Q4 ω4) + s²/ω4²)
  upward step    Hs = (ω5/ω6)² (1 + s/(Q5 ω5) + s²/ω5²) / (1 + s/(Q6 ω6) + s²/ω6²)
with f1 = 0.4, f2 = 100, f3 = f4 = 12.5, Q4 = 0.63, f5 = 2.37, Q5 = 0.91, f6 = 3.35, Q6 = 0.91 Hz.
It is applied in the frequency domain (the exact |Wk| and phase at every FFT bin of the zero-padded
signal: a linear convolution with the filter's response), because at the rig's 100 Hz sampling a
bilinear discretisation would warp the weighting by several per cent below 20 Hz.

Measures over the metrics window, SI units:
  a_w   weighted RMS, m/s²                    VDV   (∫ a_w(t)⁴ dt)^¼, m/s^1.75
  crest factor  max |a_w(t)| / a_w            MTVV  max of the 1 s running RMS of a_w(t), m/s²
and the comfort reactions of ISO 2631-1 Annex C for a_w (its bands overlap: every one that holds).
"""

from __future__ import annotations

import math

import numpy as np

WK = {"f1": 0.4, "f2": 100.0, "f3": 12.5, "f4": 12.5, "Q4": 0.63, "f5": 2.37, "Q5": 0.91, "f6": 3.35, "Q6": 0.91}
MTVV_WINDOW_S = 1.0
PAD_S = 10.0  # zero padding after the signal: Wk's slowest pole (0.4 Hz) has decayed to e⁻²⁵ by then
# ISO 2631-1 Annex C: likely reactions to a_w in public transport (overlapping bands, m/s²).
COMFORT_BANDS = ((0.0, 0.315, "not uncomfortable"), (0.315, 0.63, "a little uncomfortable"),
                 (0.5, 1.0, "fairly uncomfortable"), (0.8, 1.6, "uncomfortable"),
                 (1.25, 2.5, "very uncomfortable"), (2.0, math.inf, "extremely uncomfortable"))


def wk(frequency_hz):
    """Wk(j2πf), the complex weighting at `frequency_hz` (module docstring)."""
    s = 2j * np.pi * np.asarray(frequency_hz, dtype=float)
    w = {k: 2 * np.pi * v for k, v in WK.items() if k.startswith("f")}
    q = 1 / math.sqrt(2)
    high = s ** 2 / (s ** 2 + w["f1"] * s / q + w["f1"] ** 2)
    low = w["f2"] ** 2 / (s ** 2 + w["f2"] * s / q + w["f2"] ** 2)
    transition = (1 + s / w["f3"]) / (1 + s / (WK["Q4"] * w["f4"]) + (s / w["f4"]) ** 2)
    step = (w["f5"] / w["f6"]) ** 2 * (1 + s / (WK["Q5"] * w["f5"]) + (s / w["f5"]) ** 2) / \
        (1 + s / (WK["Q6"] * w["f6"]) + (s / w["f6"]) ** 2)
    return high * low * transition * step


def weighted(acc_m_per_s2, dt_s: float) -> np.ndarray:
    """The Wk-weighted acceleration a_w(t) at the same samples (zero-padded FFT, module docstring)."""
    x = np.asarray(acc_m_per_s2, dtype=float)
    n = len(x) + int(round(PAD_S / dt_s))
    size = 1 << (n - 1).bit_length()
    spectrum = np.fft.rfft(x, size) * wk(np.fft.rfftfreq(size, dt_s))
    return np.fft.irfft(spectrum, size)[:len(x)]


def comfort_reactions(a_w: float) -> list[str]:
    return [label for low, high, label in COMFORT_BANDS if low <= a_w < high]


def iso2631(acc_m_per_s2, dt_s: float, mask) -> dict:
    """The `iso2631` object of metrics.json: a_w, VDV, crest factor, MTVV over the samples `mask`
    (the metrics window) of the whole run's body acceleration, and the comfort reactions."""
    a = weighted(acc_m_per_s2, dt_s)[mask]
    a_w = float(np.sqrt(np.mean(np.square(a))))
    vdv = float((np.sum(a ** 4) * dt_s) ** 0.25)
    span = max(1, int(round(MTVV_WINDOW_S / dt_s)))
    running = np.sqrt(np.convolve(np.square(a), np.ones(span) / span, mode="valid")) if len(a) >= span else [a_w]
    return {"a_w_m_per_s2": a_w, "vdv_m_per_s1_75": vdv,
            "crest_factor": float(np.max(np.abs(a)) / a_w) if a_w > 0 else None,
            "mtvv_m_per_s2": float(np.max(running)), "comfort": comfort_reactions(a_w),
            "weighting": "Wk, ISO 2631-1 (vertical, seated), on the body acceleration z̈1"}
