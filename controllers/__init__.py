"""Control laws, observer and predictor for the quarter-car rig: pure numpy and scipy.

Nothing here imports MuJoCo, Rerun or `qcsim`: controllers receive the plant description
(parameters, A, b, F) as arguments, and talk to the simulation only through `Measurement`.
"""

from .base import Controller, Measurement
from .passive import PassiveController

__all__ = ["Controller", "Measurement", "PassiveController"]
