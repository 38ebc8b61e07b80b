"""qcsim: the quarter-car active-suspension rig of Yoshimura et al., simulated in MuJoCo.

The Python API (README, "Python"): `run`, `run_batch`, `sweep`, `reproduce` and `record`, their `Result`, and
`config` to check settings; `qcsim.figures` draws the paper's figures as matplotlib figures;
`import qcsim.gym` registers the Gymnasium environment "qcsim/QuarterCar-v0". A controller of your
own is a factory (see `Controller`, `Measurement` and `PlantDescription`).

Packages by layer: qcsim.rig (the rig and its physics), qcsim.sim (one run and batches),
qcsim.studies (reproduction, tuning, sweeps, benchmark), qcsim.outputs (files, figures,
recordings), qcsim.controllers (the control laws; the repository's controllers/ folder), and
qcsim.cli on top.
"""

__version__ = "0.1.0"

from qcsim.api import Result, config, record, reproduce, run, run_batch, sweep  # noqa: E402
from qcsim.controllers.base import Controller, Measurement  # noqa: E402
from qcsim.controllers.design_model import PlantDescription  # noqa: E402
from qcsim.errors import QcsimInputError  # noqa: E402
from qcsim.sim.config import RunConfig  # noqa: E402

__all__ = ["Controller", "Measurement", "PlantDescription", "QcsimInputError", "Result", "RunConfig", "config",
           "figures", "record", "reproduce", "run", "run_batch", "sweep", "__version__"]


def __getattr__(name):
    if name == "figures":  # matplotlib loads only when figures are wanted
        from qcsim.outputs import figures

        return figures
    raise AttributeError(f"module 'qcsim' has no attribute {name!r}")
