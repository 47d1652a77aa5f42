"""The study layer: where the twin, the optimizers and the executors meet."""

from ._tune import Progress, TuningRun, improvement, tune, write_results

__all__ = ["Progress", "TuningRun", "improvement", "tune", "write_results"]
