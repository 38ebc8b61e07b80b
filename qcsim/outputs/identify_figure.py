"""The figure of `qcsim identify` (identify.png): each measured signal against the fitted rig's."""

from __future__ import annotations

from qcsim.outputs.figures import new_figure


def plot_fit(time_s, measured: dict, fitted, estimates: dict, path=None):
    """One panel per signal of `measured` ({name: (n,) values at `time_s`}), the measured line
    black, the fitted rig's (`fitted`, one (n,) row per signal, in that order) dashed red; the
    title lists `estimates` ({parameter: value, or None where it is not identifiable}). Saved to
    `path` (PNG) if given; returns the matplotlib Figure."""
    names = list(measured)
    fig = new_figure(figsize=(8, 2.2 * len(names)))
    axes = fig.subplots(len(names), 1, sharex=True, squeeze=False)
    for ax, name, line in zip(axes[:, 0], names, fitted, strict=True):
        ax.plot(time_s, measured[name], "k-", lw=0.8, label="measured")
        ax.plot(time_s, line, "r--", lw=0.8, label="fitted")
        ax.set_ylabel(name)
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    axes[0, 0].set_title("qcsim identify: " + ", ".join(
        f"{n} = {'not identifiable' if v is None else format(v, '.4g')}" for n, v in estimates.items()))
    axes[-1, 0].set_xlabel("time [s]")
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=110)
    return fig
