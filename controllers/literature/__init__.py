"""The literature's controllers, shipped as plug-ins (entry points of the group `qcsim.controllers`).

Each module holds one factory `Name(plant: PlantDescription, **options)` returning a controller of
the `qcsim.controllers.base` interface; `qcsim run --controller NAME` runs it by its entry point:

  skyhook     u = −c_sky·ż1: a damper from the body to the sky (Karnopp, 1974).
  groundhook  u = +c_gnd·ż2: a damper from the wheel to the ground.
  hybrid      u = −α·c_sky·ż1 + (1 − α)·c_gnd·ż2: the blend of the two (Ahmadian's hybrid).
  pid         u = −(Kp·e + Ki·∫e + Kd·ė), e = ż1: PID on the body velocity, discrete at Δt.
  lqg         a Kalman filter on S2-S5 (no road knowledge) and the sampled-data LQ gain of eq. 8
              on the state predicted over the pneumatic delay, designed with python-control.
  hinf        H∞ (python-control's hinfsyn with slycot) on ż1, z1 − z2 and ż2, the delay exact in
              a discrete design; weights on body acceleration, travel and force.
  mpc         model predictive control, a QP (OSQP) each period: the force limit a hard
              constraint, the delay line in the prediction, optional road preview (from Python).

Every linear one offers `linear_form()`: the discrete controller at Δt before clipping,
ξ[k+1] = Ac ξ[k] + Bc y[k], u[k] = Cc ξ[k] + Dc y[k], with y = [acc_z1, vel_z1, z1, vel_z2, z2,
u_applied] (the `Measurement` fields in that order, SI units). python-control, slycot and
OSQP are imported inside the factories only, so importing this package stays light.
"""
