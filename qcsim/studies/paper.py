"""The paper's published numbers (Tables 1-2, section 6), every one labelled Paper where used.

Rows, SI units: acc_z1 m/s², vel_z1 m/s, z1 m, susp (z1 − z2) m, tire (z2 − w) m, u N, J (eq. 8).
Method C has no u (passive). Method D is discussed in the text, without numbers.
"""

ROWS = ("acc_z1", "vel_z1", "z1", "susp", "tire", "u", "J")
ROW_LABELS = {"acc_z1": "z̈1 body acceleration [m/s²]", "vel_z1": "ż1 body velocity [m/s]",
              "z1": "z1 body displacement [m]", "susp": "z1 − z2 suspension [m]",
              "tire": "z2 − w tire deflection [m]", "u": "u active force [N]", "J": "J (eq. 8)"}

TABLE_1_SINE = {
    "A": {"acc_z1": 4.76e-1, "vel_z1": 1.35e-2, "z1": 8.78e-4, "susp": 9.61e-4, "tire": 2.77e-4, "u": 43.1, "J": 3.47e-4},
    "B": {"acc_z1": 5.21e-1, "vel_z1": 1.56e-2, "z1": 1.23e-3, "susp": 1.16e-3, "tire": 2.85e-4, "u": 32.1, "J": 3.70e-4},
    "C": {"acc_z1": 1.74, "vel_z1": 7.87e-2, "z1": 4.39e-3, "susp": 1.89e-2, "tire": 3.96e-4, "u": None, "J": 6.19e-3},
}
TABLE_2_RANDOM = {
    "A": {"acc_z1": 7.32e-1, "vel_z1": 1.89e-2, "z1": 1.59e-3, "susp": 1.66e-3, "tire": 4.64e-4, "u": 42.7, "J": 5.43e-4},
    "B": {"acc_z1": 7.55e-1, "vel_z1": 1.93e-2, "z1": 1.67e-3, "susp": 1.72e-3, "tire": 4.72e-4, "u": 43.2, "J": 5.60e-4},
    "C": {"acc_z1": 1.32, "vel_z1": 5.02e-2, "z1": 2.80e-3, "susp": 1.82e-3, "tire": 8.00e-4, "u": None, "J": 2.52e-3},
}

# Table 1's passive suspension entry, 1.89e-2 m, cannot be: q1·ż1² alone (1 × 0.0787²) already makes
# the printed J = 6.19e-3, and q2·(1.89e-2)² would add 3.6e-5 more. It reads like 1.89e-3 m.
TABLE_1_C_SUSP_ASSUMED = 1.89e-3

# The paper's two roads (section 6): a 4 Hz sine and a random road of 5 Hz bandwidth. Their
# amplitudes are not printed (qcsim.studies.calibrate finds them). The random road's seed is Assumed.
ROADS = {"sine": {"kind": "sine", "frequency_hz": 4.0}, "random": {"kind": "random", "bandwidth_hz": 5.0, "seed": 0}}
TABLES = {"sine": TABLE_1_SINE, "random": TABLE_2_RANDOM}
