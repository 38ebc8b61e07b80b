"""`qcsim frequency-response`: transmissibility from the road w to the body acceleration z̈1, the
suspension travel z1 − z2 and the tyre deflection (the `tire_m` signal), per metre of road.

Two sources:
  * model: the sampled, delayed closed loop as a linear map over one period (the 3-DOF rig without
    the bump springs, held over Δt; the observer of eq. 21-22, the predictor of eq. 26/27, the
    delay line of eq. 23), for C (no control) and B (eq. 9). With the road w = e^{jωt} the
    plant gains G(ω) = (jωI − A)⁻¹(e^{jωΔt}I − e^{AΔt}) b_w over each period, so the loop's state
    at the sampling instants is Z e^{jωkΔt}, Z = (e^{jωΔt}I − M)⁻¹ E(ω), and every sampled
    output is exactly Y e^{jωkΔt}: the response the engine's samples show, aliases and all.
  * engine: stepped sines on the MuJoCo rig, every frequency and method one rig of one batch, the
    gain and phase fitted (least squares on sin and cos) over the last ENGINE_FIT_S of each run.
    For A and D (nonlinear laws) this is their describing-function response at that amplitude.
The sliding modes have no linear model; D's linear part (qcsim.closed_loop_model has it) is not the
loop D runs, so the model covers C, B and any plug-in controller that declares linear_form(). The loops are
qcsim.sim.linear's (qcsim.closed_loop_model), and the margins of each loop cut at the actuator's
input (qcsim.sim.linear.margins) are reported beside.
"""

from __future__ import annotations

import numpy as np

from qcsim.controllers.lq import zoh

OUTPUTS = ("acc_z1", "susp", "tire")
UNITS = {"acc_z1": "(m/s²)/m", "susp": "m/m", "tire": "m/m"}
COLUMNS = {"acc_z1": "acc_z1_m_per_s2", "susp": "susp_m", "tire": "tire_m"}
FREQUENCIES_HZ = (0.5, 0.7, 1.0, 1.4, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0, 12.0, 14.0, 17.0, 20.0)
ENGINE_AMPLITUDE_M = 1e-4  # below the bump-spring gap at every frequency (the linear range)
# The stepped sines' length and the seconds at its end the gains are fitted over (settled after the
# 2 s fade-in and the loop's transients): the defaults of `engine_duration_s` and `engine_fit_s`.
ENGINE_DURATION_S = 24.0
ENGINE_FIT_S = 8.0
MODEL_METHODS = ("B", "C")
CURVE_HZ = np.geomspace(0.5, 20.0, 240)  # the model's curves in figures


def _sampled_loop(params, config):
    """The sampled loop of `config`'s method (B or C) on the 3-DOF rig `params`
    (qcsim.sim.linear.sampled_loop: the model of qcsim.closed_loop_model)."""
    from qcsim.sim.linear import sampled_loop

    return sampled_loop(config, 3, params)


NO_MODEL_SLIDING = ("a sliding mode switches: no linear model (the engine's gains are its describing-function "
                    "response at this amplitude)")
NO_MODEL_PLUGIN = "not linear: a plug-in declares linear_form() to have a model and margins (the engine's gains only)"


def _model_loop(config):
    """The sampled loop frequency-response models `config`'s method with: B and C (MODEL_METHODS),
    and a plug-in controller that declares linear_form(); None for the others (A and D switch, a
    plug-in without linear_form)."""
    from qcsim.controllers.methods import METHODS
    from qcsim.errors import QcsimInputError

    if config.method in MODEL_METHODS:
        return _sampled_loop(config.rig, config)
    if config.method in METHODS:
        return None
    try:
        return _sampled_loop(config.rig, config)
    except QcsimInputError as e:
        if "a linear method" in str(e):  # no linear_form: no model, as for A and D
            return None
        raise


def spectral_radius(params, config) -> float:
    """The largest |eigenvalue| of the sampled loop's map over one period: below 1 the loop settles
    and its model response is the steady state; at or above 1 there is no steady state to show."""
    return _sampled_loop(params, config).spectral_radius


def model_response(params, config, frequencies_hz, loop=None) -> dict:
    """{output: (n,) complex gain per metre of road} of the linear sampled loop of `config`'s method
    (B or C) on the 3-DOF rig `params` (module docstring). NaN if that loop is unstable
    (spectral_radius >= 1): a linear solve would still give numbers, but no run settles to them.
    loop: that SampledLoop, if already built.

    The loop's matrices are those of qcsim.closed_loop_model (M, and the outputs' C at the sampling
    instants); only the road's column differs: the model's StateSpace holds w over each period,
    while here the road is the sine itself, E(ω) its exact effect over one period."""
    loop = _sampled_loop(params, config) if loop is None else loop
    A, b_u, M = loop.A_p, loop.b_u, loop.M
    dt = params.control_period_s
    n_p = len(A)
    n = len(M)
    if loop.spectral_radius >= 1.0:
        return {k: np.full(len(frequencies_hz), np.nan + 0j) for k in OUTPUTS}
    Phi, _ = zoh(A, b_u[:, None], dt)
    C, names = loop.outputs(params)
    rows = {k: C[names.index(COLUMNS[k])] for k in OUTPUTS}
    result = {k: np.empty(len(frequencies_hz), dtype=complex) for k in OUTPUTS}
    for i, f in enumerate(frequencies_hz):
        jw = 2j * np.pi * f
        z_of = np.exp(jw * dt)
        G = np.linalg.solve(jw * np.eye(n_p) - A, (z_of * np.eye(n_p) - Phi) @ loop.b_w)
        E = loop.road.astype(complex)  # what the controller reads of w[k] itself (the true road's observer)
        E[:n_p] = G
        Z = np.linalg.solve(z_of * np.eye(n) - M, E)
        for k in OUTPUTS:
            result[k][i] = rows[k] @ Z
    return result


def _phasor(t, x, frequency_hz):
    omega = 2 * np.pi * frequency_hz
    basis = np.column_stack([np.sin(omega * t), np.cos(omega * t)])
    (s, c), *_ = np.linalg.lstsq(basis, x, rcond=None)
    return s + 1j * c  # the complex amplitude against w = sin(ωt)


def _frequency_rule(nyquist_hz: float) -> str:
    return f"frequencies in hertz, each > 0 and below the controller's Nyquist frequency {nyquist_hz:g} Hz, none twice"


def parse_frequencies(text: str, nyquist_hz: float) -> tuple:
    """`--frequencies`: comma-separated plain decimal numbers (qcsim.rig.csv_input), then
    check_frequencies. Anything else, an empty item or '' included, is a QcsimInputError."""
    from qcsim.errors import QcsimInputError
    from qcsim.rig.csv_input import parse_number

    items = text.split(",")
    values = [parse_number(item) for item in items]
    for item, value in zip(items, values, strict=True):
        if value is None:
            problem = "an empty item" if not item.strip() else f"{item.strip()!r} is not a plain decimal number"
            raise QcsimInputError("--frequencies", text, f"{_frequency_rule(nyquist_hz)}, comma-separated ({problem})")
    return check_frequencies(values, nyquist_hz, name="--frequencies", shown=text)


def check_frequencies(values, nyquist_hz: float, *, name: str = "frequencies_hz", shown=None) -> tuple:
    """Stepped-sine frequencies: at least one, each a finite number > 0 and below `nyquist_hz`, none
    twice; returned in increasing order (the rows of the outputs)."""
    from qcsim.errors import QcsimInputError, require_finite

    shown = values if shown is None else shown
    rule = _frequency_rule(nyquist_hz)
    if isinstance(values, (str, bytes)) or not hasattr(values, "__len__") or not len(values):
        raise QcsimInputError(name, shown, f"{rule} (at least one)")
    for value in values:
        try:
            require_finite(name, value, f"{rule} ({value!r} is not)", lambda v: 0 < v < nyquist_hz)
        except QcsimInputError:
            if shown is values:
                raise
            raise QcsimInputError(name, shown, f"{rule} ({value:g} Hz is not)") from None
    repeated = sorted({float(v) for v in values if list(values).count(v) > 1})
    if repeated:
        raise QcsimInputError(name, shown, f"{rule} ({', '.join(f'{v:g}' for v in repeated)} Hz twice)")
    return tuple(sorted(float(v) for v in values))


def engine_configs(base_tables: dict, frequencies_hz, amplitude_m: float = ENGINE_AMPLITUDE_M, *,
                   duration_s: float = ENGINE_DURATION_S, fit_s: float = ENGINE_FIT_S):
    """One stepped-sine config per frequency, `duration_s` long with its metrics window (and the
    gains' fit, engine_response) over the last `fit_s` (the tables of `base_tables` otherwise)."""
    from qcsim.sim.config import build_config, side_by_side

    base_tables = side_by_side(base_tables)  # a plug-in's [controller] options are not a paper method's
    return [build_config({**base_tables, "run": {**base_tables.get("run", {}), "duration_s": duration_s,
                                                 "transient_s": duration_s - fit_s},
                          "road": {"kind": "sine", "amplitude_m": amplitude_m, "frequency_hz": float(f),
                                   "fade_in_s": 2.0}})
            for f in frequencies_hz]


def engine_divergences(results, frequencies_hz) -> list[dict]:
    """The stepped-sine runs that diverged: [{"frequency_hz", "diverged_at_s", "reason"}]."""
    return [{"frequency_hz": float(f), "diverged_at_s": r.trajectory.diverged_at_s,
             "reason": r.trajectory.diverged_reason}
            for f, r in zip(frequencies_hz, results, strict=True) if r.trajectory.diverged]


def engine_response(results, frequencies_hz, amplitude_m: float = ENGINE_AMPLITUDE_M) -> dict:
    """{output: complex gain per metre} fitted from the stepped-sine runs over each run's metrics
    window, its last `fit_s` (engine_configs), NaN where one diverged (engine_divergences says
    where, when and why)."""
    out = {k: np.full(len(frequencies_hz), np.nan + 0j) for k in OUTPUTS}
    for i, (f, r) in enumerate(zip(frequencies_hz, results, strict=True)):
        if r.trajectory.diverged:
            continue
        c = r.trajectory.columns
        keep = c["time_s"] >= r.config.transient_s - 1e-9
        for k in OUTPUTS:
            out[k][i] = _phasor(c["time_s"][keep], c[COLUMNS[k]][keep], f) / amplitude_m
    return out


def frequency_response(methods, *, base_tables=None, frequencies_hz=FREQUENCIES_HZ,
                       amplitude_m: float = ENGINE_AMPLITUDE_M, nthread: int = 2,
                       engine_duration_s: float | None = None, engine_fit_s: float | None = None,
                       progress=None) -> dict:
    """{"frequencies_hz", "engine": {label: {output: gains}}, "model": {label: ...}, "diverged":
    {label: engine_divergences}, "unstable_model": {label: spectral radius}} for `methods` (letters
    or controller SPECs): every method × frequency one rig of one batch. `frequencies_hz` are
    checked (check_frequencies) and run in increasing order, as doc["frequencies_hz"] lists them.

    engine_duration_s, engine_fit_s: each stepped sine's length and the seconds at its end its gains
    are fitted over (engine_configs; checked as a run's duration_s and transient_s are). None:
    ENGINE_DURATION_S and ENGINE_FIT_S (the command line's --sine-duration and --fit-window).

    progress: a tqdm bar advanced by one per stepped sine; with one the methods run one batch each
    (the same bits: a batch's rigs are its single runs), so that the bar moves as each ends.
    doc["no_model"]: {label: why it has no model curve and no margins}.
    doc["margins"]: {label: qcsim.sim.linear.margins} of each modelled method's loop cut at the
    actuator's input (None for C: no loop)."""
    from qcsim.sim.batch import run_batch
    from qcsim.sim.linear import margins

    sines = {"duration_s": ENGINE_DURATION_S if engine_duration_s is None else engine_duration_s,
             "fit_s": ENGINE_FIT_S if engine_fit_s is None else engine_fit_s}
    base_tables = base_tables or {}
    configs, owners = [], []
    for method in methods:
        tables = {**base_tables, "run": {**base_tables.get("run", {}), "method": method}}
        mine = engine_configs(tables, FREQUENCIES_HZ[:1], amplitude_m, **sines)  # its settings checked
        frequencies_hz = check_frequencies(frequencies_hz, 0.5 / mine[0].rig.control_period_s)
        mine = engine_configs(tables, frequencies_hz, amplitude_m, **sines)
        configs += mine
        owners.append((mine[0].label, mine[0]))
    n = len(frequencies_hz)
    if progress is None:
        results = run_batch(configs, nthread=nthread)
    else:
        results = []
        for j in range(len(owners)):
            results += run_batch(configs[j * n:(j + 1) * n], nthread=nthread)
            progress.update(n)
    doc = {"frequencies_hz": list(map(float, frequencies_hz)), "amplitude_m": amplitude_m, "engine": {}, "model": {},
           "curves": {}, "diverged": {}, "unstable_model": {}, "margins": {}, "no_model": {}}
    for j, (label, config) in enumerate(owners):
        mine = results[j * n:(j + 1) * n]
        doc["engine"][label] = engine_response(mine, frequencies_hz, amplitude_m)
        doc["diverged"][label] = engine_divergences(mine, frequencies_hz)
        loop = _model_loop(config)
        if loop is None:  # said, not only left out: a user asked for its curves and margins
            doc["no_model"][label] = NO_MODEL_SLIDING if config.method in ("A", "D") else NO_MODEL_PLUGIN
        else:
            if loop.spectral_radius >= 1.0:
                doc["unstable_model"][label] = loop.spectral_radius
            doc["model"][label] = model_response(config.rig, config, frequencies_hz, loop)
            doc["curves"][label] = model_response(config.rig, config, CURVE_HZ, loop)
            doc["margins"][label] = margins(loop)
    return doc


def agreement(doc: dict) -> dict:
    """{method: {output: {"gain_rel": max |engine/model| − 1, "phase_deg": max phase difference}}} over
    the stepped-sine frequencies where both sources have a number (not a diverged run, not an
    unstable loop), for each method with both sources (B and C) at one such frequency at least."""
    out = {}
    for method, model in doc["model"].items():
        both = np.isfinite(doc["engine"][method]["acc_z1"]) & np.isfinite(model["acc_z1"])
        if not both.any():
            continue
        out[method] = {}
        for y in OUTPUTS:
            ratio = doc["engine"][method][y][both] / model[y][both]
            out[method][y] = {"gain_rel": float(np.max(np.abs(np.abs(ratio) - 1))),
                              "phase_deg": float(np.max(np.abs(np.degrees(np.angle(ratio)))))}
    return out


def model_curves(configs) -> dict:
    """A document with the model's curves only (no runs), for configs of methods B and C."""
    return {"frequencies_hz": [], "amplitude_m": None, "engine": {}, "model": {}, "diverged": {}, "unstable_model": {},
            "margins": {},
            "curves": {c.label: model_response(c.rig, c, CURVE_HZ) for c in configs if c.method in MODEL_METHODS}}


def _cells(doc: dict, source: str, method: str, output: str, i: int) -> list:
    """The gain and phase cells of one CSV row: numbers; `diverged` where that engine run diverged,
    `unstable` where the model's loop is; empty where the method has no such source."""
    h = doc[source].get(method, {}).get(output)
    if h is None:
        return ["", ""]
    if source == "engine" and doc["frequencies_hz"][i] in {d["frequency_hz"]
                                                            for d in doc.get("diverged", {}).get(method, [])}:
        return ["diverged", "diverged"]
    if source == "model" and method in doc.get("unstable_model", {}):
        return ["unstable", "unstable"]
    if not np.isfinite(h[i]):
        return ["", ""]
    return [abs(h[i]), float(np.degrees(np.angle(h[i])))]


def write_outputs(folder, doc: dict, figure: str = "frequency_response.png") -> None:
    """frequency_response.csv (a `source` column: model or engine; `diverged` or `unstable` in the
    cells of a diverged run or an unstable model, never NaN) and .json (the same as null, and lists
    of the divergences and unstable models), and the figure (PNG and SVG)."""
    import csv

    from qcsim.outputs.folders import write_json

    f = doc["frequencies_hz"]
    labels = list(doc["engine"])
    header = ["frequency_Hz", "source"] + [f"{m}_{y}_{part}" for m in labels for y in OUTPUTS
                                           for part in ("gain", "phase_deg")]
    with open(folder / "frequency_response.csv", "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(header)
        for source in ("model", "engine"):
            for i, freq in enumerate(f):
                row = [freq, source]
                for m in labels:
                    for y in OUTPUTS:
                        row += _cells(doc, source, m, y, i)
                writer.writerow(row)
    write_json(folder / "frequency_response.json", as_document(doc))
    plot(doc, folder / figure)


def _phase_deg(h) -> np.ndarray:
    """Phase in degrees, unwrapped along frequency (NaN kept where there is no number)."""
    h = np.asarray(h)
    out = np.full(len(h), np.nan)
    ok = np.isfinite(h)
    if ok.any():
        out[ok] = np.degrees(np.unwrap(np.angle(h[ok])))
    return out


def plot(doc: dict, path=None):
    """Gain per metre of road (top row) and phase against the road (bottom row) against frequency,
    one column per output; model lines, engine markers. The engine's phases are unwrapped onto the
    model's branch where there is one (the same angle, shifted by whole turns)."""
    from qcsim.outputs.figures import _styles, new_figure, save

    f = np.array(doc["frequencies_hz"])
    styles = _styles(list(dict.fromkeys([*doc["engine"], *doc["curves"]])))
    fig = new_figure(figsize=(13, 6.4))
    axes = fig.subplots(2, len(OUTPUTS), sharex="col")
    unstable, diverged = doc.get("unstable_model", {}), doc.get("diverged", {})
    for ax, ph, y in zip(axes[0], axes[1], OUTPUTS, strict=True):
        for m, st in styles.items():
            curve = None
            if m in doc["curves"]:
                note = f": unstable loop, spectral radius {unstable[m]:.4g}" if m in unstable else ""
                ax.loglog(CURVE_HZ, np.abs(doc["curves"][m][y]), "-", color=st["color"], lw=1.2,
                          label=f"{st['label']} (model{note})")
                curve = _phase_deg(doc["curves"][m][y])
                ph.semilogx(CURVE_HZ, curve, "-", color=st["color"], lw=1.2)
            if m in doc["engine"]:
                lost = ", ".join(f"{d['frequency_hz']:g}" for d in diverged.get(m, []))
                note = f"; diverged at {lost} Hz" if lost else ""
                h = doc["engine"][m][y]
                ax.loglog(f, np.abs(h), "o", color=st["color"], ms=3.5, label=f"{st['label']} (engine{note})")
                phase = np.degrees(np.angle(h))
                if curve is not None and np.isfinite(curve).any():  # onto the model's branch
                    ref = np.interp(f, CURVE_HZ, curve)
                    phase = phase + 360.0 * np.round((ref - phase) / 360.0)
                else:
                    phase = _phase_deg(h)
                ph.semilogx(f, phase, "o", color=st["color"], ms=3.5)
        ax.set(title=f"road → {y}", ylabel=f"gain [{UNITS[y]}]")
        ph.set(xlabel="frequency [Hz]", ylabel="phase [°]")
        for a in (ax, ph):
            a.grid(True, which="both", alpha=0.3)
    axes[0, -1].legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=7)
    engine = f", road amplitude {1e3 * doc['amplitude_m']:g} mm (engine)" if doc["engine"] else ""
    fig.suptitle(f"Transmissibility: the sampled, delayed linear loop (model){engine}")
    fig.tight_layout()
    if path is not None:
        save(fig, path)
    return fig


def as_document(doc: dict) -> dict:
    """frequency_response.json: gains and phases (degrees) as numbers, NaN as null; `diverged`:
    {method: [{frequency_hz, diverged_at_s, reason}]}, `unstable_model`: {method: spectral radius},
    `margins`: {method: gain and phase margins of the loop cut at the actuator's input, or null}
    (qcsim.sim.linear.margins: gain_margin, gain_margin_dB, phase_margin_deg, phase_crossover_hz,
    gain_crossover_hz; null where a margin is not defined), `no_model`: {method: why it has no model
    curve and no margins} (A, D and plug-ins without linear_form())."""
    def parts(h):
        return {"gain": [None if not np.isfinite(v) else float(abs(v)) for v in h],
                "phase_deg": [None if not np.isfinite(v) else float(np.degrees(np.angle(v))) for v in h]}

    return {"frequencies_hz": doc["frequencies_hz"], "amplitude_m": doc["amplitude_m"],
            **{source: {m: {y: parts(h) for y, h in outputs.items()} for m, outputs in doc[source].items()}
               for source in ("engine", "model")},
            "diverged": doc.get("diverged", {}), "unstable_model": doc.get("unstable_model", {}),
            "margins": doc.get("margins", {}), "no_model": doc.get("no_model", {})}
