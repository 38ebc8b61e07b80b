"""qcsim: the quarter-car active-suspension rig of Yoshimura et al., simulated in MuJoCo.

Packages by layer: qcsim.rig (the rig and its physics), qcsim.sim (one run and batches),
qcsim.studies (reproduction, tuning, sweeps, benchmark), qcsim.outputs (files, figures,
recordings), qcsim.controllers (the control laws; the repository's controllers/ folder), and
qcsim.cli on top.
"""

__version__ = "0.1.0"
