"""`python -m qcsim`: the qcsim command line."""

from qcsim.cli import main

raise SystemExit(main())
