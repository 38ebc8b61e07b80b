"""The paper's Figures 2-7 (matplotlib, Agg backend: no display needed). Each function returns
its `matplotlib.figure.Figure` and, given a path, also saves it there as PNG with an SVG beside
it (the same name). Legends sit outside the axes, off the data.

  Fig. 2 / 5: time response of body acceleration z̈1, A against B against C (sine / random road)
  Fig. 3 / 6: spectral density Φ of z̈1 (Welch, one-sided, (m/s²)²/Hz)
  Fig. 4 / 7: the road w against the observer's estimate ŵ (Method A)

Each takes the runs as `qcsim.api.Result`s (what qcsim.run and qcsim.run_batch return) or as the
internal `qcsim.sim.results.RunResult`s, and titles them with the road they ran on, its kind
and settings from the runs' own configs (road_label); a run that diverged says so in the legend.
"""

from __future__ import annotations

import pathlib

from matplotlib.figure import Figure

from qcsim.controllers.methods import METHODS  # noqa: E402

# The paper's methods' colours and legends are qcsim.controllers.methods' (the recordings use the same).
COLORS = {letter: m.color for letter, m in METHODS.items()}
NAMES = {letter: m.legend for letter, m in METHODS.items()}
OTHER_COLORS = ("#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#17becf", "#bcbd22")  # users' controllers


def new_figure(**kwargs) -> Figure:
    """A matplotlib Figure outside pyplot (`Figure(**kwargs)`): saved with the renderer its file
    suffix names, so qcsim never selects a backend (importing or drawing leaves the process's own
    alone) and keeps no figure in pyplot's registry (no leak over many figures)."""
    return Figure(**kwargs)


def style(label: str, order: int = 0) -> dict:
    """Line colour and legend text of a method letter, or of a user's controller (its label)."""
    return {"color": COLORS.get(label, OTHER_COLORS[order % len(OTHER_COLORS)]), "label": NAMES.get(label, label)}


def _styles(labels):
    others = [m for m in labels if m not in COLORS]
    return {m: style(m, others.index(m) if m in others else 0) for m in labels}


def _run(result):
    """The RunResult behind a qcsim.api.Result (its documented `.run`), or `result` if it is one."""
    return getattr(result, "run", result)


def road_label(config) -> str:
    """A run's road in words with the settings that shape it, from its RunConfig (the road's `label`)."""
    return config.make_road().label()


def _roads(runs: dict, road: str | None) -> tuple[str, dict]:
    """(the title's road words, {label: legend suffix}) of {label: RunResult}: one road for all
    goes in the title, several go in the legend. `road`, if given (the earlier keyword), must be
    the kind of every run's road: a label the runs contradict is refused, not drawn."""
    from qcsim.errors import QcsimInputError

    kinds = {r.config.make_road().kind for r in runs.values()}
    if road is not None and kinds != {road}:
        raise QcsimInputError("road", road, f"the kind of the runs' road ({', '.join(sorted(kinds))}), or leave it out")
    labels = {m: road_label(r.config) for m, r in runs.items()}
    if len(set(labels.values())) <= 1:
        return next(iter(labels.values()), "no road"), {m: "" for m in runs}
    return "several roads", {m: f" ({text})" for m, text in labels.items()}


def _diverged(run) -> str:
    t = run.trajectory
    return f" (diverged at {t.diverged_at_s:.3g} s)" if t.diverged else ""


def _finish(fig, ax, title, xlabel, ylabel, path):
    ax.set_title(title)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, borderaxespad=0.0)
    fig.tight_layout()
    if path is not None:
        save(fig, path)
    return fig


# Each figure's files: PATH (a PNG at this resolution, or what its suffix names) and an SVG beside it.
DPI = 110


def save(fig, path) -> None:
    """fig as PATH (DPI) and as PATH with the suffix .svg."""
    fig.savefig(path, dpi=DPI)
    fig.savefig(pathlib.Path(path).with_suffix(".svg"))


def rendered(fig, name: str) -> dict:
    """{file name: bytes} of the files `save(fig, name)` writes (a .png name), written by the caller."""
    import io

    files = {}
    for path, options in ((pathlib.PurePath(name), {"dpi": DPI}), (pathlib.PurePath(name).with_suffix(".svg"), {})):
        buffer = io.BytesIO()
        fig.savefig(buffer, format=path.suffix[1:], **options)
        files[path.name] = buffer.getvalue()
    return files


def time_response(results: dict, path=None, *, figure: str = "Fig. 2", road: str | None = None,
                  span_s: tuple[float, float] = (0.0, float("inf")), paper_rms: dict | None = None):
    """Body acceleration z̈1 [m/s²] against time [s] for each run in `results` ({label: Result or
    RunResult}): at every physics step where the run traced them (Trajectory.physics: what the rig
    did between the controller's samples), else at the samples every Δt (a 4 Hz peak through 25
    points a period); the title says which, and the road (module docstring). paper_rms: {label:
    the paper's RMS}, a dotted ±RMS line in the run's colour."""
    runs = {m: _run(r) for m, r in results.items()}
    roads, suffix = _roads(runs, road)
    fig = new_figure(figsize=(9, 3.6))
    ax = fig.subplots()
    styles = _styles(list(runs))
    steps = set()
    for method, run in runs.items():
        trace = run.trajectory.physics
        every = "every physics step, h" if trace is not None else "every sample, Δt"
        trace = trace if trace is not None else run.trajectory.columns
        if len(trace["time_s"]) > 1:  # a run that failed at its first sample has no step to tell
            steps.add(f"{every} = {1e3 * (trace['time_s'][1] - trace['time_s'][0]):.3g} ms")
        keep = (trace["time_s"] >= span_s[0]) & (trace["time_s"] <= span_s[1])
        st = styles[method]
        ax.plot(trace["time_s"][keep], trace["acc_z1_m_per_s2"][keep], lw=1.0, color=st["color"],
                label=st["label"] + suffix[method] + _diverged(run))
    for method, value in (paper_rms or {}).items():
        if method in styles:
            for sign in (1, -1):
                ax.axhline(sign * value, color=styles[method]["color"], ls=":", lw=0.9,
                           label=f"Paper RMS of {method}: ±{value:g} m/s²" if sign > 0 else None)
    return _finish(fig, ax, f"{figure}: time response of body acceleration z̈1 ({roads})",
                   f"time t [s] (z̈1 at {'; '.join(sorted(steps))})", "z̈1 [m/s²]", path)


def spectral_density(results: dict, path=None, *, figure: str = "Fig. 3", road: str | None = None,
                     max_hz: float = 20.0):
    """Welch spectral density Φ of z̈1 [(m/s²)²/Hz] for each run in `results` ({label: Result or
    RunResult}); a diverged run has no spectrum and says so in the legend."""
    runs = {m: _run(r) for m, r in results.items()}
    roads, suffix = _roads(runs, road)
    fig = new_figure(figsize=(9, 3.6))
    ax = fig.subplots()
    styles = _styles(list(runs))
    for method, run in runs.items():
        st = styles[method]
        if not len(run.psd):  # diverged: no spectrum, but a legend entry that says why
            ax.plot([], [], lw=1.2, color=st["color"], label=st["label"] + suffix[method] + _diverged(run)
                    + ": no spectrum")  # plot, not semilogy: a log axis with no data warns
            continue
        freq, psd = run.psd
        keep = (freq > 0) & (freq <= max_hz)
        ax.semilogy(freq[keep], psd[keep], lw=1.2, color=st["color"], label=st["label"] + suffix[method])
    return _finish(fig, ax, f"{figure}: spectral density Φ of body acceleration ({roads})", "frequency [Hz]",
                   "Φ [(m/s²)²/Hz]", path)


def road_estimate(result, path=None, *, figure: str = "Fig. 4", road: str | None = None,
                  span_s: tuple[float, float] = (0.0, float("inf"))):
    """The road w against the observer's estimate ŵ [mm] of one run with the observer (Method A),
    a Result or a RunResult."""
    run = _run(result)
    roads, _ = _roads({run.config.label: run}, road)
    c = run.trajectory.columns
    if "w_hat_m" not in c:
        from qcsim.errors import QcsimInputError

        raise QcsimInputError("result", run.config.label, "a run whose controller estimates the road (w_hat_m: "
                                                          "Method A, or a controller with that signal)")
    keep = (c["time_s"] >= span_s[0]) & (c["time_s"] <= span_s[1])
    fig = new_figure(figsize=(8, 3.6))
    ax = fig.subplots()
    ax.plot(c["time_s"][keep], 1e3 * c["road_w_m"][keep], "k-", lw=1.2, label="exact w")
    ax.plot(c["time_s"][keep], 1e3 * c["w_hat_m"][keep], "k--", lw=1.2,
            label="estimated ŵ (observer, eq. 21-22)" + _diverged(run))
    return _finish(fig, ax, f"{figure}: estimation of the road w, Method {run.config.label} ({roads})", "time t [s]",
                   "w [mm]", path)
