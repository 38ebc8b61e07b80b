"""The paper's Figures 2-7 (matplotlib, Agg backend: no display needed). Each function returns
its `matplotlib.figure.Figure` and, given a path, also saves it there as PNG with an SVG beside
it (the same name). Legends sit outside the axes, off the data.

  Fig. 2 / 5: time response of body acceleration z̈1, A against B against C (sine / random road)
  Fig. 3 / 6: spectral density Φ of z̈1 (Welch, one-sided, (m/s²)²/Hz)
  Fig. 4 / 7: the road w against the observer's estimate ŵ (Method A)
"""

from __future__ import annotations

import pathlib

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

COLORS = {"A": "#d62728", "B": "#1f77b4", "C": "#7f7f7f", "D": "#2ca02c"}
NAMES = {"A": "A: sliding mode (proposed)", "B": "B: LQ", "C": "C: passive", "D": "D: conventional sliding mode"}
OTHER_COLORS = ("#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#17becf", "#bcbd22")  # users' controllers


def style(label: str, order: int = 0) -> dict:
    """Line colour and legend text of a method letter, or of a user's controller (its label)."""
    return {"color": COLORS.get(label, OTHER_COLORS[order % len(OTHER_COLORS)]), "label": NAMES.get(label, label)}


def _styles(labels):
    others = [m for m in labels if m not in COLORS]
    return {m: style(m, others.index(m) if m in others else 0) for m in labels}


def _finish(fig, ax, title, xlabel, ylabel, path):
    ax.set_title(title)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, borderaxespad=0.0)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=110)
        fig.savefig(pathlib.Path(path).with_suffix(".svg"))
    plt.close(fig)  # out of pyplot's registry (no leak over many figures); the Figure stays usable
    return fig


def time_response(results: dict, path=None, *, figure: str = "Fig. 2", road: str = "sine",
                  span_s: tuple[float, float] = (0.0, float("inf")), paper_rms: dict | None = None):
    """Body acceleration z̈1 [m/s²] against time [s] for each run in `results` ({label: RunResult}):
    at every physics step where the run traced them (Trajectory.physics: what the rig did between
    the controller's samples), else at the samples every Δt (a 4 Hz peak through 25 points a
    period); the title says which. paper_rms: {label: the paper's RMS}, a dotted ±RMS line in the run's colour."""
    fig, ax = plt.subplots(figsize=(9, 3.6))
    styles = _styles(list(results))
    steps = set()
    for method, result in results.items():
        trace = result.trajectory.physics
        every = "every physics step, h" if trace is not None else "every sample, Δt"
        trace = trace if trace is not None else result.trajectory.columns
        if len(trace["time_s"]) > 1:  # a run that failed at its first sample has no step to tell
            steps.add(f"{every} = {1e3 * (trace['time_s'][1] - trace['time_s'][0]):.3g} ms")
        keep = (trace["time_s"] >= span_s[0]) & (trace["time_s"] <= span_s[1])
        ax.plot(trace["time_s"][keep], trace["acc_z1_m_per_s2"][keep], lw=1.0, **styles[method])
    for method, value in (paper_rms or {}).items():
        if method in styles:
            for sign in (1, -1):
                ax.axhline(sign * value, color=styles[method]["color"], ls=":", lw=0.9,
                           label=f"Paper RMS of {method}: ±{value:g} m/s²" if sign > 0 else None)
    return _finish(fig, ax, f"{figure}: time response of body acceleration z̈1 ({road} road)",
                   f"time t [s] (z̈1 at {'; '.join(sorted(steps))})", "z̈1 [m/s²]", path)


def spectral_density(results: dict, path=None, *, figure: str = "Fig. 3", road: str = "sine", max_hz: float = 20.0):
    """Welch spectral density Φ of z̈1 [(m/s²)²/Hz] for each run in `results` ({label: RunResult})."""
    fig, ax = plt.subplots(figsize=(9, 3.6))
    styles = _styles(list(results))
    for method, result in results.items():
        if not len(result.psd):  # diverged: no spectrum
            continue
        freq, psd = result.psd
        keep = (freq > 0) & (freq <= max_hz)
        ax.semilogy(freq[keep], psd[keep], lw=1.2, **styles[method])
    return _finish(fig, ax, f"{figure}: spectral density Φ of body acceleration ({road} road)", "frequency [Hz]",
            "Φ [(m/s²)²/Hz]", path)


def road_estimate(result, path=None, *, figure: str = "Fig. 4", road: str = "sine",
                  span_s: tuple[float, float] = (0.0, float("inf"))):
    """The road w against the observer's estimate ŵ [mm] of one run with the observer (Method A)."""
    c = result.trajectory.columns
    keep = (c["time_s"] >= span_s[0]) & (c["time_s"] <= span_s[1])
    fig, ax = plt.subplots(figsize=(8, 3.6))
    ax.plot(c["time_s"][keep], 1e3 * c["road_w_m"][keep], "k-", lw=1.2, label="exact w")
    ax.plot(c["time_s"][keep], 1e3 * c["w_hat_m"][keep], "k--", lw=1.2, label="estimated ŵ (observer, eq. 21-22)")
    return _finish(fig, ax, f"{figure}: estimation of the {road} road w (Method A)", "time t [s]", "w [mm]", path)
