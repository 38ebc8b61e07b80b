"""The files of one run's folder (`qcsim run --out`, `qcsim.api.Result.save`): RUN_FILES, written
from a finished run (qcsim.sim.results.RunResult: its documents, trajectory and PSD)."""

from __future__ import annotations

from qcsim.outputs.folders import check_output_dir, output_dir, write_columns_csv, write_json
from qcsim.outputs.toml_writer import to_toml

# settings.toml reruns the run with --config.
RUN_FILES = ("metrics.json", "trajectory.csv", "psd.csv", "settings.toml")


def write_run_files(result, folder) -> None:
    """RUN_FILES of one run into `folder` (made if missing); callers write into a temporary folder."""
    folder.mkdir(exist_ok=True)
    write_json(folder / "metrics.json", result.metrics_document())
    header = ("The effective settings of this run, in full: `qcsim run --config settings.toml` reruns it\n"
              "exactly (SI units; the tables and names of a qcsim settings file).")
    (folder / "settings.toml").write_text(to_toml(result.settings_tables(), header))
    write_columns_csv(folder / "trajectory.csv", result.trajectory.columns)
    if len(result.psd):
        freq, psd = result.psd
        write_columns_csv(folder / "psd.csv", {"frequency_Hz": freq, "psd_acc_z1_m2_per_s4_per_Hz": psd})


def write_run(result, out_dir) -> None:
    """Write RUN_FILES into `out_dir` (new, empty, or qcsim's own: qcsim.outputs.folders), atomically."""
    with output_dir(check_output_dir(out_dir, names=RUN_FILES)) as tmp:
        write_run_files(result, tmp)
