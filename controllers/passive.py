"""Method C of the paper: the passive suspension, u = 0."""

from __future__ import annotations

from .base import Measurement


class PassiveController:
    """Commands no force: the rig's springs and damper alone (paper, Method C)."""

    signal_names: tuple[str, ...] = ()
    uses_acceleration = False

    def reset(self) -> None:
        pass

    def __call__(self, measurement: Measurement) -> float:
        return 0.0

    def signals(self) -> tuple[float, ...]:
        return ()
