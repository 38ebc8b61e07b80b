"""qcsim: the quarter-car active-suspension rig of Yoshimura et al., simulated in MuJoCo.

The Python API (docs/python-api.md): `run`, `run_batch`, `sweep`, `reproduce`, `benchmark` and `record`,
their `Result`, and `config` to check settings; `linear_model` and `closed_loop_model`, python-control models
(docs/linear-models.md); `qcsim.figures` draws the paper's figures as matplotlib figures;
`import qcsim.gym` registers the Gymnasium environment "qcsim/QuarterCar-v0". A controller of your
own is a factory (see `Controller`, `Measurement` and `PlantDescription`).

Packages by layer: qcsim.rig (the rig and its physics), qcsim.sim (one run and batches),
qcsim.studies (reproduction, tuning, sweeps, benchmark), qcsim.outputs (files, figures,
recordings), qcsim.controllers (the control laws; the repository's controllers/ folder), and
qcsim.cli on top. Imports run one way, bottom to top: errors, lifetime and _version; then
controllers and outputs side by side (neither imports the other, nor anything above: the
controllers are pure numpy, the writers take plain data); rig; sim; gym; studies; api; cli and
this package's lazy names. tests/test_import_graph.py reads the graph from the source and holds
it to that order, with no circle.
"""

from qcsim._version import __version__

# The API is loaded when first used, so that `qcsim.cli` starts (and takes Ctrl-C) at once.
_NAMES = {"Result": "qcsim.api", "benchmark": "qcsim.api", "config": "qcsim.api", "record": "qcsim.api",
          "reproduce": "qcsim.api", "linear_model": "qcsim.api", "closed_loop_model": "qcsim.api",
          "run": "qcsim.api", "run_batch": "qcsim.api", "sweep": "qcsim.api",
          "Controller": "qcsim.controllers.base", "Measurement": "qcsim.controllers.base",
          "PlantDescription": "qcsim.controllers.design_model", "QcsimInputError": "qcsim.errors",
          "RunConfig": "qcsim.sim.config"}

_NAMES["QcsimWarning"] = "qcsim.errors"  # what qcsim.run warns of (warnings.warn)

__all__ = [*sorted(_NAMES), "figures", "__version__"]


def __getattr__(name):
    import importlib

    if name == "figures":  # matplotlib loads only when figures are wanted
        return importlib.import_module("qcsim.outputs.figures")
    if name in _NAMES:
        value = getattr(importlib.import_module(_NAMES[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'qcsim' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))
