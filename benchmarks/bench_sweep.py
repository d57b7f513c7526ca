"""Sweep machinery costs: per-point overhead, skip cost on rerun, steady-state estimator speed,
and a tiny real-simulator sweep on 1 and 2 workers.

Run: python benchmarks/bench_sweep.py   (prints a Markdown table; results in docs/benchmarks/sweeps.md)
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # the toy runner lives with the tests

from scalingrheo.importers.collect import collect_runs  # noqa: E402
from scalingrheo.steady import steady_state  # noqa: E402
from simulator.sweep import Sweep, run_sweep  # noqa: E402
from test_sweep_runners import ar1_runner  # noqa: E402


def timed(fn):
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


def main() -> None:
    warnings.simplefilter("ignore")
    print(f"load average at start: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores\n")
    print("| what | size | seconds | per item |")
    print("|---|---|---|---|")
    toy = Sweep(phi=(0.5, 0.53), gamma_dot_star=tuple(np.geomspace(0.01, 10, 8).round(6)), N=(20,), strain=(5.0,),
                replicas=2, settings={"sample_every": 0.01}, name="bench")
    n = len(toy.state_points())
    for workers in (1, 2):
        with tempfile.TemporaryDirectory() as d:
            t = timed(lambda: run_sweep(toy, d, runner=ar1_runner, progress=False, max_workers=workers))
            print(f"| toy sweep (instant runner), {workers} worker(s) | {n} points | {t:.2f} | {t / n * 1e3:.0f} ms/point |")
            t = timed(lambda: run_sweep(toy, d, runner=ar1_runner, progress=False, max_workers=workers))
            print(f"| rerun, all points skipped | {n} points | {t:.2f} | {t / n * 1e3:.1f} ms/point |")
            if workers == 2:
                t = timed(lambda: collect_runs(d))
                print(f"| collect_runs (500 samples per run) | {n} runs | {t:.2f} | {t / n * 1e3:.0f} ms/run |")
    rng = np.random.default_rng(0)
    for size in (1_000, 10_000, 100_000):
        x = rng.normal(size=size)
        t = timed(lambda: [steady_state(x) for _ in range(20)]) / 20
        print(f"| steady_state (MSER-5 + blocking) | {size} samples | {t:.4f} | |")
    real = Sweep(phi=(0.5,), gamma_dot_star=(1.0, 10.0), N=(30,), strain=(0.1,), replicas=2,
                 settings={"sample_every": 0.02, "checkpoint_every": 0.05}, name="real")
    m = len(real.state_points())
    for workers in (1, 2):
        with tempfile.TemporaryDirectory() as d:
            t = timed(lambda: run_sweep(real, d, progress=False, max_workers=workers))
            print(f"| simulator sweep N=30, strain 0.1, {workers} worker(s) | {m} points | {t:.2f} | {t / m:.2f} s/point |")
    print(f"\nload average at end: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
