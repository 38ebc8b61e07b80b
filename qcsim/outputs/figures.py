"""The paper's Figures 2-7 as PNG files (matplotlib, Agg backend: no display needed).

  Fig. 2 / 5: time response of body acceleration z̈1, A against B against C (sine / random road)
  Fig. 3 / 6: spectral density Φ of z̈1 (Welch, one-sided, (m/s²)²/Hz)
  Fig. 4 / 7: the road w against the observer's estimate ŵ (Method A)
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

COLORS = {"A": "#d62728", "B": "#1f77b4", "C": "#7f7f7f", "D": "#2ca02c"}
NAMES = {"A": "A: sliding mode (proposed)", "B": "B: LQ", "C": "C: passive", "D": "D: conventional sliding mode"}


def _finish(fig, ax, title, xlabel, ylabel, path):
    ax.set_title(title)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def time_response(results: dict, path, *, figure: str, road: str, span_s: tuple[float, float]):
    """Body acceleration against time for each method in `results` ({method: RunResult})."""
    fig, ax = plt.subplots(figsize=(8, 3.6))
    for method, result in results.items():
        c = result.trajectory.columns
        keep = (c["time_s"] >= span_s[0]) & (c["time_s"] <= span_s[1])
        ax.plot(c["time_s"][keep], c["acc_z1_m_per_s2"][keep], color=COLORS[method], lw=1.0, label=NAMES[method])
    _finish(fig, ax, f"{figure}: time response of body acceleration z̈1 ({road} road)", "time t [s]",
            "z̈1 [m/s²]", path)


def spectral_density(results: dict, path, *, figure: str, road: str, max_hz: float = 20.0):
    fig, ax = plt.subplots(figsize=(8, 3.6))
    for method, result in results.items():
        if not len(result.psd):  # diverged: no spectrum
            continue
        freq, psd = result.psd
        keep = (freq > 0) & (freq <= max_hz)
        ax.semilogy(freq[keep], psd[keep], color=COLORS[method], lw=1.2, label=NAMES[method])
    _finish(fig, ax, f"{figure}: spectral density Φ of body acceleration ({road} road)", "frequency [Hz]",
            "Φ [(m/s²)²/Hz]", path)


def road_estimate(result, path, *, figure: str, road: str, span_s: tuple[float, float]):
    c = result.trajectory.columns
    keep = (c["time_s"] >= span_s[0]) & (c["time_s"] <= span_s[1])
    fig, ax = plt.subplots(figsize=(8, 3.6))
    ax.plot(c["time_s"][keep], 1e3 * c["road_w_m"][keep], "k-", lw=1.2, label="exact w")
    ax.plot(c["time_s"][keep], 1e3 * c["w_hat_m"][keep], "k--", lw=1.2, label="estimated ŵ (observer, eq. 21-22)")
    _finish(fig, ax, f"{figure}: estimation of the {road} road w (Method A)", "time t [s]", "w [mm]", path)
