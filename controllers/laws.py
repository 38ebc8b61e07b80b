"""The control laws of Methods B (LQ, eq. 9), A (the paper's sliding mode, eq. 11-14, 24) and D
(conventional sliding mode, ref. [8]), as functions of the predicted state's quantities; every
argument may be an array with one row per rig (controllers.pipeline evaluates them for N rigs) or,
for one rig, Python floats (vectors as lists), with the same bits (controllers.rowwise).

Method D, the law chosen for "the equivalent control adds to the non-linear switching control":
  u_D = u_E,lin − k_sw · s / (|s| + δ)     (δ = 0: the pure switching term −k_sw·sign(s)),
  u_E,lin = −(gᵀb)⁻¹ gᵀA x̂, the equivalent control (eq. 12) of the linear design model.
Why the linear model for D: with F(x̂) of eq. 6, u_E cancels the bump springs k1' through a state
predicted 40 ms ahead by the linear model; added to the force directly, that delayed negative
stiffness diverged on the 3-DOF rig within 1-2 s on both roads for every k_sw and δ tried.
Method A only takes the magnitude |u_E| (sign from s), and keeps eq. 12 with F as printed.
D slides on the configured design's surface. The sampled-data design's (the default) is
non-minimum-phase (u → s has a zero in the right half-plane; tests/test_controllers.py computes
it): ideal sliding would let that slow mode grow; on the rig the delay and the bump springs keep
it bounded, which is part of why D loses to B.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .observer import PAPER_T
from .rowwise import dot, sign

# One code per law, passive (u = 0) included: the pipeline's method array holds these
# (controllers.methods gives each method letter its law).
SLIDING_MODE, LQ, CONVENTIONAL_SLIDING_MODE, PASSIVE = 0, 1, 2, 3


@dataclasses.dataclass(frozen=True)
class ControlSettings:
    """Paper's section 6 values as defaults. observer: "on" (eq. 21-22) or "true" (the true road)."""

    us_star: float = 1.01
    epsilon_N: float = 0.01
    T: tuple = PAPER_T
    switch_gain_N: float = 20.0
    boundary_layer: float = 0.0
    observer: str = "on"
    predictor: str = "exact"


def sliding_variable(g, x_hat):
    """s = gᵀx̂ (eq. 11), N; g and x̂ (..., 5)."""
    return dot(g, x_hat)


def equivalent_control(linear, q_bump, bump, gb):
    """u_E = −(gᵀb)⁻¹ gᵀF(x̂) (eq. 12), with gᵀF(x̂) = (Aᵀg)ᵀx̂ + (−g1/m1 + g3/m2)·f_bump: `linear` is
    (Aᵀg)ᵀx̂, `bump` the bump springs' force of eq. 1 at the predicted z1 − z2."""
    return -(linear + q_bump * bump) / gb


def lq(s):
    """Method B: u = −gᵀx̂ = −s (eq. 9)."""
    return -s


def sliding_mode(u_E, s, us_star, epsilon_N):
    """Method A: u_s = −u_s*(|u_E| + ε)·sign(s) (eq. 14, on x̂: eq. 24)."""
    return -us_star * (abs(u_E) + epsilon_N) * sign(s)


def conventional_sliding_mode(linear, gb, s, switch_gain_N, boundary_layer):
    """Method D: u_E,lin − k_sw·s/(|s| + δ), the pure sign(s) where δ = 0 (module docstring)."""
    if type(s) is float:
        switch = sign(s) if boundary_layer == 0 else s / (abs(s) + boundary_layer)
    else:
        switch = np.where(boundary_layer == 0, np.sign(s),
                          s / (np.abs(s) + np.where(boundary_layer == 0, 1.0, boundary_layer)))
    return -linear / gb - switch_gain_N * switch


def command(method, u_A, s, u_D):
    """Each rig's law by its law code (passive rigs get 0); every law is evaluated."""
    return np.where(method == SLIDING_MODE, u_A, np.where(method == LQ, lq(s),
                    np.where(method == CONVENTIONAL_SLIDING_MODE, u_D, 0.0)))
