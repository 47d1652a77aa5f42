"""The standard test functions F1-F13 of the GWO literature (Mirjalili et al. 2014, Table 1-2).

Each is vectorized: ``f(X)`` takes an (n, d) batch and returns n costs. ``FUNCTIONS`` maps the
name to a ``TestFunction`` with its usual bounds (the same in every dimension), default
dimension 30 and known minimum.

F7's "random[0, 1)" term is a deterministic function of the point (a hash of x), so that F7
is a pure function: the same point always costs the same, on every executor.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

__all__ = ["TestFunction", "FUNCTIONS", "get"] + [f"F{i}" for i in range(1, 14)]


def F1(X: np.ndarray) -> np.ndarray:
    """Sphere."""
    return np.sum(X**2, axis=1)


def F2(X: np.ndarray) -> np.ndarray:
    """Schwefel 2.22: sum |x| + prod |x|."""
    a = np.abs(X)
    return np.sum(a, axis=1) + np.prod(a, axis=1)


def F3(X: np.ndarray) -> np.ndarray:
    """Schwefel 1.2: sum of squared prefix sums."""
    return np.sum(np.cumsum(X, axis=1) ** 2, axis=1)


def F4(X: np.ndarray) -> np.ndarray:
    """Schwefel 2.21: max |x_i|."""
    return np.max(np.abs(X), axis=1)


def F5(X: np.ndarray) -> np.ndarray:
    """Rosenbrock."""
    return np.sum(100.0 * (X[:, 1:] - X[:, :-1] ** 2) ** 2 + (X[:, :-1] - 1.0) ** 2, axis=1)


def F6(X: np.ndarray) -> np.ndarray:
    """Step: sum floor(x + 0.5)^2."""
    return np.sum(np.floor(X + 0.5) ** 2, axis=1)


def F7(X: np.ndarray) -> np.ndarray:
    """Quartic with noise: sum i x_i^4 + u, u in [0, 1) a deterministic hash of x."""
    i = np.arange(1, X.shape[1] + 1)
    h = np.sin(X @ (12.9898 + 78.233 * np.sqrt(i))) * 43758.5453
    return np.sum(i * X**4, axis=1) + (h - np.floor(h))


def F8(X: np.ndarray) -> np.ndarray:
    """Schwefel 2.26: sum -x sin(sqrt|x|); minimum -418.9829 d."""
    return np.sum(-X * np.sin(np.sqrt(np.abs(X))), axis=1)


def F9(X: np.ndarray) -> np.ndarray:
    """Rastrigin."""
    return np.sum(X**2 - 10.0 * np.cos(2 * np.pi * X) + 10.0, axis=1)


def F10(X: np.ndarray) -> np.ndarray:
    """Ackley."""
    d = X.shape[1]
    return (
        -20.0 * np.exp(-0.2 * np.sqrt(np.sum(X**2, axis=1) / d))
        - np.exp(np.sum(np.cos(2 * np.pi * X), axis=1) / d)
        + 20.0
        + np.e
    )


def F11(X: np.ndarray) -> np.ndarray:
    """Griewank."""
    i = np.arange(1, X.shape[1] + 1)
    return np.sum(X**2, axis=1) / 4000.0 - np.prod(np.cos(X / np.sqrt(i)), axis=1) + 1.0


def _u(X: np.ndarray, a: float, k: float, m: float) -> np.ndarray:
    return np.sum(
        np.where(X > a, k * (X - a) ** m, 0.0) + np.where(X < -a, k * (-X - a) ** m, 0.0), axis=1
    )


def F12(X: np.ndarray) -> np.ndarray:
    """Penalized 1."""
    d = X.shape[1]
    Y = 1.0 + (X + 1.0) / 4.0
    core = (
        10.0 * np.sin(np.pi * Y[:, 0]) ** 2
        + np.sum((Y[:, :-1] - 1.0) ** 2 * (1.0 + 10.0 * np.sin(np.pi * Y[:, 1:]) ** 2), axis=1)
        + (Y[:, -1] - 1.0) ** 2
    )
    return np.pi / d * core + _u(X, 10.0, 100.0, 4.0)


def F13(X: np.ndarray) -> np.ndarray:
    """Penalized 2."""
    core = (
        np.sin(3 * np.pi * X[:, 0]) ** 2
        + np.sum((X[:, :-1] - 1.0) ** 2 * (1.0 + np.sin(3 * np.pi * X[:, 1:]) ** 2), axis=1)
        + (X[:, -1] - 1.0) ** 2 * (1.0 + np.sin(2 * np.pi * X[:, -1]) ** 2)
    )
    return 0.1 * core + _u(X, 5.0, 100.0, 4.0)


@dataclass(frozen=True)
class TestFunction:
    """A benchmark: the function, its bounds per dimension, and its minimum."""

    name: str
    fun: Callable[[np.ndarray], np.ndarray]
    low: float
    high: float
    dim: int = 30
    f_min_per_dim: float = 0.0  # F8's minimum grows with the dimension
    f_min_const: float = 0.0
    x_opt: float | None = 0.0  # the optimum's coordinate, the same in every dimension

    __test__ = False  # not a pytest test class

    def bounds(self, dim: int | None = None) -> np.ndarray:
        d = self.dim if dim is None else dim
        return np.tile([self.low, self.high], (d, 1))

    def f_min(self, dim: int | None = None) -> float:
        return self.f_min_const + self.f_min_per_dim * (self.dim if dim is None else dim)

    def __call__(self, X: np.ndarray) -> np.ndarray:
        return self.fun(np.atleast_2d(np.asarray(X, dtype=float)))


FUNCTIONS: dict[str, TestFunction] = {
    "F1": TestFunction("F1", F1, -100, 100),
    "F2": TestFunction("F2", F2, -10, 10),
    "F3": TestFunction("F3", F3, -100, 100),
    "F4": TestFunction("F4", F4, -100, 100),
    "F5": TestFunction("F5", F5, -30, 30, x_opt=1.0),
    "F6": TestFunction("F6", F6, -100, 100),
    "F7": TestFunction("F7", F7, -1.28, 1.28, x_opt=None),
    "F8": TestFunction("F8", F8, -500, 500, f_min_per_dim=-418.98288727, x_opt=420.96874636),
    "F9": TestFunction("F9", F9, -5.12, 5.12),
    "F10": TestFunction("F10", F10, -32, 32),
    "F11": TestFunction("F11", F11, -600, 600),
    "F12": TestFunction("F12", F12, -50, 50, x_opt=-1.0),
    "F13": TestFunction("F13", F13, -50, 50, x_opt=1.0),
}


def get(name: str) -> TestFunction:
    if name not in FUNCTIONS:
        raise ValueError(f"unknown test function {name!r}; allowed: {', '.join(FUNCTIONS)}")
    return FUNCTIONS[name]
