"""The interface between a control law and whatever plant it drives.

A controller is any object with:
  * `reset()`: forget all state, before a run;
  * `__call__(measurement) -> float`: one call per control period Δt, returning the force u to
    command, in newtons (+u on the car body m1, −u on the wheel m2, eq. 2-3);
  * `signal_names`: names (with units) of internal signals it exposes, and `signals()`: their
    values after the last call, recorded beside the plant signals (for instance s, u_E, ŵ);
  * optionally `uses_acceleration = False`: it never reads the accelerometer (S1), so the engine
    need not compute it before each call (the Measurement then carries 0.0 there).

What qcsim checks (qcsim.sim.plugins.check_interface, qcsim.sim.simulation.PerRigControllers):
before a run, that `signal_names` is a tuple or list of distinct, non-empty, printable names
without commas, quotes or outer spaces (at most 100 characters), none of them a column of the
rig's own (time_s, z1_m, u_applied_N, u_command_N, ...: they would overwrite its data), and
that `uses_acceleration` is True or False; a failure is one line naming the controller. During
a run, `__call__` must return a real number (int, float, a numpy real scalar or 0-d array; a
bool, text, complex or None is refused, never converted) and `signals()` a tuple, list or 1-d
array of exactly len(signal_names) real numbers; a controller that breaks this, or raises in
reset() or __call__ (any exception, sys.exit() included), ends its run there, reported with
the time and the reason. KeyboardInterrupt is Ctrl-C: it stops everything.
"""

from __future__ import annotations

import dataclasses
from typing import Protocol


@dataclasses.dataclass(frozen=True)
class Measurement:
    """What the rig's sensors report at one sampling instant (paper, section 2: S1-S6, S7-S8).

    Attributes:
      t_s: time, s.
      acc_z1_m_per_s2: car body acceleration z̈1 (accelerometer S1, gravity removed), m/s².
      vel_z1_m_per_s, vel_z2_m_per_s: body and wheel velocities ż1, ż2 (S2, S3), m/s.
      z1_m, z2_m: body and wheel displacements (encoders S4, S5), m.
      u_applied_N: force the pneumatic actuator applies now (after the delay), N.
      w_true_m: the true road w = f_e/K; for "observer off" runs only (the paper estimates it).
    """

    t_s: float
    acc_z1_m_per_s2: float
    vel_z1_m_per_s: float
    z1_m: float
    vel_z2_m_per_s: float
    z2_m: float
    u_applied_N: float
    w_true_m: float


def measurement_of(t_s, acc_z1_m_per_s2, vel_z1_m_per_s, z1_m, vel_z2_m_per_s, z2_m, u_applied_N, w_true_m):
    """Measurement(...) without the frozen dataclass's __init__ (one object.__setattr__ a field): an
    equal object at a third of the cost, made once a control tick for each user's controller."""
    measurement = object.__new__(Measurement)
    object.__setattr__(measurement, "__dict__", {
        "t_s": t_s, "acc_z1_m_per_s2": acc_z1_m_per_s2, "vel_z1_m_per_s": vel_z1_m_per_s, "z1_m": z1_m,
        "vel_z2_m_per_s": vel_z2_m_per_s, "z2_m": z2_m, "u_applied_N": u_applied_N, "w_true_m": w_true_m})
    return measurement


class Controller(Protocol):
    """What qcsim calls once per control period Δt (module docstring): reset(), __call__(Measurement)
    -> commanded force u in N, signal_names and signals(); optionally uses_acceleration = False."""

    signal_names: tuple[str, ...]

    def reset(self) -> None: ...

    def __call__(self, measurement: Measurement) -> float: ...

    def signals(self) -> tuple[float, ...]: ...
