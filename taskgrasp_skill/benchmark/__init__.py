"""`taskgrasp benchmark`: the imitation loop measured on sealed seed ranges, policy against policy.

`protocol` holds the splits and the run's settings (`BenchmarkConfig`), `demos` makes the test split's
demonstrations, `policies` the policies only a benchmark has (`klr`, `oracle`), `runner` runs the episodes
resumably over worker processes or Ray tasks, and `report` writes what a reader and a script need.
"""

from taskgrasp_skill.benchmark.protocol import LOSS_CAUSES, SPLITS, BenchmarkConfig, loss_cause, mcnemar_exact, wilson
from taskgrasp_skill.benchmark.report import outcomes_table, write_report
from taskgrasp_skill.benchmark.runner import episode_path, machine_probe, run_benchmark

__all__ = ["SPLITS", "LOSS_CAUSES", "BenchmarkConfig", "run_benchmark", "write_report", "machine_probe",
           "episode_path", "outcomes_table", "loss_cause", "mcnemar_exact", "wilson"]
