"""qcsim: the quarter-car active-suspension rig of Yoshimura et al., simulated in MuJoCo.

Modules: params (RigParameters), model (the MJCF), equations (eq. 1, 6-8), analytic (scipy
eq. 2-5), roads, simulators, simulation (the loop), metrics, config, experiments, output, cli, bench;
the control laws are qcsim.controllers (the repository's controllers/ folder).
"""

__version__ = "0.1.0"
