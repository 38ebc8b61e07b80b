"""qcsim's version, the one place it is written (pyproject.toml reads it for the distribution).

A module of its own so that a writer can stamp an output with it without importing the package's
API (`qcsim/__init__.py` re-exports it as `qcsim.__version__`).
"""

__version__ = "0.1.0"
