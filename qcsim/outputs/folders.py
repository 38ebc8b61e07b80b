"""Output folders and files that never cost a user a file.

The rule, for every file-writing flag (`--out` of run, reproduce and sweep, and `--rrd`):
  * an output folder must be new, empty, or one qcsim made itself: it carries qcsim's manifest
    (`qcsim-manifest.json`: the files qcsim wrote there, the command, the versions). `.`, `""`,
    the working folder and its ancestors are refused;
  * in a folder qcsim made, only the files its manifest lists are replaced or removed; a file of
    the user's in the way of a new one is an error, and the user's other files stay as they are;
  * a recording (`--rrd`) outside the output folder may replace only a Rerun recording that qcsim
    wrote (its application id starts with "qcsim"); inside the output folder it is one of its files;
  * everything is checked (`check_output_dir`, `check_output_file`) before any simulation runs,
    then written to a temporary folder or file beside the target and moved into place only when
    complete; a failure or Ctrl-C while writing removes the temporary copy and any folder that
    was made for it. The moves themselves run with SIGINT held back, so an interrupt cannot
    leave a half-replaced folder.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import json
import os
import pathlib
import platform
import shutil
import signal
import tempfile
import threading

from qcsim.errors import QcsimInputError

MANIFEST = "qcsim-manifest.json"
MANIFEST_FORMAT = 1
_RRD_MAGIC = b"RRF2"


def versions() -> dict:
    """The versions that made an output: qcsim, its engine and numerics, Python."""
    import mujoco
    import numpy
    import scipy

    from qcsim import __version__

    return {"qcsim": __version__, "mujoco": mujoco.__version__, "numpy": numpy.__version__,
            "scipy": scipy.__version__, "python": platform.python_version()}


@dataclasses.dataclass(frozen=True)
class OutputDir:
    """A checked output folder: `path` (absolute), the flag that named it, and the files qcsim
    wrote there before (`previous`, relative POSIX paths; empty for a new or empty folder)."""

    path: pathlib.Path
    flag: str
    command: str
    manifest: dict | None = None

    @property
    def previous(self) -> tuple:
        return tuple(self.manifest["files"]) if self.manifest else ()


def _absolute(text, flag) -> pathlib.Path:
    if not isinstance(text, (str, os.PathLike)) or str(text).strip() == "":
        raise QcsimInputError(flag, text, "a folder path (not empty)")
    return pathlib.Path(os.path.abspath(os.path.expanduser(os.fspath(text))))


def _check_parents(path: pathlib.Path, flag: str) -> None:
    """The nearest existing ancestor must be a writable folder (not a file)."""
    for parent in path.parents:
        if parent.exists() or parent.is_symlink():
            if not parent.is_dir():
                raise QcsimInputError(flag, str(path), f"a path whose parents are folders ({parent} is a file)")
            if not os.access(parent, os.W_OK | os.X_OK):
                raise QcsimInputError(flag, str(path), f"a path in a writable folder ({parent} is not writable)")
            return


def read_manifest(folder: pathlib.Path) -> dict | None:
    """qcsim's manifest of `folder`, or None if there is none or it is not one of qcsim's."""
    try:
        data = json.loads((folder / MANIFEST).read_text())
    except (OSError, ValueError, UnicodeDecodeError):
        return None
    if not (isinstance(data, dict) and data.get("qcsim_manifest") == MANIFEST_FORMAT
            and isinstance(data.get("files"), list) and all(isinstance(f, str) for f in data["files"])):
        return None
    if any(f.startswith("/") or ".." in pathlib.PurePosixPath(f).parts for f in data["files"]):
        return None  # a manifest must only ever name files inside its own folder
    return data


def check_output_dir(text, *, flag: str = "--out", command: str = "run", names=()) -> OutputDir:
    """Check an output folder before anything runs (see the module docstring). `names` are the
    top-level names the command will write; one that exists and is not qcsim's is an error now."""
    path = _absolute(text, flag)
    cwd = pathlib.Path.cwd().resolve()
    if str(text).strip() in (".", "./") or path.resolve() == cwd or path.resolve() in cwd.parents:
        raise QcsimInputError(flag, str(text), "a folder of its own, not the working folder or one of its parents")
    _check_parents(path, flag)
    if path.is_symlink():
        raise QcsimInputError(flag, str(path), "a folder, not a symbolic link")
    if not path.exists():
        return OutputDir(path, flag, command)
    if not path.is_dir():
        raise QcsimInputError(flag, str(path), "a folder (this is an existing file; qcsim will not replace it)")
    if not os.access(path, os.W_OK | os.X_OK):
        raise QcsimInputError(flag, str(path), "a writable folder")
    entries = list(path.iterdir())
    if not entries:
        return OutputDir(path, flag, command)
    manifest = read_manifest(path)
    if manifest is None:
        raise QcsimInputError(flag, str(path), "a new or empty folder, or one qcsim wrote (it holds files that "
                                               f"are not qcsim's and has no {MANIFEST}); nothing was changed")
    previous = tuple(manifest["files"])
    ours = {pathlib.PurePosixPath(f).parts[0] for f in previous} | {MANIFEST}
    for name in names:
        if name not in ours and (path / name).exists():
            raise QcsimInputError(flag, str(path), f"a folder where qcsim can write {name} (it exists and "
                                                   "is not qcsim's); nothing was changed")
    return OutputDir(path, flag, command, manifest)


@dataclasses.dataclass(frozen=True)
class OutputFile:
    """A checked output file. `inside` is its path relative to the output folder when it lies in
    it (then it is written as one of that folder's files), else None."""

    path: pathlib.Path
    flag: str
    inside: str | None = None


def is_qcsim_recording(path: pathlib.Path) -> bool:
    """A Rerun recording written by qcsim: the .rrd magic, and an application id "qcsim…" in the
    stream's first message (the store info)."""
    try:
        with open(path, "rb") as f:
            head = f.read(4096)
    except OSError:
        return False
    return head.startswith(_RRD_MAGIC) and b"qcsim" in head


def check_output_file(text, *, flag: str = "--rrd", out: OutputDir | None = None,
                      reserved=(), suffix: str = ".rrd") -> OutputFile:
    """Check a recording path before anything runs. `reserved` are names the command writes into
    `out` itself (a recording may not take one of them)."""
    path = _absolute(text, flag)
    _check_parents(path, flag)
    if path.is_dir():
        raise QcsimInputError(flag, str(path), "a file (this is a folder)")
    if suffix and path.suffix != suffix:
        raise QcsimInputError(flag, str(text), f"a file name ending in {suffix}")
    inside = None
    if out is not None and out.path in path.parents:
        inside = path.relative_to(out.path).as_posix()
        if inside == MANIFEST or pathlib.PurePosixPath(inside).parts[0] in set(reserved):
            raise QcsimInputError(flag, str(path), f"a name that qcsim does not write itself in {out.path}")
        if path.exists() and inside not in out.previous:
            raise QcsimInputError(flag, str(path), "a new file (this one exists and is not qcsim's)")
        return OutputFile(path, flag, inside)
    if path.exists() and not (path.is_file() and is_qcsim_recording(path)):
        raise QcsimInputError(flag, str(path), "a new file, or a recording qcsim wrote (this file is neither); "
                                               "nothing was changed")
    return OutputFile(path, flag, None)


@contextlib.contextmanager
def _interrupts_held():
    """Hold SIGINT back while files are moved into place (the moves take milliseconds)."""
    if threading.current_thread() is not threading.main_thread() or not hasattr(signal, "pthread_sigmask"):
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _make_parents(path: pathlib.Path) -> list[pathlib.Path]:
    """Create the missing parents of `path`; return the ones made (deepest first)."""
    made = []
    for parent in path.parents:
        if parent.exists():
            break
        made.append(parent)
    for parent in reversed(made):
        parent.mkdir()
    return made


def _remove_made(made) -> None:
    for folder in made:  # deepest first; only if still empty
        with contextlib.suppress(OSError):
            folder.rmdir()


def _files_under(folder: pathlib.Path) -> list[str]:
    return sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file())


def write_json_atomic(path: pathlib.Path, data) -> None:
    """Write JSON beside `path`, then move it over `path` (a reader sees the old or the new whole)."""
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        write_json(tmp, data)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def manifest_document(target: OutputDir, files, *, complete: bool, extra: dict | None = None) -> dict:
    return {"qcsim_manifest": MANIFEST_FORMAT, "command": target.command, "complete": complete,
            "versions": versions(), "files": sorted(files), **(extra or {})}


@contextlib.contextmanager
def output_dir(target: OutputDir, *, extra: dict | None = None):
    """Yield a temporary folder beside `target.path`; when the block completes, its files replace
    qcsim's files in the target (see the module docstring). On error nothing in the target changes."""
    made = _make_parents(target.path)
    try:
        tmp = pathlib.Path(tempfile.mkdtemp(prefix=f".{target.path.name}.tmp-", dir=target.path.parent))
    except BaseException:
        _remove_made(made)
        raise
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o777 & ~umask)  # mkdtemp makes it private; the result is an ordinary folder
        yield tmp
        files = _files_under(tmp)
        if MANIFEST in files:
            raise QcsimInputError(target.flag, str(target.path), f"outputs that do not include {MANIFEST}")
        with _interrupts_held():
            _commit(target, tmp, files, extra)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        _remove_made(made)
        raise


def _commit(target: OutputDir, tmp: pathlib.Path, files, extra) -> None:
    path = target.path
    if not path.exists() or (path.is_dir() and not any(path.iterdir())):
        write_json(tmp / MANIFEST, manifest_document(target, files, complete=True, extra=extra))
        os.replace(tmp, path)  # a new folder, or onto an empty one: one atomic rename
        return
    current = read_manifest(path)
    if current is None or tuple(current["files"]) != target.previous:
        raise QcsimInputError(target.flag, str(path), "a folder that did not change while qcsim ran")
    previous = set(target.previous)
    for name in files:  # a file or folder of the user's in the way: stop before anything moves
        rel = pathlib.PurePosixPath(name)
        for part in [*reversed(rel.parents[:-1]), rel]:
            p = path / part
            in_the_way = p.is_file() and (part != rel or name not in previous) or (part == rel and p.is_dir())
            if in_the_way:
                raise QcsimInputError(target.flag, str(path), f"a folder where qcsim can write {name} "
                                                              f"({p} is not qcsim's); nothing was changed")
    write_json_atomic(path / MANIFEST, manifest_document(target, previous | set(files), complete=False, extra=extra))
    for name in files:
        (path / name).parent.mkdir(parents=True, exist_ok=True)
        os.replace(tmp / name, path / name)
    for name in sorted(previous - set(files)):
        with contextlib.suppress(FileNotFoundError):
            (path / name).unlink()
        for parent in pathlib.PurePosixPath(name).parents[:-1]:
            with contextlib.suppress(OSError):
                (path / parent).rmdir()  # only folders left empty by qcsim's own files
    write_json_atomic(path / MANIFEST, manifest_document(target, files, complete=True, extra=extra))
    shutil.rmtree(tmp, ignore_errors=True)


@contextlib.contextmanager
def output_file(target: OutputFile | None):
    """Yield a temporary path beside `target.path` and a commit function; an error before the commit
    removes the temporary file (and folders made for it). None yields (None, a no-op)."""
    if target is None:
        yield None, lambda: None
        return
    made = _make_parents(target.path)
    fd, name = tempfile.mkstemp(prefix=f".{target.path.name}.tmp-", suffix=target.path.suffix,
                                dir=target.path.parent)
    os.close(fd)
    tmp = pathlib.Path(name)
    done = []

    def commit():
        with _interrupts_held():
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes it private
            os.replace(tmp, target.path)
        done.append(True)

    try:
        yield tmp, commit
    finally:
        if not done:
            tmp.unlink(missing_ok=True)
            _remove_made(made)


def write_json(path, data) -> None:
    with open(path, "w") as f:
        json.dump(data, f, indent=2, allow_nan=False)
        f.write("\n")


def write_columns_csv(path, columns: dict) -> None:
    """One column per signal; the header names each column with its unit (e.g. `z1_m`)."""
    names = list(columns)
    n = len(columns[names[0]]) if names else 0
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(names)
        for i in range(n):
            writer.writerow([repr(float(columns[name][i])) for name in names])
