"""qcsim: the quarter-car active-suspension rig of Yoshimura et al., simulated in MuJoCo.

Modules: params (RigParameters), model (the MJCF), equations (eq. 1, 6-8), analytic (scipy
eq. 2-5), roads, plants, simulation (the loop), metrics, config, experiments, output, cli, bench.
"""

__version__ = "0.1.0"
