"""Output folders and files that never cost a user a file.

The rule, for every file-writing flag (`--out` of every command, and `--rrd`):
  * an output folder must be new, empty, or one qcsim made itself: it carries qcsim's manifest
    (`qcsim-manifest.json`: each file qcsim wrote there with its size and SHA-256, the command,
    the versions). `.`, `""`, the working folder and its ancestors are refused;
  * qcsim replaces or removes only a file it can show it wrote: one the manifest lists whose size
    and SHA-256 still match. A file that changed since is the user's now and stays (if a new
    output needs its name, the command stops before anything moves). A manifest that is not one
    of qcsim's (a malformed entry, a path that leaves the folder) is one line, exit 2;
  * qcsim never writes, replaces or removes anything through a symbolic link: a folder holding
    one anywhere below it is refused (qcsim makes none), every file is written under a fresh
    temporary name and renamed into place (a rename replaces a name, never a link's target);
  * one command at a time writes a folder: it holds the folder's lock (`.qcsim.lock`, through
    filelock) from the check to the end; a second command gets one line, exit 2;
  * everything is checked (`check_output_dir`, `check_output_file`) before any simulation runs,
    then written to a temporary folder inside the target (`.qcsim-PID-XXXXXXXX.tmp`: a short
    name, so any target name the file system allows works) and moved into place only when
    complete, with SIGINT held back; a failure while moving puts every file back. A temporary
    left by a killed command (its PID is dead) is removed by the next command into that folder;
  * a recording (`--rrd`) outside the output folder may replace only a Rerun recording that qcsim
    wrote (its application id starts with "qcsim"); inside the output folder it is one of its files.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import hashlib
import json
import os
import pathlib
import platform
import re
import secrets
import shutil
import signal
import stat
import threading

from qcsim.errors import QcsimInputError

MANIFEST = "qcsim-manifest.json"
MANIFEST_FORMAT = 2
LOCK = ".qcsim.lock"
_RRD_MAGIC = b"RRF2"
# qcsim's temporary names: its PID (a dead one marks a leftover) and 8 random characters.
_TEMPORARY = re.compile(r"\.qcsim-(\d{1,9})-[0-9a-z]{8}\.tmp(\.rrd)?")
_HASH = re.compile(r"[0-9a-f]{64}")


def versions() -> dict:
    """The versions that made an output: qcsim, its engine and numerics, Python."""
    import mujoco
    import numpy
    import scipy

    from qcsim._version import __version__

    return {"qcsim": __version__, "mujoco": mujoco.__version__, "numpy": numpy.__version__,
            "scipy": scipy.__version__, "python": platform.python_version()}


@dataclasses.dataclass
class OutputDir:
    """A checked, locked output folder: `path` (absolute), the flag that named it, the command, the
    manifest as qcsim last wrote it (None for a new or empty folder) and `owned`: the files qcsim can
    show it wrote there ({relative POSIX path: {"size", "sha256"}}). `release()` gives the lock back
    (and removes a folder the check made, if nothing was written into it)."""

    path: pathlib.Path
    flag: str
    command: str
    manifest: dict | None = None
    owned: dict = dataclasses.field(default_factory=dict)
    lock: object = None
    made: list = dataclasses.field(default_factory=list)
    lock_made: bool = False   # the lock file is this command's: it goes again unless outputs came
    wrote: bool = False      # something of this command's is in the folder now

    @property
    def listed(self) -> tuple:
        """Every file the manifest names (changed ones and ones being written included)."""
        return tuple(sorted(self.manifest["files"])) if self.manifest else ()

    def release(self) -> None:
        if self.lock is None:
            return
        if self.lock_made and not self.wrote:  # unlinked while held: a newcomer makes a new one
            with contextlib.suppress(OSError):
                (self.path / LOCK).unlink()
        self.lock.release()
        self.lock = None
        _remove_made(self.made)
        with contextlib.suppress(ValueError):
            _HELD.remove(self)


_HELD: list[OutputDir] = []


def release_all() -> None:
    """Give back every folder lock this process still holds (the command line's last step)."""
    for target in list(_HELD):
        target.release()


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


def _check_name_lengths(path: pathlib.Path, flag: str, names=()) -> None:
    """Every name qcsim will make fits the file system (checked now, not after the simulation)."""
    existing = next((p for p in path.parents if p.is_dir()), pathlib.Path("/"))
    try:
        limit = os.pathconf(existing, "PC_NAME_MAX")
    except (OSError, ValueError):
        limit = 255
    for name in (path.name, *(part for n in names for part in pathlib.PurePosixPath(n).parts)):
        if len(os.fsencode(name)) > limit:
            raise QcsimInputError(flag, str(path), f"names of at most {limit} bytes ({name[:40]}… has "
                                                   f"{len(os.fsencode(name))})")


def _link_below(folder: pathlib.Path) -> pathlib.Path | None:
    """The first symbolic link anywhere below `folder` (links are never followed), or None."""
    for root, dirs, files in os.walk(folder):
        for name in dirs + files:
            if os.path.islink(os.path.join(root, name)):
                return pathlib.Path(root, name)
    return None


def _refuse_links(folder: pathlib.Path, flag: str) -> None:
    link = _link_below(folder)
    if link is not None:
        raise QcsimInputError(flag, str(folder), f"a folder without symbolic links ({link} is one; qcsim never "
                                                 "writes through a link and makes none); nothing was changed")


def digest(path: pathlib.Path, size: int | None = None) -> dict:
    """{"size": bytes, "sha256": hex} of a regular file (of its first `size` bytes, if given), read
    without following a link."""
    fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    with os.fdopen(fd, "rb") as f:
        if not stat.S_ISREG(os.fstat(f.fileno()).st_mode):
            raise OSError(f"{path} is not a regular file")
        if size is None:
            return {"size": os.fstat(f.fileno()).st_size, "sha256": hashlib.file_digest(f, "sha256").hexdigest()}
        h, left = hashlib.sha256(), size
        while left > 0 and (block := f.read(min(left, 1 << 20))):
            h.update(block)
            left -= len(block)
        return {"size": size - left, "sha256": h.hexdigest()}


def _matches(path: pathlib.Path, records) -> dict | None:
    """The record among `records` that the file at `path` still matches (size first, then SHA-256;
    a `prefix` record, of a file qcsim appends to, matches its first `size` bytes)."""
    try:
        info = os.lstat(path)
    except OSError:
        return None
    if not stat.S_ISREG(info.st_mode):
        return None
    for r in records:
        if r and (r["size"] == info.st_size or (r.get("prefix") and r["size"] <= info.st_size)):
            try:
                if digest(path, r["size"] if r.get("prefix") else None)["sha256"] == r["sha256"]:
                    return r
            except OSError:
                return None
    return None


def _valid_name(name) -> bool:
    if not isinstance(name, str) or not name or "\\" in name or "\x00" in name:
        return False
    try:
        os.fsencode(name)  # a lone surrogate names no file
    except UnicodeError:
        return False
    parts = pathlib.PurePosixPath(name).parts
    return (bool(parts) and not name.startswith("/") and pathlib.PurePosixPath(name).as_posix() == name
            and all(p not in (".", "..") for p in parts) and parts[0] not in (MANIFEST, LOCK)
            and not _TEMPORARY.fullmatch(parts[0]))


def _valid_record(record) -> bool:
    """A file's record: {"size", "sha256"}, and "prefix": true for a file its command appends to (a
    sweep's results.csv: a kill may have added rows after the record was written)."""
    return (isinstance(record, dict) and set(record) - {"prefix"} == {"size", "sha256"}
            and record.get("prefix", True) is True and isinstance(record["size"], int)
            and not isinstance(record["size"], bool) and record["size"] >= 0
            and isinstance(record["sha256"], str) and bool(_HASH.fullmatch(record["sha256"])))


def _no_duplicate_keys(pairs):
    keys = [k for k, _ in pairs]
    if len(set(keys)) != len(keys):
        raise ValueError(f"a key appears twice: {sorted(k for k in set(keys) if keys.count(k) > 1)[0]!r}")
    return dict(pairs)


def read_manifest(folder: pathlib.Path, flag: str = "--out") -> dict | None:
    """qcsim's manifest of `folder`, checked entry by entry; None if there is none. A manifest of
    an older qcsim (a list of names) owns nothing: its files cannot be shown to be qcsim's.
    Anything else is one line (QcsimInputError naming the entry), before anything moves."""
    path = folder / MANIFEST
    if not os.path.lexists(path):
        return None

    def bad(why):
        return QcsimInputError(flag, str(folder), f"a folder whose {MANIFEST} is qcsim's ({why}); nothing was changed")

    if os.path.islink(path) or not path.is_file():
        raise bad("it is not a regular file")
    try:
        data = json.loads(path.read_bytes().decode("utf-8"), object_pairs_hook=_no_duplicate_keys)
    except (OSError, ValueError, UnicodeDecodeError, RecursionError) as e:
        raise bad(f"it is not JSON: {str(e)[:200]}") from None
    if not isinstance(data, dict) or data.get("qcsim_manifest") not in (1, MANIFEST_FORMAT):
        raise bad("no qcsim_manifest format")
    files = data.get("files")
    if data["qcsim_manifest"] == 1 and isinstance(files, list):  # names without sizes or hashes
        files = {name: None for name in files}
    if not isinstance(files, dict):
        raise bad("files is not a table of names")
    for name, record in files.items():
        if not _valid_name(name):
            raise bad(f"entry {name!r} is not a relative path inside the folder")
        if not (record is None and data["qcsim_manifest"] == 1) and not _valid_record(record):
            raise bad(f"entry {name!r} has no valid size and sha256")
    previous = data.get("replaced", {})
    if not isinstance(previous, dict) or not all(n in files and _valid_record(r) for n, r in previous.items()):
        raise bad("replaced is not a table of listed files")
    kinds = {}
    for name in files:
        parts = name.split("/")
        for depth in range(len(parts)):
            prefix = "/".join(parts[:depth + 1]) if depth < len(parts) - 1 else name
            if kinds.setdefault(prefix, "file" if depth == len(parts) - 1 else "folder") != (
                    "file" if depth == len(parts) - 1 else "folder"):
                raise bad(f"{prefix!r} is listed both as a file and as a folder")
    return {**data, "files": files, "replaced": previous}


def _owned(folder: pathlib.Path, manifest: dict | None) -> dict:
    """The listed files that are still as qcsim wrote them (or as it wrote them before, for a
    commit that was cut short: its `replaced` records)."""
    if manifest is None:
        return {}
    owned = {}
    for name, record in manifest["files"].items():
        match = _matches(folder / name, [record, manifest["replaced"].get(name)])
        if match is not None:
            owned[name] = match
    return owned


def _is_dead(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except (PermissionError, OverflowError, ValueError):
        return False
    return False


def remove_stale_temporaries(folder: pathlib.Path) -> None:
    """qcsim's own temporaries in `folder` whose command is gone (a dead PID in their name)."""
    with contextlib.suppress(OSError):
        for entry in os.scandir(folder):
            m = _TEMPORARY.fullmatch(entry.name)
            if m is None or int(m.group(1)) == os.getpid() or not _is_dead(int(m.group(1))):
                continue
            if entry.is_dir(follow_symlinks=False):
                shutil.rmtree(entry.path, ignore_errors=True)  # never follows a link inside
            elif entry.is_file(follow_symlinks=False):  # a link or a FIFO of that name is not ours
                with contextlib.suppress(OSError):
                    os.unlink(entry.path)


def _temporary_name(suffix: str = "") -> str:
    alphabet = "0123456789abcdefghijklmnopqrstuvwxyz"
    return f".qcsim-{os.getpid()}-{''.join(secrets.choice(alphabet) for _ in range(8))}.tmp{suffix}"


def _lock(path: pathlib.Path, flag: str):
    """This folder's lock, held now or one line: another command is writing it."""
    import filelock

    lock = filelock.FileLock(path / LOCK, timeout=0)
    try:
        lock.acquire()
    except filelock.Timeout:
        raise QcsimInputError(flag, str(path), "a folder no other qcsim command is writing (one holds its lock "
                                               "now; wait for it to end); nothing was changed") from None
    except OSError as e:
        raise QcsimInputError(flag, str(path), f"a folder where qcsim can hold its lock {LOCK} "
                                               f"({e.strerror or e})") from None
    return lock


def _is_empty(path: pathlib.Path) -> bool:
    """Nothing in it but qcsim's lock and its temporaries."""
    return all(name == LOCK or _TEMPORARY.fullmatch(name) for name in os.listdir(path))


def check_output_dir(text, *, flag: str = "--out", command: str = "run", names=()) -> OutputDir:
    """Check an output folder before anything runs (see the module docstring) and take its lock
    (made, if it is new). `names` are the paths the command will write; one that exists and is
    not qcsim's is an error now. Give the lock back with `release()` (output_dir does)."""
    path = _absolute(text, flag)
    _check_name_lengths(path, flag, names)
    cwd = pathlib.Path.cwd().resolve()
    if str(text).strip() in (".", "./") or path.resolve() == cwd or path.resolve() in cwd.parents:
        raise QcsimInputError(flag, str(text), "a folder of its own, not the working folder or one of its parents")
    _check_parents(path, flag)
    if path.is_symlink():
        raise QcsimInputError(flag, str(path), "a folder, not a symbolic link")
    if path.exists():
        if not path.is_dir():
            raise QcsimInputError(flag, str(path), "a folder (this is an existing file; qcsim will not replace it)")
        if not os.access(path, os.W_OK | os.X_OK):
            raise QcsimInputError(flag, str(path), "a writable folder")
        if not _is_empty(path) and not os.path.lexists(path / MANIFEST):  # before the lock: it would add a file
            raise QcsimInputError(flag, str(path), "a new or empty folder, or one qcsim wrote (it holds files that "
                                                   f"are not qcsim's and has no {MANIFEST}); nothing was changed")
        if os.path.islink(path / LOCK):
            _refuse_links(path, flag)
    target = OutputDir(path, flag, command)
    try:
        with _interrupts_held():  # milliseconds: the folder, its lock and its record of both, or none of them
            target.made = _make_parents(path / LOCK)
            target.lock_made = not os.path.lexists(path / LOCK)
            target.lock = _lock(path, flag)
            _HELD.append(target)
        _inspect(target, names)
    except BaseException:
        target.release()
        _remove_made(target.made)
        raise
    return target


def _inspect(target: OutputDir, names) -> None:
    """Under the lock: no links, a manifest of qcsim's, what it owns, nothing of the user's in the way."""
    path, flag = target.path, target.flag
    remove_stale_temporaries(path)
    _refuse_links(path, flag)
    if _is_empty(path):
        return
    target.manifest = read_manifest(path, flag)
    if target.manifest is None:
        raise QcsimInputError(flag, str(path), "a new or empty folder, or one qcsim wrote (it holds files that "
                                               f"are not qcsim's and has no {MANIFEST}); nothing was changed")
    if target.manifest.get("command") != target.command:  # its files are another command's inputs, maybe
        raise QcsimInputError(flag, str(path), f"a new folder, or one of `qcsim {target.command}`'s own (this one "
                                               f"was written by `qcsim {target.manifest.get('command')}`); "
                                               "nothing was changed")
    target.owned = _owned(path, target.manifest)
    for name in names:
        _check_way(target, name, lambda n: n in target.owned)


_IN_THE_WAY = "(it exists and is not qcsim's, or changed since qcsim wrote it); nothing was changed"


def _check_way(target: OutputDir, name: str, ours) -> None:
    """`name` (a file, or a folder of files) can be written: every folder on its way is a folder,
    and a file already there is qcsim's (`ours(name)`)."""
    rel = pathlib.PurePosixPath(name)
    for part in (*rel.parents[:-1][::-1], rel):
        p = target.path / part
        if not os.path.lexists(p) or (p.is_dir() and not p.is_symlink()):
            continue
        if part != rel or not ours(name):
            raise QcsimInputError(target.flag, str(target.path), f"a folder where qcsim can write {name} "
                                                                 f"({part} {_IN_THE_WAY})")


@dataclasses.dataclass(frozen=True)
class OutputFile:
    """A checked output file. `inside` is its path relative to the output folder when it lies in
    it (then it is written as one of that folder's files), else None."""

    path: pathlib.Path
    flag: str
    inside: str | None = None


def is_qcsim_recording(path: pathlib.Path) -> bool:
    """A Rerun recording written by qcsim: a regular file (never a link) with the .rrd magic whose
    every store's application id starts with "qcsim" (read by Rerun's reader, in a child process)."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | getattr(os, "O_CLOEXEC", 0) | os.O_NONBLOCK)
    except OSError:
        return False
    with os.fdopen(fd, "rb") as f:
        if not stat.S_ISREG(os.fstat(f.fileno()).st_mode) or not f.read(4).startswith(_RRD_MAGIC):
            return False
    from qcsim.outputs.recording import application_ids

    ids = application_ids(path)
    return bool(ids) and all(i.startswith("qcsim") for i in ids)


def check_output_file(text, *, flag: str = "--rrd", out: OutputDir | None = None,
                      reserved=(), suffix: str = ".rrd") -> OutputFile:
    """Check a recording path before anything runs. `reserved` are names the command writes into
    `out` itself (a recording may not take one of them)."""
    path = _absolute(text, flag)
    _check_name_lengths(path, flag)
    _check_parents(path, flag)
    if path.is_dir() and not path.is_symlink():
        raise QcsimInputError(flag, str(path), "a file (this is a folder)")
    if suffix and path.suffix != suffix:
        raise QcsimInputError(flag, str(text), f"a file name ending in {suffix}")
    inside = None
    if out is not None and out.path in path.parents:
        inside = path.relative_to(out.path).as_posix()
        if inside == MANIFEST or pathlib.PurePosixPath(inside).parts[0] in set(reserved) or not _valid_name(inside):
            raise QcsimInputError(flag, str(path), f"a name that qcsim does not write itself in {out.path}")
        if os.path.lexists(path) and inside not in out.owned:
            raise QcsimInputError(flag, str(path), "a new file (this one exists and is not qcsim's)")
        return OutputFile(path, flag, inside)
    if path.is_symlink():
        raise QcsimInputError(flag, str(path), "a file, not a symbolic link (qcsim never writes through one)")
    if path.exists() and not is_qcsim_recording(path):
        raise QcsimInputError(flag, str(path), "a new file, or a recording qcsim wrote (this file is neither); "
                                               "nothing was changed")
    return OutputFile(path, flag, None)


@contextlib.contextmanager
def _interrupts_held():
    """Hold SIGINT and SIGTERM back while files are moved into place (the moves take milliseconds)."""
    if threading.current_thread() is not threading.main_thread() or not hasattr(signal, "pthread_sigmask"):
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _make_parents(path: pathlib.Path) -> list[pathlib.Path]:
    """Create the missing parents of `path`; return the ones made (deepest first)."""
    made = []
    for parent in path.parents:
        if parent.exists() or parent.is_symlink():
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
    """The files a command wrote into its temporary folder; a link or a special file there is refused."""
    out = []
    for p in folder.rglob("*"):
        if p.is_symlink() or not (p.is_file() or p.is_dir()):
            raise OSError(f"{p} is not a regular file (a link or a special file among the outputs)")
        if p.is_file():
            out.append(p.relative_to(folder).as_posix())
    return sorted(out)


def _make_temporary_dir(parent: pathlib.Path) -> pathlib.Path:
    while True:
        tmp = parent / _temporary_name()
        try:
            tmp.mkdir()
        except FileExistsError:
            continue
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o777 & ~umask)
        return tmp


def _temporary_file(parent: pathlib.Path, suffix: str = "") -> pathlib.Path:
    """A new, empty file of ours in `parent` (created exclusively: never an existing name or a link)."""
    while True:
        tmp = parent / _temporary_name(suffix)
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | getattr(os, "O_CLOEXEC", 0), 0o666)
        except FileExistsError:
            continue
        os.close(fd)
        return tmp


def write_json(path, data) -> None:
    with open(path, "w") as f:
        json.dump(data, f, indent=2, allow_nan=False)
        f.write("\n")


def manifest_document(target: OutputDir, files: dict, *, complete: bool, extra: dict | None = None,
                      replaced: dict | None = None) -> dict:
    """files: {name: {"size", "sha256"}, or None while it is being written}."""
    return {"qcsim_manifest": MANIFEST_FORMAT, "command": target.command, "complete": complete,
            "versions": versions(), "files": dict(sorted(files.items())),
            "replaced": dict(sorted((replaced or {}).items())),
            **(extra or {})}


def write_manifest(target: OutputDir, doc: dict) -> None:
    """The folder's manifest, replaced whole (a reader sees the old or the new one), and remembered
    as what the folder must still hold when the command commits."""
    replace_file(target, MANIFEST, lambda tmp: write_json(tmp, doc))
    target.manifest = read_manifest(target.path, target.flag)


def replace_file(target: OutputDir, name: str, write) -> None:
    """Write one file of qcsim's in place in a locked folder: `write(tmp)` fills a new temporary
    file beside it, which then replaces `name` (a file qcsim owns, or a new name; never a link)."""
    final = target.path / name
    if os.path.lexists(final) and (os.path.islink(final) or not final.is_file()):
        raise QcsimInputError(target.flag, str(target.path), f"a folder where qcsim can write {name} (it is not a "
                                                             "regular file); nothing was changed")
    tmp = _temporary_file(target.path)
    try:
        write(tmp)
        os.replace(tmp, final)
        target.wrote = True
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


def start_in_place(target: OutputDir, contents: dict, *, growing=(), extra: dict | None = None) -> None:
    """Files a command keeps in place while it runs (a sweep's results.csv and sweep.toml), written
    as new files (new inodes: another name a user gave the old file keeps its bytes). The manifest
    lists them before they move in, the files they replace too, so that a kill at any instant leaves
    a folder whose every file qcsim can show it wrote. contents: {name: text}; growing: the names an
    `Appender` will append to (their records are prefixes)."""
    temporaries, records = {}, {}
    try:
        for name, text in contents.items():
            final = target.path / name
            if os.path.lexists(final) and name not in target.owned:
                raise QcsimInputError(target.flag, str(target.path), f"a folder where qcsim can write {name} "
                                                                     f"({name} {_IN_THE_WAY})")
            temporaries[name] = _temporary_file(target.path)
            temporaries[name].write_bytes(text.encode("utf-8"))
            records[name] = {**digest(temporaries[name]), **({"prefix": True} if name in growing else {})}
        others = {n: r for n, r in target.owned.items() if n not in contents}
        replaced = {n: target.owned[n] for n in contents if n in target.owned}
        write_manifest(target, manifest_document(target, {**others, **records}, complete=False, extra=extra,
                                                 replaced=replaced))
        target.owned = {**others, **records}
        for name, tmp in temporaries.items():
            os.replace(tmp, target.path / name)
        write_manifest(target, manifest_document(target, target.owned, complete=False, extra=extra))
    finally:
        for tmp in temporaries.values():
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()


class Appender:
    """Text appended to a file `start_in_place` made (never through a link): each `append` is
    written, flushed to disk, then recorded in the manifest (the file's size and SHA-256 so far, as a
    prefix: a kill between the two leaves one batch more than the record, still qcsim's)."""

    def __init__(self, target: OutputDir, name: str, *, extra: dict | None = None):
        self.target, self.name, self.extra = target, name, extra
        record = target.owned[name]
        flags = os.O_WRONLY | os.O_APPEND | os.O_NOFOLLOW | getattr(os, "O_CLOEXEC", 0)
        self.fd = os.open(target.path / name, flags)
        with open(target.path / name, "rb") as f:  # the file as recorded: it is ours
            self.hash = hashlib.sha256(f.read(record["size"]))
        self.size = record["size"]

    def append(self, text: str) -> None:
        data = text.encode("utf-8")
        view = memoryview(data)
        while view:
            view = view[os.write(self.fd, view):]
        os.fsync(self.fd)
        self.hash.update(data)
        self.size += len(data)
        self.target.owned[self.name] = {"size": self.size, "sha256": self.hash.hexdigest(), "prefix": True}
        write_manifest(self.target, manifest_document(self.target, self.target.owned, complete=False, extra=self.extra))

    def close(self) -> None:
        os.close(self.fd)

    def __enter__(self) -> Appender:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


@contextlib.contextmanager
def output_dir(target: OutputDir, *, extra: dict | None = None, kept=()):
    """Yield a temporary folder inside `target.path`; when the block completes, its files replace
    qcsim's files in the target (see the module docstring). On error nothing in the target changes.
    kept: files the command wrote in place itself (a sweep's results.csv), listed with their hashes.
    The folder's lock is given back at the end."""
    try:
        tmp = _make_temporary_dir(target.path)
        try:
            yield tmp
            files = _files_under(tmp)
            if MANIFEST in files or LOCK in files:
                raise QcsimInputError(target.flag, str(target.path), f"outputs that do not include {MANIFEST}")
            with _interrupts_held():
                _commit(target, tmp, files, extra, kept)
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
    finally:
        target.release()


def _commit(target: OutputDir, tmp: pathlib.Path, files, extra, kept) -> None:
    """Move `files` from `tmp` into the locked target; every step undone if one fails."""
    path = target.path
    if _link_below(path) is not None or read_manifest(path, target.flag) != target.manifest:
        raise QcsimInputError(target.flag, str(path), "a folder that did not change while qcsim ran (its manifest "
                                                      "or links changed); nothing was changed")
    owned = _owned(path, target.manifest)  # again: a file changed during the run is the user's now
    new = {name: digest(tmp / name) for name in files}
    for name in files:  # a file or folder of the user's in the way: stop before anything moves
        _check_way(target, name, lambda n: n in owned)
        if (path / name).is_dir():
            raise QcsimInputError(target.flag, str(path),
                                  f"a folder where qcsim can write {name} ({name} {_IN_THE_WAY})")
    kept_records = {name: digest(path / name) for name in kept}
    old_doc, wrote_before = target.manifest, target.wrote
    old_bytes = (path / MANIFEST).read_bytes() if old_doc is not None else None
    set_aside = sorted(set(owned) - set(kept))  # every old file of qcsim's: replaced or removed
    write_manifest(target, manifest_document(target, {**owned, **new, **kept_records}, complete=False,
                                             extra=extra, replaced={n: owned[n] for n in files if n in owned}))
    backup = tmp / ".replaced"
    moved_old, moved_new, made = [], [], []
    try:
        for name in set_aside:
            (backup / name).parent.mkdir(parents=True, exist_ok=True)
            os.replace(path / name, backup / name)
            moved_old.append(name)
        for name in files:
            for parent in pathlib.PurePosixPath(name).parents[:-1][::-1]:
                if not (path / parent).is_dir():
                    (path / parent).mkdir()
                    made.append(path / parent)
            os.replace(tmp / name, path / name)
            moved_new.append(name)
    except BaseException:
        for name in reversed(moved_new):
            with contextlib.suppress(OSError):
                os.replace(path / name, tmp / name)
        for folder in reversed(made):
            with contextlib.suppress(OSError):
                folder.rmdir()
        for name in moved_old:
            with contextlib.suppress(OSError):
                (path / name).parent.mkdir(parents=True, exist_ok=True)
                os.replace(backup / name, path / name)
        with contextlib.suppress(OSError, QcsimInputError):
            if old_bytes is None:
                (path / MANIFEST).unlink()
            else:  # the manifest as it was, byte for byte
                replace_file(target, MANIFEST, lambda tmp: tmp.write_bytes(old_bytes))
        target.manifest, target.wrote = old_doc, wrote_before
        raise
    for name in set_aside:  # folders left empty by qcsim's own files, deepest first
        if name in new:
            continue
        for parent in pathlib.PurePosixPath(name).parents[:-1]:
            with contextlib.suppress(OSError):
                (path / parent).rmdir()
    write_manifest(target, manifest_document(target, {**new, **kept_records}, complete=True, extra=extra))


@contextlib.contextmanager
def output_file(target: OutputFile | None):
    """Yield a temporary path beside `target.path` and a commit function; an error before the commit
    removes the temporary file (and folders made for it). None yields (None, a no-op)."""
    if target is None:
        yield None, lambda: None
        return
    made = _make_parents(target.path)
    remove_stale_temporaries(target.path.parent)
    tmp = _temporary_file(target.path.parent, target.path.suffix)
    done = []

    def commit():
        if target.path.is_symlink() or (target.path.exists() and not is_qcsim_recording(target.path)):
            raise QcsimInputError(target.flag, str(target.path), "a new file, or a recording qcsim wrote (it "
                                                                 "changed while qcsim ran); nothing was changed")
        with _interrupts_held():
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(tmp, 0o666 & ~umask)
            os.replace(tmp, target.path)
        done.append(True)

    try:
        yield tmp, commit
    finally:
        if not done:
            tmp.unlink(missing_ok=True)
            _remove_made(made)


def write_columns_csv(path, columns: dict) -> None:
    """One column per signal; the header names each column with its unit (e.g. `z1_m`)."""
    names = list(columns)
    n = len(columns[names[0]]) if names else 0
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(names)
        for i in range(n):
            writer.writerow([repr(float(columns[name][i])) for name in names])
