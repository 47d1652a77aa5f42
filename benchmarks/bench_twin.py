"""Speed of the twin on the default 32.768 s reference (131 072 position samples).

Prints medians of several repeats (this machine is shared and noisy):

- ms per simulation, one thread, metrics only (the serial batch kernel with one candidate);
- ms per batch of 20 candidates on all cores, and ms per simulation in it;
- the same model stepped in plain Python (``twintune.twin._reference_impl``) over a shorter
  horizon, scaled to the full reference, and the speed-up of the kernel against it.

Goals (issue 2): <= 15 ms per simulation single-threaded, a batch of 20 in < 150 ms on 2 cores.
Run: ``python benchmarks/bench_twin.py [--repeats N] [--python-seconds S]``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numba
import numpy as np

import twintune as tt
from twintune.twin import _reference_impl


def median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=9, help="repeats per figure (median)")
    ap.add_argument(
        "--python-seconds",
        type=float,
        default=0.5,
        help="horizon of the plain-Python run, scaled to the full reference",
    )
    args = ap.parse_args()

    twin = tt.Twin()
    ref = tt.references.default()
    gains = tt.Gains.preset("paper-ft").to_array()
    rng = np.random.default_rng(0)
    batch = gains * rng.uniform(0.8, 1.2, size=(20, 6))

    # compile and warm the caches
    twin.evaluate(gains, ref, parallel=False)
    twin.evaluate(batch, ref)

    single = median_time(lambda: twin.evaluate(gains, ref, parallel=False), args.repeats)
    batched = median_time(lambda: twin.evaluate(batch, ref), args.repeats)

    short = ref.head(args.python_seconds)
    noise = twin.noise(short.n)
    g = tt.Gains.from_array(gains)
    py = median_time(
        lambda: _reference_impl.simulate(twin.config, g, short.x, short.v, noise),
        max(3, args.repeats // 3),
    )
    py_full = py * ref.n / short.n

    print(
        f"twin benchmark: default reference {ref.duration:g} s = {ref.n} position samples, "
        f"{ref.n * twin.config.control.rate} velocity samples, n_sub = "
        f"{twin.config.simulation.n_sub}"
    )
    print(
        f"cores: {os.cpu_count()}, numba threads: {numba.get_num_threads()}, "
        f"median of {args.repeats} repeats"
    )
    print(f"  single simulation, 1 thread, metrics only : {single * 1e3:8.2f} ms   (goal <= 15 ms)")
    print(
        f"  batch of 20 on all cores                  : {batched * 1e3:8.2f} ms   (goal < 150 ms)"
    )
    print(f"    per simulation in the batch             : {batched / 20 * 1e3:8.2f} ms")
    print(f"    simulations per minute                  : {20 / batched * 60:8.0f}")
    print(
        f"  plain Python, {args.python_seconds:g} s horizon scaled to full : "
        f"{py_full * 1e3:8.0f} ms"
    )
    print(
        f"  speed-up of the kernel over plain Python  : {py_full / single:8.0f} x (single), "
        f"{py_full / (batched / 20):.0f} x (batch)"
    )
    print(f"  paper's MATLAB evaluation (~4.9 s)        : {4.9 / single:8.0f} x slower than this")


if __name__ == "__main__":
    main()
