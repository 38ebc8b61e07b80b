"""What `qcsim reproduce` produces, per road, and the settings it runs beside the defaults."""

from __future__ import annotations

from qcsim.sim.threads import available_cores
from qcsim.studies import paper

ROADS = {
    "sine": {"table": "Table 1", "file": "table1_sine", "paper": paper.TABLE_1_SINE,
             "road": paper.ROADS["sine"], "figs": ("Fig. 2", "Fig. 3", "Fig. 4"),
             "fig_files": ("fig2_sine_acceleration.png", "fig3_sine_spectral_density.png",
                           "fig4_sine_road_estimate.png")},
    "random": {"table": "Table 2", "file": "table2_random", "paper": paper.TABLE_2_RANDOM,
               "road": paper.ROADS["random"], "figs": ("Fig. 5", "Fig. 6", "Fig. 7"),
               "fig_files": ("fig5_random_acceleration.png", "fig6_random_spectral_density.png",
                             "fig7_random_road_estimate.png")},
}

# The two Assumed departures from the printed rig and design, each undone in turn (run as printed).
PRINTED_VARIANTS = {
    "continuous": {"controller": {"design": "continuous"}},  # eq. 10 as printed
    "undamped_table": {"rig": {"c3_table_Ns_per_m": 0.0}},   # eq. 4 as printed
}

NTHREAD = min(2, available_cores())  # MuJoCo threads for the batches: two (the 2-core machines this runs on), fewer
# where the process has fewer cores (threads beyond the cores only wait for each other)

# The transmissibility of B and C from the sampled-loop model (qcsim.studies.frequency), beside Figs 2-7.
TRANSMISSIBILITY_FIGURE = "fig8_transmissibility.png"

# What `qcsim reproduce` writes at the top of its folder (checked against the user's files first).
OUTPUT_NAMES = (*[f"{spec['file']}.{ext}" for spec in ROADS.values() for ext in ("md", "csv", "json")],
                *[name for spec in ROADS.values() for name in spec["fig_files"]],
                *[name.replace(".png", ".svg") for spec in ROADS.values() for name in spec["fig_files"]],
                TRANSMISSIBILITY_FIGURE, TRANSMISSIBILITY_FIGURE.replace(".png", ".svg"),
                "reproduce.rrd", "summary.json", "report.md", "settings", "explain.json",
                # under --explain: the engine's stepped sines (qcsim.studies.frequency.write_outputs)
                "frequency_response.csv", "frequency_response.json")
