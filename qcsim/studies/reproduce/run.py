"""`qcsim reproduce`: the paper's Tables 1-2 and Figures 2-7 beside the paper's own, and a report.

What it runs, on the 3-DOF MuJoCo rig with the default settings (README, "Controllers"):
  1. Calibrates each road's amplitude (qcsim.studies.calibrate: passive acc RMS = the paper's, Assumed).
  2. Methods A, B, C, D on the 4 Hz sine and on the 5 Hz random road (seed 0).
  3. The printed LQ setting (r = 1e-8, both designs) for A and B: stable or diverged, and when.
  4. `qcsim tune` on the sine road: u_s*, ε and T beside the paper's.
The runs go in batches (qcsim.sim.batch, bit for bit the single runs): both roads' calibrations in
lockstep, then every method and printed variant in one batch, then each tuning generation.
Writes into DIR (atomically): table1_sine.{md,csv,json}, table2_random.{md,csv,json},
fig2-fig7 PNGs, reproduce.rrd (every run, a blueprint tab per road), summary.json, report.md.
Every number is labelled Paper, Sim or Assumed."""

from __future__ import annotations

import contextlib
import dataclasses
import os
import time

from tqdm import tqdm

from qcsim.outputs.terminal import show_progress

from qcsim.outputs import figures
from qcsim.lifetime import signals_held
from qcsim.outputs.folders import check_output_dir, output_dir, write_json
from qcsim.outputs.recording import Recording, record
from qcsim.sim.batch import run_batch
from qcsim.sim.config import METHODS, build_config, settings_tables
from qcsim.outputs.toml_writer import to_toml
from qcsim.studies.calibrate import AMPLITUDE_FIELD, calibrate_amplitudes
from qcsim.studies.reproduce.claims import observer_phase, verdicts
from qcsim.studies.reproduce.report import report_markdown
from qcsim.studies.reproduce.spec import NTHREAD, OUTPUT_NAMES, PRINTED_VARIANTS, ROADS, TRANSMISSIBILITY_FIGURE
from qcsim.studies.reproduce.tables import table_rows, write_tables
from qcsim.studies.tune import DURATION_S as TUNE_DURATION_S, TRANSIENT_S as TUNE_TRANSIENT_S
from qcsim.studies.tune import tune_observer, tune_sliding

# Each road's time-response figure (Fig. 2, Fig. 5): the last this many seconds of its run,
# drawn at every physics step.
FIGURE_SPAN_S = {"sine": 2.0, "random": 5.0}


def _tune_both(base, evals: int) -> dict:
    """Both of the paper's tunings (sliding mode, observer), one MuJoCo thread each."""
    return {"sliding": tune_sliding(base, max_evals=evals, nthread=1),
            "observer": tune_observer(base, max_evals=evals, nthread=1)}


@contextlib.contextmanager
def _side_process():
    """One worker process (forked where the system can: no second import of qcsim) for work that
    runs beside this process's; on Ctrl-C it is ended with it."""
    import concurrent.futures
    import multiprocessing

    from qcsim.lifetime import worker_started

    methods = multiprocessing.get_all_start_methods()
    context = multiprocessing.get_context("fork" if "fork" in methods else None)
    pool = concurrent.futures.ProcessPoolExecutor(max_workers=1, mp_context=context, initializer=worker_started,
                                                  initargs=(os.getpid(),))
    try:
        yield pool
    except BaseException:
        _end_side(pool)
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown()


def _end_side(pool) -> None:
    """End the side process at once (Ctrl-C, an error) and wait for it to be gone."""
    processes = list(getattr(pool, "_processes", {}).values())
    for process in processes:
        process.terminate()
    for process in processes:
        process.join(timeout=5.0)


def _progress(total, desc):
    return tqdm(total=total, desc=desc, disable=not show_progress(), leave=False)


def reproduce(out_dir, *, duration_s: float = 25.0, transient_s: float = 5.0, tune_evals: int = 16,
              command_line=None, controllers=(), explain: bool = False, fit_iterations: int = 30,
              variants=None, frequencies_hz=None, engine_duration_s: float | None = None,
              engine_fit_s: float | None = None, metrics=()) -> dict:
    """Run everything and write DIR; returns the summary written to summary.json.

    controllers: users' controllers (SPECs or factories, qcsim.sim.plugins) run on both roads beside
    A-D: one more column in each table and figure, and verdicts against A, B and C.

    metrics: users' metrics (SPECs or callables, `[metrics] extra` of a run's settings) computed for
    every method's run on both roads: summary.json's `user_metrics` {road: {method: {name: value}}}.

    explain: also fit the rig to the paper's passive rows, run the ablation, and add "What it would
    take" to report.md and explain.json (qcsim.studies.reproduce.explain; many more runs). With it:
    fit_iterations bounds the fit; variants, names of explain.VARIANTS, the ablation's variants (default
    all ten, in their order); frequencies_hz, engine_duration_s and engine_fit_s the transmissibility's
    stepped sines (qcsim.studies.frequency.frequency_response's, default its). Fewer and shorter
    is the same code with fewer runs; each is checked before anything runs.

    DIR is checked before anything runs (new, empty, or written by qcsim: qcsim.outputs.folders).
    settings/ROAD_METHOD.toml holds each run's effective settings (`qcsim run --config` reruns it).
    """
    from qcsim.errors import QcsimInputError
    from qcsim.sim.plugins import label, spec_of

    specs = [spec_of(c) for c in controllers]
    names = [label(s) for s in specs]
    if len(set(names)) != len(names) or set(names) & set(METHODS):
        raise QcsimInputError("--controller", ",".join(names), "controllers whose names differ from each other "
                                                               "and from A, B, C, D (one table column each)")
    options = _explain_options(variants, frequencies_hz, engine_duration_s, engine_fit_s) if explain else {}
    extra = build_config({"run": {"duration_s": duration_s, "transient_s": transient_s},
                          "metrics": {"extra": list(metrics)}}).metrics if metrics else ()  # each loads now
    target = check_output_dir(out_dir, command="reproduce", names=OUTPUT_NAMES)
    try:
        with _side_process() as side:
            return _reproduce(target, specs, side, duration_s=duration_s, transient_s=transient_s,
                              tune_evals=tune_evals, command_line=command_line, explain=explain,
                              fit_iterations=fit_iterations, metrics=extra, **options)
    finally:
        target.release()


def _explain_options(variants, frequencies_hz, engine_duration_s, engine_fit_s) -> dict:
    """The keywords of `_reproduce` for --explain's ablation and stepped sines, checked (reproduce)."""
    from qcsim.errors import QcsimInputError
    from qcsim.studies import frequency
    from qcsim.studies.reproduce.explain import VARIANTS

    if variants is None:
        chosen = dict(VARIANTS)
    else:
        if isinstance(variants, str) or not isinstance(variants, (list, tuple)) or not variants:
            raise QcsimInputError("variants", variants, "a non-empty list of names of explain.VARIANTS")
        unknown = [v for v in variants if not isinstance(v, str) or v not in VARIANTS]
        if unknown or len(set(variants)) != len(variants):
            raise QcsimInputError("variants", unknown[0] if unknown else variants,
                                  "names of explain.VARIANTS, each once: " + ", ".join(VARIANTS))
        chosen = {name: VARIANTS[name] for name in variants}
    sines = {"duration_s": frequency.ENGINE_DURATION_S if engine_duration_s is None else engine_duration_s,
             "fit_s": frequency.ENGINE_FIT_S if engine_fit_s is None else engine_fit_s}
    one = frequency.engine_configs({}, frequency.FREQUENCIES_HZ[:1], **sines)[0]  # both checked as a run's are
    freqs = frequency.check_frequencies(frequency.FREQUENCIES_HZ if frequencies_hz is None else frequencies_hz,
                                        0.5 / one.rig.control_period_s)
    return {"variants": chosen, "frequencies_hz": freqs, "engine_duration_s": sines["duration_s"],
            "engine_fit_s": sines["fit_s"]}


def _reproduce(target, specs, side, *, duration_s, transient_s, tune_evals, command_line, explain,
               fit_iterations, variants=None, frequencies_hz=None, engine_duration_s=None,
               engine_fit_s=None, metrics=()) -> dict:
    """The runs (steps 1-4 of the module docstring, the tuning beside the rest), then DIR's files;
    returns the summary. Each step is one function below, called in this order."""
    from qcsim.studies import frequency

    t_start = time.perf_counter()
    run_cfg = {"duration_s": duration_s, "transient_s": transient_s}
    with _progress(4 + 3 * explain, "reproduce") as bar:  # the tuning runs beside, unbarred
        calibrations, road_settings = _calibrate_roads(run_cfg)
        bar.update(2)
        tuning, tune_window = _start_tuning(side, road_settings, duration_s=duration_s, transient_s=transient_s,
                                            tune_evals=tune_evals)
        model_figure = None if explain else _start_model_figure(side, road_settings, run_cfg)  # after the tuning
        results, printed, labels = _run_methods(specs, road_settings, run_cfg, duration_s=duration_s,
                                                metrics=metrics)
        bar.update(2)
        explained = transmissibility = None
        if explain:
            explained, transmissibility = _run_explain(specs, calibrations, run_cfg, bar,
                                                       fit_iterations=fit_iterations, variants=variants,
                                                       frequencies_hz=frequencies_hz,
                                                       engine_duration_s=engine_duration_s,
                                                       engine_fit_s=engine_fit_s)

    window = (transient_s, duration_s)
    sine_a = results["sine"]["A"]
    phase = None if sine_a.metrics["diverged"] else observer_phase(sine_a, 4.0, window)
    claims = verdicts(results, phase, extra=labels)
    with output_dir(target, extra={"command_line": command_line}) as tmp:
        _write_settings(tmp, results)
        tables = _write_tables_and_figures(tmp, results, road_settings, labels, duration_s=duration_s)
        _write_recording(tmp, results, labels)
        if model_figure is not None:
            for name, data in model_figure.result().items():
                (tmp / name).write_bytes(data)
        else:  # --explain: the model's curves and the engine's stepped sines
            frequency.write_outputs(tmp, transmissibility, figure=TRANSMISSIBILITY_FIGURE)
        tuned = tuning.result()  # done by now, mostly: it ran beside everything since step 2
        seconds = time.perf_counter() - t_start
        summary = _summary(duration_s=duration_s, window=window, seconds=seconds, calibrations=calibrations,
                           printed=printed, phase=phase, claims=claims, tuned=tuned, tune_window=tune_window,
                           labels=labels, results=results, transmissibility=transmissibility, metrics=metrics)
        _write_report(tmp, summary, tables, results, explained)
    return summary


def _calibrate_roads(run_cfg: dict):
    """Step 1: both roads' amplitudes, their Brent steps batched together; returns the calibrations
    and each road's settings at its calibrated amplitude."""
    jobs = [(build_config({"run": {**run_cfg, "method": "C"}, "road": dict(spec["road"])}),
             spec["paper"]["C"]["acc_z1"]) for spec in ROADS.values()]
    calibrations = dict(zip(ROADS, calibrate_amplitudes(jobs, nthread=NTHREAD), strict=True))
    road_settings = {name: {**spec["road"], AMPLITUDE_FIELD[spec["road"]["kind"]]: calibrations[name].amplitude_m}
                     for name, spec in ROADS.items()}
    return calibrations, road_settings


def _start_model_figure(side, road_settings: dict, run_cfg: dict):
    """The transmissibility figure without --explain (the model's curves of B and C on the sine
    road's rig and settings: no run's samples), queued in the side process behind the tuning: drawn
    there while this process draws Figures 2-7, not during the calibration (whose two rigs a round
    wait for each other: a third task on two cores delays every round). Returns the future of its
    files {name: bytes}, written with the others."""
    from qcsim.studies.frequency import MODEL_METHODS

    configs = [build_config({"run": {**run_cfg, "method": m}, "road": road_settings["sine"]}) for m in MODEL_METHODS]
    return side.submit(_render_model_figure, configs)


def _render_model_figure(configs) -> dict:
    """(In the side process.) The transmissibility figure of the model's curves, as its files' bytes."""
    from qcsim.studies import frequency

    return figures.rendered(frequency.plot(frequency.model_curves(configs)), TRANSMISSIBILITY_FIGURE)


def _start_tuning(side, road_settings: dict, *, duration_s, transient_s, tune_evals):
    """Step 4 started: the paper's experimental tuning, in simulation, on the sine road, in the side
    process, on the other core, while this one runs step 2 (the same bits on any thread count).
    Candidates as long as `qcsim tune`'s, or as the reproduction's runs if those are shorter.
    Returns the tuning's future and the candidates' (transient, duration)."""
    tune_window = (min(TUNE_TRANSIENT_S, transient_s), min(TUNE_DURATION_S, duration_s))
    tune_base = build_config({"run": {"method": "A", "duration_s": tune_window[1], "transient_s": tune_window[0]},
                              "road": road_settings["sine"]})
    with signals_held():  # the side process is forked here
        tuning = side.submit(_tune_both, tune_base, tune_evals)
    return tuning, tune_window


def _run_methods(specs, road_settings: dict, run_cfg: dict, *, duration_s, metrics=()):
    """Steps 2-3: every method (A-D and the users' controllers) and every printed-settings variant
    on both roads, one batch. Returns {road: {method: result}}, {(road, method, variant): metrics}
    and the users' controllers' labels. metrics: users' metric SPECs for the methods' runs."""
    keys, configs = [], []
    mine = {"metrics": {"extra": list(metrics)}} if metrics else {}  # none: the settings as they always were
    for road_name, road in road_settings.items():
        for method in (*METHODS, *specs):
            config = build_config({"run": {**run_cfg, "method": method}, "road": road, **mine})
            keys.append((road_name, config.label, None))
            configs.append(config)
        for method in "AB":
            for variant, overrides in PRINTED_VARIANTS.items():
                keys.append((road_name, method, variant))
                configs.append(build_config({"run": {**run_cfg, "method": method}, "road": road, **overrides}))
    results, printed = {name: {} for name in ROADS}, {}
    # The time-response figures' spans, traced at every physics step (no bit of a run changes).
    trace_span = (duration_s - max(FIGURE_SPAN_S.values()), duration_s)
    for (road_name, method, variant), result in zip(keys, run_batch(configs, nthread=NTHREAD,
                                                                     physics_span_s=trace_span), strict=True):
        if variant is None:
            results[road_name][method] = result
        else:
            printed[road_name, method, variant] = result.metrics
    labels = [c.label for c in configs[len(METHODS):len(METHODS) + len(specs)]]
    return results, printed, labels


def _run_explain(specs, calibrations: dict, run_cfg: dict, bar, *, fit_iterations, variants, frequencies_hz,
                 engine_duration_s, engine_fit_s):
    """--explain's runs: every method's stepped sines on the engine (qcsim.studies.frequency), then the
    fit, ablation and verdicts (qcsim.studies.reproduce.explain). Returns (explained, transmissibility)."""
    from qcsim.studies import frequency
    from qcsim.studies.reproduce.explain import explain as run_explain

    # Every method's stepped sines on the engine, beside the model's curves (Fig. 8).
    transmissibility = frequency.frequency_response([*METHODS, *specs], frequencies_hz=frequencies_hz,
                                                    nthread=NTHREAD, engine_duration_s=engine_duration_s,
                                                    engine_fit_s=engine_fit_s)

    explained = run_explain({name: c.amplitude_m for name, c in calibrations.items()}, run_cfg,
                            fit_iterations=fit_iterations, progress=bar, variants=variants)
    return explained, transmissibility


def _write_settings(tmp, results: dict) -> None:
    """settings/ROAD_METHOD.toml: each run's effective settings (`qcsim run --config` reruns it)."""
    (tmp / "settings").mkdir()
    for road_name, runs in results.items():
        for method, result in runs.items():
            (tmp / "settings" / f"{road_name}_{method}.toml").write_text(to_toml(
                settings_tables(result.config), f"Method {method} on the {road_name} road of `qcsim reproduce`: "
                "`qcsim run --config` on this file reruns it exactly."))


def _write_tables_and_figures(tmp, results: dict, road_settings: dict, labels, *, duration_s) -> dict:
    """Each road's table (md, csv, json) and its three figures (Fig. 2-4 and 5-7); returns the tables'
    rows."""
    tables = {}
    for road_name, spec in ROADS.items():
        rows = table_rows(road_name, results[road_name])
        tables[road_name] = rows
        write_tables(tmp, road_name, rows, road_settings[road_name])
        runs = {m: results[road_name][m] for m in (*METHODS, *labels)}
        f_time, f_psd, f_road = spec["fig_files"]
        span = (duration_s - FIGURE_SPAN_S[road_name], duration_s)
        paper_rms = {m: spec["paper"][m]["acc_z1"] for m in spec["paper"]}  # marked on the figure
        figures.time_response(runs, tmp / f_time, figure=spec["figs"][0], road=road_name, span_s=span,
                              paper_rms=paper_rms)
        figures.spectral_density(runs, tmp / f_psd, figure=spec["figs"][1], road=road_name)
        figures.road_estimate(results[road_name]["A"], tmp / f_road, figure=spec["figs"][2], road=road_name,
                              span_s=(duration_s - 1.0, duration_s) if road_name == "sine" else span)
    return tables


def _write_recording(tmp, results: dict, labels) -> None:
    """reproduce.rrd: every run of both roads, a blueprint tab per road."""
    recording = Recording(rrd_path=tmp / "reproduce.rrd", application_id="qcsim-reproduce")
    try:
        record({f"{road}/": [results[road][m] for m in (*METHODS, *labels)] for road in ROADS}, recording)
    finally:
        recording.close()


def _summary(*, duration_s, window, seconds, calibrations, printed, phase, claims, tuned, tune_window, labels,
             results, transmissibility, metrics=()) -> dict:
    """The summary written to summary.json (without --explain's part: _write_report adds it)."""
    from qcsim.studies import frequency

    summary = {"duration_s": duration_s, "window_s": list(window), "seconds": seconds,
               "calibration": {k: dataclasses.asdict(v) for k, v in calibrations.items()},
               "printed_settings": {f"{road}/{method}/{variant}": {"diverged": m["diverged"],
                                                                  "diverged_at_s": m["diverged_at_s"],
                                                                  "acc_z1_rms_m_per_s2": m["rms"]["acc_z1"]}
                                    for (road, method, variant), m in printed.items()},
               "observer_phase_sine": phase, "verdicts": claims,
               "tuned": {k: v.as_dict() for k, v in tuned.items()}, "tune_run_s": list(tune_window)}
    if labels:  # a user's controller that failed: when and why, for the command line and the API
        summary["user_controllers"] = {label: {road: {k: results[road][label].metrics[k] for k in
                                                      ("diverged", "diverged_at_s", "diverged_reason")}
                                               for road in ROADS} for label in labels}
    if metrics:  # the users' metrics of every method's run (null where a run diverged)
        summary["user_metrics"] = {road: {method: result.metrics.get("extra") for method, result in runs.items()}
                                   for road, runs in results.items()}
    if transmissibility is not None:
        summary["transmissibility_agreement"] = frequency.agreement(transmissibility)
    return summary


def _write_report(tmp, summary: dict, tables: dict, results: dict, explained) -> None:
    """report.md (and with --explain explain.json, and its part of the summary), then summary.json."""
    report = report_markdown(summary, tables, results)
    if explained is not None:
        from qcsim.studies.reproduce.explain import explain_document, explain_markdown

        write_json(tmp / "explain.json", explain_document(explained))
        report += explain_markdown(explained)
        summary["explain"] = {"A_against_B": explained["A_against_B"]["best"],
                              "fit_rms_log_residual": explained["fit"]["rms_log_residual"]}
    write_json(tmp / "summary.json", summary)
    (tmp / "report.md").write_text(report)
