"""The study layer: where the twin, the optimizers and the executors meet."""

from ._compare import INDICES, PAPER, Comparison, MethodRun, compare
from ._machine import MachineDeviation, machine_config
from ._measured import MeasuredRun, read_measured
from ._store import Store, StoreError
from ._tune import Progress, TuningRun, improvement, run_from_fine_tune, tune, write_results

__all__ = [
    "INDICES",
    "PAPER",
    "Comparison",
    "MachineDeviation",
    "MeasuredRun",
    "MethodRun",
    "Progress",
    "TuningRun",
    "compare",
    "improvement",
    "machine_config",
    "read_measured",
    "Store",
    "StoreError",
    "run_from_fine_tune",
    "tune",
    "write_results",
]
