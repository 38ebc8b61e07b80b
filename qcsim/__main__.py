"""`python -m qcsim`: the qcsim command line."""

from qcsim.cli import entry

entry()
