"""Coverage of the steady-state error bar on AR(1) series with a known variance of the mean.

Run: python benchmarks/bench_steady_coverage.py   (prints one line per (rho, n); docs/benchmarks/sweeps.md)

For x_t = rho x_(t-1) + e_t (stationary start), the variance of the mean of n samples is
s2/n [1 + 2 sum_k (1 - k/n) rho^k] with s2 = sigma^2/(1 - rho^2). An honest 1-sigma error bar
covers the true mean (0) in about 68 % of the series.
"""

from __future__ import annotations

import time
import warnings

import numpy as np
from scipy.signal import lfilter

from scalingrheo.steady import steady_state

CASES = ((0.0, 1000), (0.5, 2000), (0.9, 4096), (0.9, 1000), (0.95, 10000), (0.99, 20000))


def ar1(rho: float, n: int, m: int, seed: int, sigma: float = 1.0) -> np.ndarray:
    """m stationary AR(1) series of length n."""
    rng = np.random.default_rng(seed)
    e = rng.normal(0.0, sigma, (m, n))
    x0 = rng.normal(0.0, sigma / np.sqrt(1 - rho**2), m)
    y = lfilter([1.0], [1.0, -rho], e, axis=1)
    return y + x0[:, None] * rho ** np.arange(1, n + 1)


def variance_of_mean(rho: float, n: int, sigma: float = 1.0) -> float:
    k = np.arange(1, n)
    return sigma**2 / (1 - rho**2) / n * (1 + 2 * np.sum((1 - k / n) * rho**k))


def main(m: int = 400) -> None:
    print("| rho | n | coverage of 1 sigma | mean stderr^2 / true variance | median blocks | flagged short | time |")
    print("|---|---|---|---|---|---|---|")
    for rho, n in CASES:
        series = ar1(rho, n, m, seed=1)
        start = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            results = [steady_state(x, discard=None) for x in series]
        elapsed = time.perf_counter() - start
        true_var = variance_of_mean(rho, n)
        stderr = np.array([r.stderr for r in results])
        mean = np.array([r.mean for r in results])
        print(f"| {rho} | {n} | {np.mean(np.abs(mean) < stderr):.3f} | {np.mean(stderr**2) / true_var:.3f} | "
              f"{np.median([r.n_blocks for r in results]):g} | {np.mean([not r.steady for r in results]):.3f} | {elapsed:.2f} s |")


if __name__ == "__main__":
    main()
