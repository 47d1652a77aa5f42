"""Optimizers with one shape: ask/tell objects and a scipy-style ``minimize``.

Methods (``METHODS``): 'gwo' (Grey Wolf, the paper's), 'pso', 'de' (scipy), 'cmaes' (pycma),
'random' (Latin hypercube), 'nelder-mead' (scipy). Where the work runs: ``executors``.
Standard test functions F1-F13: ``benchmarks``.
"""

from . import benchmarks, executors
from ._base import (
    METHODS,
    History,
    Optimizer,
    OptimizeResult,
    as_bounds,
    check_options,
    make_optimizer,
    minimize,
)
from ._gwo import GreyWolf
from ._pso import ParticleSwarm
from ._random import RandomSearch
from ._wrapped import CMAES, DifferentialEvolution, NelderMead
from .executors import DaskExecutor, Executor, LocalExecutor, ProcessExecutor, RayExecutor

__all__ = [
    "CMAES",
    "DaskExecutor",
    "DifferentialEvolution",
    "Executor",
    "GreyWolf",
    "History",
    "LocalExecutor",
    "METHODS",
    "NelderMead",
    "OptimizeResult",
    "Optimizer",
    "ParticleSwarm",
    "ProcessExecutor",
    "RandomSearch",
    "RayExecutor",
    "as_bounds",
    "check_options",
    "benchmarks",
    "executors",
    "make_optimizer",
    "minimize",
]
