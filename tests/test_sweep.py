"""Sweeps: the same table from local processes and from a real Dask LocalCluster, resuming without
rerunning completed rows, and invalid sweep files rejected before any run."""

import csv
import json

import pytest

from qcsim.errors import QcsimInputError
from qcsim.outputs.folders import MANIFEST
from qcsim.studies.sweep import load_plan, run_sweep

SWEEP = """
[base]
run = { duration_s = 2.0, transient_s = 1.0 }
road = { kind = "random", rms_m = 0.001 }
[grid]
"run.method" = ["A", "C"]
[random]
samples = 3
seed = 7
"road.seed" = { integers = [0, 1000] }
"rig.m1_kg" = { uniform = [0.8, 1.2], relative = true }
[sweep]
batch_size = 2
"""


def _file(tmp_path, text=SWEEP, name="sweep.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def _rows(folder):
    with (folder / "results.csv").open(newline="") as f:
        return sorted(csv.DictReader(f), key=lambda r: int(r["row"]))


def test_plan_expands_grid_times_samples_with_shared_draws(tmp_path):
    plan = load_plan(_file(tmp_path))
    assert len(plan.rows) == 6 and plan.setting_paths == ("run.method", "road.seed", "rig.m1_kg")
    a_rows = [s for _, s in plan.rows if s["run.method"] == "A"]
    c_rows = [s for _, s in plan.rows if s["run.method"] == "C"]
    assert [r["road.seed"] for r in a_rows] == [r["road.seed"] for r in c_rows]  # common random numbers
    assert all(0.8 * 44.3 <= r["rig.m1_kg"] <= 1.2 * 44.3 for r in a_rows)


@pytest.mark.slow
def test_local_processes_and_dask_give_the_same_table(tmp_path):
    from dask.distributed import Client, LocalCluster

    plan = load_plan(_file(tmp_path))
    local = run_sweep(plan, tmp_path / "local", workers=2, progress=False)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            Client(cluster) as client:
        dask = run_sweep(plan, tmp_path / "dask", executor=client.get_executor(), progress=False)
    assert _rows(tmp_path / "local") == _rows(tmp_path / "dask")
    assert local == dask
    assert set(local["by_method"]) == {"A", "C"} and local["rows"] == 6
    for name in ("results.parquet", "summary.json", "distribution.png"):
        assert (tmp_path / "local" / name).stat().st_size > 0


def _as_a_kill_leaves_it(folder, recorded_bytes: int):
    """The manifest of a sweep killed while it ran: incomplete, results.csv recorded up to its last
    complete batch (a prefix: the kill may have come after more rows were written)."""
    import hashlib

    manifest = json.loads((folder / MANIFEST).read_text())
    manifest["complete"] = False
    head = (folder / "results.csv").read_bytes()[:recorded_bytes]
    manifest["files"]["results.csv"] = {"size": len(head), "sha256": hashlib.sha256(head).hexdigest(), "prefix": True}
    (folder / MANIFEST).write_text(json.dumps(manifest))


@pytest.mark.slow
def test_resume_skips_completed_rows(tmp_path, monkeypatch):
    import qcsim.studies.sweep.execute as sweep_mod

    import shutil

    plan = load_plan(_file(tmp_path))
    full = run_sweep(plan, tmp_path / "full", workers=1, progress=False)
    # An interrupted sweep: only the first batch made it to results.csv, and a third row was cut
    # short by the kill (it must run again, not count as done).
    partial = tmp_path / "partial"
    shutil.copytree(tmp_path / "full", partial)
    lines = (tmp_path / "full" / "results.csv").read_text().splitlines(keepends=True)
    (partial / "results.csv").write_text("".join(lines[:3]) + lines[3][:25])
    _as_a_kill_leaves_it(partial, len("".join(lines[:3]).encode()))
    done = {int(line.split(",")[0]) for line in lines[1:3]}
    ran = []
    real = sweep_mod._run_rows

    def spy(base, rows, nthread):
        ran.extend(r for r, _ in rows)
        return real(base, rows, nthread)

    monkeypatch.setattr(sweep_mod, "_run_rows", spy)
    with pytest.raises(QcsimInputError, match="--resume"):
        run_sweep(plan, partial, executor=_Inline(), progress=False)
    resumed = run_sweep(plan, partial, executor=_Inline(), resume=True, progress=False)
    assert set(ran) == set(range(6)) - done  # nothing completed ran again
    assert _rows(partial) == _rows(tmp_path / "full") and resumed["rows"] == full["rows"] == 6


def test_resume_refuses_another_plan_and_a_run_folder(tmp_path, capsys):
    from qcsim.cli import main

    plan = load_plan(_file(tmp_path))
    run_sweep(plan, tmp_path / "done", executor=_Inline(), progress=False)
    before = (tmp_path / "done" / "results.csv").read_bytes()
    other = _file(tmp_path, SWEEP.replace("seed = 7", "seed = 8"), name="other.toml")  # other draws
    assert main(["sweep", "--config", str(other), "--out", str(tmp_path / "done"), "--resume"]) == 2
    err = capsys.readouterr().err
    assert "--resume" in err and "plan" in err and len(err.strip().splitlines()) == 1
    assert main(["sweep", "--config", str(other), "--out", str(tmp_path / "done")]) == 2  # no --resume
    assert "--resume" in capsys.readouterr().err
    assert (tmp_path / "done" / "results.csv").read_bytes() == before
    assert main(["run", "--duration", "1", "--out", str(tmp_path / "a_run")]) == 0
    assert main(["sweep", "--config", str(other), "--out", str(tmp_path / "a_run")]) == 2
    assert "qcsim run" in capsys.readouterr().err
    assert (tmp_path / "done" / "sweep.toml").read_text() == SWEEP  # the file as given: it reruns the sweep


class _Inline:
    """A concurrent.futures-style executor that runs in this process (so the spy above sees calls)."""

    def submit(self, fn, *args):
        import concurrent.futures

        future = concurrent.futures.Future()
        try:
            future.set_result(fn(*args))
        except Exception as e:  # noqa: BLE001
            future.set_exception(e)
        return future


def test_a_failed_batch_is_named_and_the_rest_kept(tmp_path, monkeypatch):
    import qcsim.studies.sweep.execute as sweep_mod

    plan = load_plan(_file(tmp_path))
    real = sweep_mod._run_rows

    def flaky(base, rows, nthread):
        if rows[0][0] == 2:
            raise RuntimeError("worker lost")
        return real(base, rows, nthread)

    monkeypatch.setattr(sweep_mod, "_run_rows", flaky)
    summary = run_sweep(plan, tmp_path / "out", executor=_Inline(), progress=False)
    assert summary["failed_rows"] == [2, 3]
    assert [int(r["row"]) for r in _rows(tmp_path / "out")] == [0, 1, 4, 5]
    assert "worker lost" in (tmp_path / "out" / "failures.csv").read_text()


@pytest.mark.parametrize("text, named", [
    (SWEEP.replace('"run.method" = ["A", "C"]', '"rig.wheels" = [1, 2]'), "rig.wheels"),
    (SWEEP.replace('"run.method" = ["A", "C"]', '"run.method" = []'), "grid.run.method"),
    (SWEEP.replace("uniform = [0.8, 1.2]", "uniform = [1.2, 0.8]"), "random.rig.m1_kg"),
    (SWEEP.replace('"run.method" = ["A", "C"]', '"run.method" = ["A", "Z"]'), "method"),
    (SWEEP.replace('"road.seed"', '"tire.seed"'), "setting"),
    (SWEEP.replace("samples = 3", "samples = 0"), "random.samples"),
    (SWEEP + '\n[extra]\nx = 1\n', "sweep.extra"),
])
def test_invalid_sweep_files_fail_before_any_run(tmp_path, text, named):
    with pytest.raises(QcsimInputError, match=named.replace(".", r"\.")):
        load_plan(_file(tmp_path, text))


@pytest.mark.slow
def test_cli_sweep_end_to_end(tmp_path):
    import subprocess
    import sys

    path = _file(tmp_path)
    proc = subprocess.run([sys.executable, "-m", "qcsim.cli", "sweep", "--config", str(path), "--out",
                           str(tmp_path / "out"), "--workers", "2"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert "A: 3 rows, 0 diverged" in proc.stdout and "C: 3 rows" in proc.stdout
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["by_method"]["C"]["rms_u"]["worst"] == 0.0


@pytest.mark.slow
def test_ctrl_c_keeps_completed_rows_and_resume_finishes(tmp_path):
    """SIGINT (Ctrl-C) to a running `qcsim sweep`: exit 130, completed batches kept, --resume completes."""
    import signal
    import subprocess
    import sys
    import time

    text = SWEEP.replace("samples = 3", "samples = 6").replace("batch_size = 2", "batch_size = 1")
    path = _file(tmp_path, text)
    out = tmp_path / "out"
    args = [sys.executable, "-m", "qcsim.cli", "sweep", "--config", str(path), "--out", str(out), "--workers", "1"]
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:  # wait for the first completed row on disk
        if (out / "results.csv").exists() and len((out / "results.csv").read_text().splitlines()) >= 2:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    kept = _rows(out)
    if proc.returncode == 0:  # it finished before the signal arrived: nothing to resume
        assert len(kept) == 12
        return
    assert proc.returncode == 130 and "interrupted" in err and "--resume" in err
    assert 1 <= len(kept) < 12
    done = subprocess.run(args + ["--resume"], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    rows = _rows(out)
    assert sorted(int(r["row"]) for r in rows) == list(range(12))  # each row exactly once
