"""Studies built on runs: the paper's numbers, calibration, tuning, the reproduction, sweeps, the benchmark."""
