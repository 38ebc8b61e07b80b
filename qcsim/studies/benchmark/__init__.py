"""The suspension benchmark (`qcsim benchmark`): every controller on a standard set of roads, scored
on comfort, road holding, travel and effort (metrics of qcsim.sim.metrics.METRICS), with a
leaderboard, Pareto figures, recordings and every run's settings. The scenarios:
qcsim.studies.benchmark.scenarios; the ranking: qcsim.studies.benchmark.ranking; the runs and
files: qcsim.studies.benchmark.run."""

from qcsim.studies.benchmark.run import benchmark, contenders, shipped_controllers
from qcsim.studies.benchmark.scenarios import Scenario, load_scenarios

__all__ = ["Scenario", "benchmark", "contenders", "load_scenarios", "shipped_controllers"]
