"""Output folders given by someone else, as a demanding user would find them: symbolic links inside,
a forged or broken manifest, a second writer, a killed command's leftovers, names at the file
system's limit. Each case asserts its outcome and that nothing outside what qcsim may write changed
(the whole temporary tree hashed, links' targets included). In-process, 0.5 s runs."""

import json
import os
import pathlib
import signal
import subprocess
import sys
import time

import pytest

import qcsim.outputs.folders as folders
from conftest import tree_snapshot
from qcsim.cli import main
from qcsim.outputs.folders import LOCK, MANIFEST, check_output_dir, read_manifest

SHORT = ["--duration", "0.5", "--transient", "0.2"]


def _run(capsys, *argv):
    code = main([str(a) for a in argv])
    return code, capsys.readouterr()


def _one_line(cap, *words):
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in cap.err, cap.err
    for word in words:
        assert word in lines[0], lines[0]


@pytest.fixture
def outside(tmp_path):
    """A folder of the user's beside the outputs, which a link may point into."""
    folder = tmp_path / "precious"
    folder.mkdir()
    for name in ("metrics.json", "trajectory.csv", "psd.csv", "settings.toml", "notes.md"):
        (folder / name).write_text(f"the user's own {name}\n")
    return folder


@pytest.fixture
def written(tmp_path, capsys, monkeypatch):
    """A folder qcsim wrote: methods B and C side by side."""
    monkeypatch.chdir(tmp_path)
    assert _run(capsys, "run", "--method", "B,C", *SHORT, "--out", "r")[0] == 0
    return tmp_path / "r"


@pytest.mark.parametrize("argv", [["run", "--method", "B,C"], ["run", "--method", "B"], ["run"]])
def test_a_link_inside_the_folder_stops_every_run_and_nothing_outside_changes(written, outside, tmp_path, capsys,
                                                                              argv):
    import shutil

    shutil.rmtree(written / "C")
    os.symlink(outside, written / "C")  # r/C now leads to the user's folder
    before = tree_snapshot(tmp_path)
    code, cap = _run(capsys, *argv, *SHORT, "--out", "r")
    assert code == 2
    _one_line(cap, "--out", "symbolic link", "nothing was changed")
    assert tree_snapshot(tmp_path) == before


@pytest.mark.parametrize("where", ["C/metrics.json", "notes.md", f"{LOCK}", "deep/er/x.png"])
def test_a_link_anywhere_below_is_refused_before_anything_runs(written, outside, tmp_path, capsys, where):
    link = written / where
    link.parent.mkdir(parents=True, exist_ok=True)
    if link.exists():
        link.unlink()
    os.symlink(outside / "notes.md", link)
    before = tree_snapshot(tmp_path)
    code, cap = _run(capsys, "run", "--method", "B,C", *SHORT, "--out", "r")
    assert code == 2 and "symbolic link" in cap.err
    assert tree_snapshot(tmp_path) == before


@pytest.mark.parametrize("command", [["reproduce"], ["frequency-response", "--method", "C"],
                                     ["sweep", "--config", "s.toml"],
                                     ["identify", "--data", "r/B/trajectory.csv", "--fit", "c_Ns_per_m"]])
def test_every_command_refuses_a_folder_with_a_link(written, outside, tmp_path, capsys, command):
    (tmp_path / "s.toml").write_text('[base]\nrun = { duration_s = 0.5 }\n[grid]\n"run.method" = ["C"]\n')
    target = tmp_path / "target"
    target.mkdir()
    (target / MANIFEST).write_text(json.dumps({"qcsim_manifest": 2, "command": command[0], "files": {}}))
    os.symlink(outside, target / "settings")
    before = tree_snapshot(tmp_path)
    code, cap = _run(capsys, *command, "--out", "target")
    assert code == 2 and "symbolic link" in cap.err, cap.err
    assert tree_snapshot(tmp_path) == before


def test_a_recording_path_that_is_a_link_is_refused(written, outside, tmp_path, capsys):
    assert _run(capsys, "run", *SHORT, "--out", "a", "--rrd", "mine.rrd")[0] == 0
    os.replace(tmp_path / "mine.rrd", outside / "theirs.rrd")
    os.symlink(outside / "theirs.rrd", tmp_path / "mine.rrd")  # a link to a recording qcsim wrote
    before = tree_snapshot(tmp_path)
    code, cap = _run(capsys, "run", *SHORT, "--out", "b", "--rrd", "mine.rrd")
    assert code == 2 and "symbolic link" in cap.err
    assert tree_snapshot(tmp_path) == before


def _edit_manifest(folder, edit):
    doc = json.loads((folder / MANIFEST).read_text())
    edit(doc)
    (folder / MANIFEST).write_text(json.dumps(doc))


def test_a_forged_entry_never_costs_the_user_the_file(written, tmp_path, capsys):
    (written / "mine.txt").write_text("the user's\n")
    (written / "C" / "kept.csv").write_text("the user's too\n")
    _edit_manifest(written, lambda d: d["files"].update({
        "mine.txt": {"size": 11, "sha256": "0" * 64},      # a forged hash
        "C/kept.csv": {"size": 15, "sha256": "1" * 64}}))
    assert _run(capsys, "run", "--method", "B", *SHORT, "--out", "r")[0] == 0  # C's files go, the user's stay
    assert (written / "mine.txt").read_text() == "the user's\n"
    assert (written / "C" / "kept.csv").read_text() == "the user's too\n"
    assert not (written / "C" / "metrics.json").exists()
    assert set(read_manifest(written)["files"]) == {"metrics.json", "trajectory.csv", "psd.csv", "settings.toml"}


def test_a_file_the_user_changed_is_theirs_and_stops_a_run_that_would_replace_it(written, tmp_path, capsys):
    (written / "B" / "metrics.json").write_text("{}\n")  # edited by the user since qcsim wrote it
    before = tree_snapshot(tmp_path)
    code, cap = _run(capsys, "run", "--method", "B,C", *SHORT, "--out", "r")
    assert code == 2
    _one_line(cap, "B", "changed since qcsim wrote it")
    assert tree_snapshot(tmp_path) == before


@pytest.mark.parametrize("entry, words", [
    ("", "not a relative path"), (".", "not a relative path"), ("../x", "not a relative path"),
    ("/etc/passwd", "not a relative path"), ("a/../b", "not a relative path"), ("C", "both as a file and as a folder"),
    (MANIFEST, "not a relative path"), ("B//x", "not a relative path")])
def test_a_malformed_entry_is_one_line_before_anything_moves(written, tmp_path, capsys, entry, words):
    _edit_manifest(written, lambda d: d["files"].update({entry: {"size": 1, "sha256": "0" * 64}}))
    before = tree_snapshot(tmp_path)
    code, cap = _run(capsys, "run", "--method", "B,C", *SHORT, "--out", "r")
    assert code == 2
    _one_line(cap, "--out", MANIFEST, words)
    assert tree_snapshot(tmp_path) == before


@pytest.mark.parametrize("text", ["{", '{"qcsim_manifest": 2, "files": {"a": null, "a": null}}', "[1]",
                                  '{"qcsim_manifest": 2, "files": {"B/psd.csv": {"size": -1, "sha256": "x"}}}',
                                  '{"qcsim_manifest": 2, "files": ["B/psd.csv"]}'])
def test_a_manifest_that_is_not_qcsims_is_one_line(written, tmp_path, capsys, text):
    (written / MANIFEST).write_text(text)
    before = tree_snapshot(tmp_path)
    code, cap = _run(capsys, "run", *SHORT, "--out", "r")
    assert code == 2
    _one_line(cap, MANIFEST)
    assert tree_snapshot(tmp_path) == before


def test_an_older_manifest_owns_nothing(written, tmp_path, capsys):
    names = sorted(read_manifest(written)["files"])
    (written / MANIFEST).write_text(json.dumps({"qcsim_manifest": 1, "command": "run", "files": names}))
    before = tree_snapshot(tmp_path)
    code, cap = _run(capsys, "run", "--method", "B,C", *SHORT, "--out", "r")
    assert code == 2 and "not qcsim's" in cap.err
    assert tree_snapshot(tmp_path) == before


@pytest.mark.slow
@pytest.mark.parametrize("fail_at", [1, 3, 6])
def test_a_move_that_fails_puts_every_file_back(written, tmp_path, capsys, monkeypatch, fail_at):
    before = tree_snapshot(tmp_path)
    real, calls = os.replace, []

    def replace(src, dst, **kw):
        calls.append(dst)
        if len(calls) == fail_at + 1:  # the first replace writes the incomplete manifest
            raise OSError(28, "No space left on device", str(dst))
        return real(src, dst, **kw)

    monkeypatch.setattr(folders.os, "replace", replace)
    code, cap = _run(capsys, "run", "--method", "B,C", *SHORT, "--amplitude", "0.002", "--out", "r")
    assert code == 2 and "No space left" in cap.err
    monkeypatch.setattr(folders.os, "replace", real)
    assert tree_snapshot(tmp_path) == before
    assert _run(capsys, "run", "--method", "B,C", *SHORT, "--out", "r")[0] == 0  # and the folder stays usable


def test_a_second_writer_gets_one_line(written, tmp_path, capsys):
    held = check_output_dir(written, command="run")
    try:
        before = tree_snapshot(tmp_path)
        code, cap = _run(capsys, "run", *SHORT, "--out", "r")
        assert code == 2
        _one_line(cap, "no other qcsim command", "nothing was changed")
        assert tree_snapshot(tmp_path) == before
    finally:
        held.release()
    assert _run(capsys, "run", *SHORT, "--out", "r")[0] == 0


def test_a_failed_check_leaves_no_folder_or_lock(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "empty").mkdir()
    (tmp_path / "user.rrd").write_bytes(b"not qcsim's")
    before = tree_snapshot(tmp_path)
    for out in ("new/deeper", "empty"):  # the folder passes, the recording does not
        code, cap = _run(capsys, "run", *SHORT, "--out", out, "--rrd", "user.rrd")
        assert code == 2 and "--rrd" in cap.err
        assert tree_snapshot(tmp_path) == before


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_a_killed_commands_temporaries_go_with_the_next_command(written, tmp_path, capsys):
    dead = written / f".qcsim-{_dead_pid()}-abcdefgh.tmp"
    (dead / "B").mkdir(parents=True)
    (dead / "B" / "metrics.json").write_text("half written")
    alive = written / f".qcsim-{os.getppid()}-abcdefgh.tmp"  # a live process's: not ours to remove
    alive.mkdir()
    lookalike = written / ".qcsim-12-notours.tmp"  # not qcsim's pattern: the user's
    lookalike.mkdir()
    assert _run(capsys, "run", "--method", "B,C", *SHORT, "--out", "r")[0] == 0
    assert not dead.exists() and alive.is_dir() and lookalike.is_dir()


def test_names_up_to_the_limit_work_and_longer_ones_fail_before_running(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert _run(capsys, "run", *SHORT, "--out", "x" * 255)[0] == 0  # the temporaries' names are short
    assert (tmp_path / ("x" * 255) / "metrics.json").is_file()
    monkeypatch.setattr(folders, "versions", lambda: pytest.fail("nothing may run for a name the system refuses"))
    code, cap = _run(capsys, "run", *SHORT, "--out", "y" * 256)
    assert code == 2
    _one_line(cap, "--out", "at most 255 bytes")
    assert sorted(os.listdir(tmp_path)) == ["x" * 255]


def _children(pid: int) -> set[int]:
    out = set()
    for entry in pathlib.Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                out.add(int(entry.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = pathlib.Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _sweep_process(tmp_path, text, workers):
    """`qcsim sweep` of the sweep file `text` into tmp_path/out, started as a process; returns it and its argv."""
    (tmp_path / "s.toml").write_text(text)
    args = [sys.executable, "-m", "qcsim.cli", "sweep", "--config", "s.toml", "--out", "out", "--workers", str(workers)]
    return subprocess.Popen(args, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True), args


def _wait_for(condition, timeout_s=60):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and not condition():
        time.sleep(0.02)


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_kill_9_of_a_sweep_ends_its_workers_and_the_sweep_resumes(tmp_path):
    text = ('[base]\nrun = { duration_s = 2.0 }\n[grid]\n"run.method" = ["A", "B"]\n'
            '[random]\nsamples = 8\n"road.amplitude_m" = { uniform = [0.0005, 0.002] }\n[sweep]\nbatch_size = 1\n')
    proc, args = _sweep_process(tmp_path, text, workers=2)
    _wait_for(lambda: len(_children(proc.pid)) >= 2)
    workers = _children(proc.pid)
    assert workers, "the sweep started no workers"
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=10)
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline and any(_alive(w) for w in workers):
        time.sleep(0.05)
    assert not any(_alive(w) for w in workers), "a worker outlived its sweep by 5 s"
    done = subprocess.run(args + ["--resume"], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    rows = (tmp_path / "out" / "results.csv").read_text().splitlines()[1:]
    assert sorted(int(r.split(",")[0]) for r in rows) == list(range(16))  # each row exactly once
    assert not [n for n in os.listdir(tmp_path / "out") if n.startswith(".qcsim-")]


@pytest.mark.slow
def test_two_sweeps_into_one_folder_one_gets_one_line(tmp_path):
    text = ('[base]\nrun = { duration_s = 4.0 }\n[grid]\n"run.method" = ["A", "B", "C", "D"]\n'
            '[random]\nsamples = 3\n"road.amplitude_m" = { uniform = [0.0005, 0.002] }\n[sweep]\nbatch_size = 1\n')
    # 12 rows on one worker: long enough that the first is still running when the second has started
    # (8 rows were not, once, on a fast moment of the engine)
    first, args = _sweep_process(tmp_path, text, workers=1)
    _wait_for((tmp_path / "out" / "sweep.toml").exists)
    second = subprocess.run(args, cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert first.poll() is None, "the first sweep ended before the second began: the test proves nothing"
    _, first_err = first.communicate(timeout=120)
    assert first.returncode == 0, first_err
    assert second.returncode == 2 and "no other qcsim command" in second.stderr
    assert len(second.stderr.strip().splitlines()) == 1
    rows = (tmp_path / "out" / "results.csv").read_text().splitlines()[1:]
    assert sorted(int(r.split(",")[0]) for r in rows) == list(range(12))


def test_another_commands_folder_is_refused_so_its_inputs_stay(written, tmp_path, capsys):
    before = tree_snapshot(tmp_path)
    code, cap = _run(capsys, "identify", "--data", "r/B/trajectory.csv", "--fit", "c_Ns_per_m", "--out", "r")
    assert code == 2
    _one_line(cap, "`qcsim identify`", "written by `qcsim run`", "nothing was changed")
    assert tree_snapshot(tmp_path) == before


def test_only_qcsims_own_leftovers_are_removed(written, outside, tmp_path, capsys):
    dead = _dead_pid()
    link = written / f".qcsim-{dead}-abcdefgh.tmp"
    os.symlink(outside, link)  # a leftover's name, but a link: the user's, and refused
    code, cap = _run(capsys, "run", "--method", "B,C", *SHORT, "--out", "r")
    assert code == 2 and "symbolic link" in cap.err and os.path.islink(link)
    link.unlink()
    fifo = written / f".qcsim-{dead}-abcdefgh.tmp"
    os.mkfifo(fifo)
    huge = written / ".qcsim-99999999999999999999-abcdefgh.tmp"  # no PID at all
    huge.mkdir()
    assert _run(capsys, "run", "--method", "B,C", *SHORT, "--out", "r")[0] == 0
    assert fifo.exists() and huge.is_dir()


@pytest.mark.parametrize("text", ['{"qcsim_manifest": 2, "files": {"x": ' + "[" * 100000 + "]" * 100000 + "}}",
                                  '{"qcsim_manifest": 2, "files": {"\\ud800.csv": {"size": 1, "sha256": "'
                                  + "0" * 64 + '"}}}'])
def test_a_manifest_that_breaks_a_parser_is_one_line(written, tmp_path, capsys, text):
    (written / MANIFEST).write_text(text)
    code, cap = _run(capsys, "run", *SHORT, "--out", "r")
    assert code == 2
    _one_line(cap, MANIFEST)


@pytest.mark.slow
def test_a_manifest_of_deep_names_is_read(written):
    """Each entry's folders are checked once (a check cubic in the depth took minutes here)."""
    record = {"size": 1, "sha256": "0" * 64}
    files = {"/".join(["d"] * 200 + [f"f{i}"]): record for i in range(2000)}
    files["d/" * 100 + "d"] = record  # a folder of the others listed as a file
    (written / MANIFEST).write_text(json.dumps({"qcsim_manifest": 2, "command": "run", "files": files}))
    with pytest.raises(folders.QcsimInputError, match="both as a file and as a folder"):
        read_manifest(written)
    del files["d/" * 100 + "d"]
    (written / MANIFEST).write_text(json.dumps({"qcsim_manifest": 2, "command": "run", "files": files}))
    assert len(read_manifest(written)["files"]) == 2000


def test_a_recording_of_another_program_is_never_replaced(tmp_path, capsys, monkeypatch):
    import rerun as rr

    monkeypatch.chdir(tmp_path)
    stream = rr.RecordingStream("someone_else_not_qcsim_tool")
    stream.save(str(tmp_path / "other.rrd"))
    stream.log("notes/qcsim_comparison", rr.TextLog("qcsim in a path, not in the application id"))
    stream.disconnect()
    before = tree_snapshot(tmp_path)
    code, cap = _run(capsys, "run", *SHORT, "--out", "o", "--rrd", "other.rrd")
    assert code == 2 and "--rrd" in cap.err
    assert tree_snapshot(tmp_path) == before


def test_a_recording_in_a_new_subfolder_of_the_outputs(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert _run(capsys, "run", *SHORT, "--out", "o", "--rrd", "o/sub/x.rrd")[0] == 0
    assert folders.is_qcsim_recording(tmp_path / "o" / "sub" / "x.rrd")
    assert "sub/x.rrd" in read_manifest(tmp_path / "o")["files"]


def _killed_sweep(tmp_path):
    """A sweep folder as kill -9 leaves it (the last batch's rows on disk, the manifest incomplete)."""
    from qcsim.studies.sweep import load_plan, run_sweep

    text = '[base]\nrun = { duration_s = 0.5 }\n[grid]\n"run.method" = ["B", "C", "A"]\n[sweep]\nbatch_size = 1\n'
    (tmp_path / "s.toml").write_text(text)
    plan = load_plan(tmp_path / "s.toml")

    class Killed(Exception):
        pass

    class KillAfterTwo:  # an executor that dies after two batches
        def __init__(self):
            self.n = 0

        def submit(self, fn, *args):
            import concurrent.futures

            future = concurrent.futures.Future()
            self.n += 1
            if self.n > 2:
                raise Killed
            future.set_result(fn(*args))
            return future

        def shutdown(self, **kw):
            pass

    with pytest.raises(Killed):
        run_sweep(plan, tmp_path / "S", executor=KillAfterTwo(), progress=False)
    return tmp_path / "S"


@pytest.mark.parametrize("theirs", ["a file", "a FIFO"])
def test_resume_refuses_a_results_file_that_is_not_the_sweeps(tmp_path, capsys, theirs):
    folder = _killed_sweep(tmp_path)
    assert not read_manifest(folder)["complete"]
    (folder / "results.csv").unlink()
    if theirs == "a FIFO":
        os.mkfifo(folder / "results.csv")  # reading it would hang
    else:
        (folder / "results.csv").write_text("row,mine\n1,my own numbers\n")
    before = tree_snapshot(tmp_path)
    code, cap = _run(capsys, "sweep", "--config", tmp_path / "s.toml", "--out", folder, "--resume")
    assert code == 2
    _one_line(cap, "results.csv", "changed since qcsim wrote it")
    assert tree_snapshot(tmp_path) == before


def test_resume_never_writes_through_a_hard_link(tmp_path, capsys):
    folder = _killed_sweep(tmp_path)
    os.link(folder / "results.csv", tmp_path / "backup.csv")  # the user's second name for it
    kept = (tmp_path / "backup.csv").read_bytes()
    assert _run(capsys, "sweep", "--config", tmp_path / "s.toml", "--out", folder, "--resume")[0] == 0
    assert (tmp_path / "backup.csv").read_bytes() == kept
    rows = (folder / "results.csv").read_text().splitlines()[1:]
    assert sorted(int(r.split(",")[0]) for r in rows) == [0, 1, 2]
    assert read_manifest(folder)["complete"]


@pytest.mark.parametrize("delay_s", [0.05, 0.4])
def test_an_early_signal_is_ctrl_c_too(tmp_path, delay_s):
    """A signal while Python is still importing qcsim's modules: exit 130, one line, no traceback.
    The run is long (600 s simulated, several seconds of wall time) so that the signal lands before
    its end even when a busy machine lets this test's sleep run late (a 5 s run once finished first)."""
    proc = subprocess.Popen([sys.executable, "-m", "qcsim.cli", "run", "--duration", "600", "--out", "o"],
                            cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(delay_s)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    if proc.returncode != 130:  # Python itself had not started main() yet: its own default
        assert proc.returncode == -signal.SIGTERM and err == ""
        return
    assert err.strip().splitlines() == ["qcsim: interrupted; nothing half-written was left"]
    assert os.listdir(tmp_path) == []


@pytest.mark.slow
def test_a_second_signal_cannot_cut_the_clean_up_short(tmp_path):
    text = '[base]\nrun = { duration_s = 2.0 }\n[grid]\n"run.method" = ["A", "B", "C", "D"]\n[sweep]\nbatch_size = 1\n'
    proc, args = _sweep_process(tmp_path, text, workers=2)
    results = tmp_path / "out" / "results.csv"
    _wait_for(lambda: results.exists() and len(results.read_text().splitlines()) >= 2)  # the workers run
    for sig in (signal.SIGTERM, signal.SIGINT, signal.SIGTERM):
        proc.send_signal(sig)
        time.sleep(0.03)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "Traceback" not in err, err
    assert len(err.strip().splitlines()) == 1 and "--resume" in err
    done = subprocess.run(args + ["--resume"], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr


@pytest.mark.parametrize("spec", ["a/../b", "../../x", "/etc", "x y"])
def test_a_controller_name_never_becomes_a_path(tmp_path, capsys, monkeypatch, spec):
    from qcsim.sim import plugins

    assert "/" not in plugins.label(spec)
    monkeypatch.chdir(tmp_path)
    code, cap = _run(capsys, "run", "--method", "C", "--controller", spec, *SHORT, "--out", "o")
    assert code == 2 and "entry point name" in cap.err
    assert os.listdir(tmp_path) == []
