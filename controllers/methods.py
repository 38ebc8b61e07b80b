"""The paper's methods, the one list of them: each method's letter, its law, its label and its colour.

  A  sliding mode (proposed): u_s = −u_s*(|u_E| + ε)·sign(s), eq. 14 on the predicted state (eq. 24)
  B  LQ: u = −gᵀx̂ (eq. 9) with the gain of eq. 10
  C  passive: u = 0
  D  conventional sliding mode: u_E,lin − k_sw·s/(|s| + δ) (ref. [8]; controllers.laws)

Every part of qcsim that names a method reads this table: the settings (which words `run.method`
takes), the batch engine (each rig's law code in the pipeline's method array), the single-run
controllers, the reproduction's tables, the figures' line colours and legends, and the Rerun
recordings' colours (the same colour, as RGB). A new built-in method is one row here (and its law
in controllers.laws and controllers.pipeline when it brings a new one).
"""

from __future__ import annotations

import dataclasses

from . import laws
from .passive import PassiveController
from .pipeline import ConventionalSlidingModeController, LQController, SlidingModeController


@dataclasses.dataclass(frozen=True)
class Method:
    """A built-in method: `letter` (the settings' word), `law` (its code in the pipeline's method
    array, controllers.laws), `controller` (the single-run controller class: a pipeline of N = 1,
    or PassiveController), `label` (legend text after the letter), `color` (matplotlib hex)."""

    letter: str
    law: int
    controller: type
    label: str
    color: str

    @property
    def legend(self) -> str:
        """What a figure's legend says: `A: sliding mode (proposed)`."""
        return f"{self.letter}: {self.label}"

    @property
    def rgb(self) -> tuple[int, int, int]:
        """The colour as 8-bit RGB (what Rerun takes), the same colour as `color`."""
        return tuple(int(self.color[i:i + 2], 16) for i in (1, 3, 5))

    @property
    def passive(self) -> bool:
        return self.law == laws.PASSIVE


METHODS: dict[str, Method] = {m.letter: m for m in (
    Method("A", laws.SLIDING_MODE, SlidingModeController, "sliding mode (proposed)", "#d62728"),
    Method("B", laws.LQ, LQController, "LQ", "#1f77b4"),
    Method("C", laws.PASSIVE, PassiveController, "passive", "#7f7f7f"),
    Method("D", laws.CONVENTIONAL_SLIDING_MODE, ConventionalSlidingModeController, "conventional sliding mode",
           "#2ca02c"),
)}
LETTERS = tuple(METHODS)
