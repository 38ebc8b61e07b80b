"""Sweeps and Monte Carlo: plan (the file format and its expansion), execute (batches, resume,
Ctrl-C), summary (statistics, Parquet, plots)."""

from qcsim.studies.sweep.execute import OUTPUT_NAMES, RESULT_FIELDS, completed_rows, prepare_sweep, run_sweep
from qcsim.studies.sweep.plan import SweepPlan, load_plan, plan_from_tables
from qcsim.studies.sweep.summary import summarise

__all__ = ["OUTPUT_NAMES", "RESULT_FIELDS", "SweepPlan", "completed_rows", "load_plan", "plan_from_tables",
           "prepare_sweep", "run_sweep", "summarise"]
