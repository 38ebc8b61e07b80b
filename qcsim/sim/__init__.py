"""One run and batches of runs: settings, the loop, the wiring of a run, the batch engine, metrics."""
