"""Writing results: everything goes to a temporary folder beside the target, moved into place
only when complete, so a failed or interrupted run never leaves a half-written directory."""

from __future__ import annotations

import contextlib
import csv
import json
import os
import pathlib
import shutil
import tempfile


@contextlib.contextmanager
def atomic_directory(target: str | os.PathLike):
    """Yield a temporary directory; on success it replaces `target`, on error it is removed."""
    target = pathlib.Path(target).resolve()
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = pathlib.Path(tempfile.mkdtemp(prefix=f".{target.name}.tmp-", dir=target.parent))
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o777 & ~umask)  # mkdtemp makes it private; the result is an ordinary folder
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    old = None
    if target.exists():
        old = target.parent / f".{target.name}.old-{os.getpid()}"
        os.replace(target, old)
    os.replace(tmp, target)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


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
