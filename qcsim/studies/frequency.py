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
The sliding modes have no linear model; D's linear part alone is not a loop that runs, so the
model covers C and B.
"""

from __future__ import annotations

import numpy as np

from qcsim.controllers.lq import zoh
from qcsim.controllers.stability import closed_loop
from qcsim.rig.equations import linear_3dof_matrices

OUTPUTS = ("acc_z1", "susp", "tire")
UNITS = {"acc_z1": "(m/s²)/m", "susp": "m/m", "tire": "m/m"}
COLUMNS = {"acc_z1": "acc_z1_m_per_s2", "susp": "susp_m", "tire": "tire_m"}
FREQUENCIES_HZ = (0.5, 0.7, 1.0, 1.4, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0, 12.0, 14.0, 17.0, 20.0)
ENGINE_AMPLITUDE_M = 1e-4  # below the bump-spring gap at every frequency (the linear range)
ENGINE_DURATION_S = 24.0
ENGINE_FIT_S = 8.0  # the last seconds of each run: settled after the 2 s fade-in and the loop's transients
MODEL_METHODS = ("B", "C")
CURVE_HZ = np.geomspace(0.5, 20.0, 240)  # the model's curves in figures


def model_response(params, config, frequencies_hz) -> dict:
    """{output: (n,) complex gain per metre of road} of the linear sampled loop of `config`'s method
    (B or C) on the 3-DOF rig `params` (module docstring)."""
    from qcsim.sim.experiments import plant_description, solve_design

    A, b, C = linear_3dof_matrices(params)
    b_w = np.zeros(len(A))
    b_w[4] = params.K_support_N_per_m / params.m3_kg  # f_e = K·w on m3
    ratio = params.tire_deflection_ratio
    dt = params.control_period_s
    Phi, _ = zoh(A, b[:, None], dt)
    n_p = len(A)
    if config.method == "B":  # the loop with the road at zero; the road enters through E below
        description = plant_description(params, config.control.design_weights)
        g = solve_design(description, config.control.design).g
        st = config.control.settings
        M, applied_row = closed_loop(A, b, C, description, g, T=st.T, predictor=st.predictor, observer="on")
    else:  # passive: the plant alone
        M, applied_row = Phi, np.zeros(n_p)
    n = len(M)
    result = {k: np.empty(len(frequencies_hz), dtype=complex) for k in OUTPUTS}
    for i, f in enumerate(frequencies_hz):
        jw = 2j * np.pi * f
        z_of = np.exp(jw * dt)
        G = np.linalg.solve(jw * np.eye(n_p) - A, (z_of * np.eye(n_p) - Phi) @ b_w)
        E = np.zeros(n, dtype=complex)
        E[:n_p] = G
        Z = np.linalg.solve(z_of * np.eye(n) - M, E)
        x_p = Z[:n_p]
        applied = applied_row @ Z
        result["acc_z1"][i] = A[0] @ x_p + b[0] * applied
        result["susp"][i] = x_p[1] - x_p[3]
        result["tire"][i] = ratio * (x_p[3] - x_p[5])
    return result


def _phasor(t, x, frequency_hz):
    omega = 2 * np.pi * frequency_hz
    basis = np.column_stack([np.sin(omega * t), np.cos(omega * t)])
    (s, c), *_ = np.linalg.lstsq(basis, x, rcond=None)
    return s + 1j * c  # the complex amplitude against w = sin(ωt)


def engine_configs(base_tables: dict, frequencies_hz, amplitude_m: float = ENGINE_AMPLITUDE_M):
    """One stepped-sine config per frequency (the tables of `base_tables` otherwise)."""
    from qcsim.sim.config import build_config

    return [build_config({**base_tables, "run": {**base_tables.get("run", {}), "duration_s": ENGINE_DURATION_S,
                                                 "transient_s": ENGINE_DURATION_S - ENGINE_FIT_S},
                          "road": {"kind": "sine", "amplitude_m": amplitude_m, "frequency_hz": float(f),
                                   "fade_in_s": 2.0}})
            for f in frequencies_hz]


def engine_response(results, frequencies_hz, amplitude_m: float = ENGINE_AMPLITUDE_M) -> dict:
    """{output: complex gain per metre} fitted from the stepped-sine runs (NaN where one diverged)."""
    out = {k: np.full(len(frequencies_hz), np.nan + 0j) for k in OUTPUTS}
    for i, (f, r) in enumerate(zip(frequencies_hz, results)):
        if r.trajectory.diverged:
            continue
        c = r.trajectory.columns
        keep = c["time_s"] >= ENGINE_DURATION_S - ENGINE_FIT_S - 1e-9
        for k in OUTPUTS:
            out[k][i] = _phasor(c["time_s"][keep], c[COLUMNS[k]][keep], f) / amplitude_m
    return out


def frequency_response(methods, *, base_tables=None, frequencies_hz=FREQUENCIES_HZ,
                       amplitude_m: float = ENGINE_AMPLITUDE_M, nthread: int = 2) -> dict:
    """{"frequencies_hz", "engine": {label: {output: gains}}, "model": {label: ...}} for `methods`
    (letters or controller SPECs): every method × frequency one rig of one batch."""
    from qcsim.sim.batch import run_batch

    base_tables = base_tables or {}
    configs, owners = [], []
    for method in methods:
        tables = {**base_tables, "run": {**base_tables.get("run", {}), "method": method}}
        mine = engine_configs(tables, frequencies_hz, amplitude_m)
        configs += mine
        owners.append((mine[0].label, mine[0]))
    results = run_batch(configs, nthread=nthread)
    n = len(frequencies_hz)
    doc = {"frequencies_hz": list(map(float, frequencies_hz)), "amplitude_m": amplitude_m, "engine": {}, "model": {},
           "curves": {}}
    for j, (label, config) in enumerate(owners):
        doc["engine"][label] = engine_response(results[j * n:(j + 1) * n], frequencies_hz, amplitude_m)
        if config.method in MODEL_METHODS:
            doc["model"][label] = model_response(config.rig, config, frequencies_hz)
            doc["curves"][label] = model_response(config.rig, config, CURVE_HZ)
    return doc


def agreement(doc: dict) -> dict:
    """{method: {output: {"gain_rel": max |engine/model| − 1, "phase_deg": max phase difference}}} over
    the stepped-sine frequencies, for each method with both sources (B and C)."""
    out = {}
    for method, model in doc["model"].items():
        out[method] = {}
        for y in OUTPUTS:
            ratio = doc["engine"][method][y] / model[y]
            out[method][y] = {"gain_rel": float(np.max(np.abs(np.abs(ratio) - 1))),
                              "phase_deg": float(np.max(np.abs(np.degrees(np.angle(ratio)))))}
    return out


def model_curves(configs) -> dict:
    """A document with the model's curves only (no runs), for configs of methods B and C."""
    return {"frequencies_hz": [], "amplitude_m": None, "engine": {}, "model": {},
            "curves": {c.label: model_response(c.rig, c, CURVE_HZ) for c in configs if c.method in MODEL_METHODS}}


def write_outputs(folder, doc: dict, figure: str = "frequency_response.png") -> None:
    """frequency_response.csv (a `source` column: model or engine) and .json, and the figure (PNG and SVG)."""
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
                        h = doc[source].get(m, {}).get(y)
                        row += ["", ""] if h is None or not np.isfinite(h[i]) else \
                            [abs(h[i]), float(np.degrees(np.angle(h[i])))]
                writer.writerow(row)
    write_json(folder / "frequency_response.json", as_document(doc))
    plot(doc, folder / figure)


def plot(doc: dict, path=None):
    """Gain per metre of road against frequency, one panel per output; model lines, engine markers."""
    import pathlib

    from qcsim.outputs.figures import _styles, plt

    f = np.array(doc["frequencies_hz"])
    styles = _styles(list(dict.fromkeys([*doc["engine"], *doc["curves"]])))
    fig, axes = plt.subplots(1, len(OUTPUTS), figsize=(13, 3.8))
    for ax, y in zip(axes, OUTPUTS):
        for m, st in styles.items():
            if m in doc["curves"]:
                ax.loglog(CURVE_HZ, np.abs(doc["curves"][m][y]), "-", color=st["color"], lw=1.2,
                          label=f"{st['label']} (model)")
            if m in doc["engine"]:
                ax.loglog(f, np.abs(doc["engine"][m][y]), "o", color=st["color"], ms=3.5, label=f"{st['label']} (engine)")
        ax.set(title=f"road → {y}", xlabel="frequency [Hz]", ylabel=f"gain [{UNITS[y]}]")
        ax.grid(True, which="both", alpha=0.3)
    axes[-1].legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=7)
    engine = f", road amplitude {1e3 * doc['amplitude_m']:g} mm (engine)" if doc["engine"] else ""
    fig.suptitle(f"Transmissibility: the sampled, delayed linear loop (model){engine}")
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=110)
        fig.savefig(pathlib.Path(path).with_suffix(".svg"))
    plt.close(fig)
    return fig


def as_document(doc: dict) -> dict:
    """frequency_response.json: gains and phases (degrees) as numbers, NaN as null."""
    def parts(h):
        return {"gain": [None if not np.isfinite(v) else float(abs(v)) for v in h],
                "phase_deg": [None if not np.isfinite(v) else float(np.degrees(np.angle(v))) for v in h]}

    return {"frequencies_hz": doc["frequencies_hz"], "amplitude_m": doc["amplitude_m"],
            **{source: {m: {y: parts(h) for y, h in outputs.items()} for m, outputs in doc[source].items()}
               for source in ("engine", "model")}}
