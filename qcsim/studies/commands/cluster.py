"""A Dask cluster as a concurrent.futures executor, for the commands that take `--scheduler`
(sweep, benchmark): one line naming the flag when Dask is missing or nobody answers."""

from __future__ import annotations

import contextlib

from qcsim.errors import QcsimInputError


@contextlib.contextmanager
def dask_executor(address: str | None):
    """Yield the executor of a Dask client connected to `address` (None: yield None); the client is
    closed afterwards."""
    if not address:
        yield None
        return
    try:
        from dask.distributed import Client
    except ImportError:
        raise QcsimInputError("--scheduler", address, "needs Dask: pip install 'dask[distributed]'") from None
    try:
        client = Client(address, timeout="10s")
    except (OSError, TimeoutError, ValueError) as e:
        raise QcsimInputError("--scheduler", address, f"the address of a running Dask scheduler ({e})") from None
    try:
        yield client.get_executor()
    finally:
        client.close()
