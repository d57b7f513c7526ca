"""Cost of the registry of model pieces: the generic evaluator against the one it replaced.

Run (from the repository root; single-threaded BLAS, as the fit runs)::

    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_model_pieces.py

Times ``log_eta`` and ``log_eta_grad`` of :class:`scalingrheo.collapse._Evaluator` and of the
evaluator as it was at commit eefd510 (``tests/evaluator_eefd510.py``) on the same design
(1250 points, 25 volume fractions, per-phi C, multiplicative g: 34 parameters), then one whole
``fit_collapse`` on a synthetic set of that size. CPU time (``time.process_time``), best of 5
repeats, so that other jobs on the machine matter less. Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from evaluator_eefd510 import ReferenceEvaluator  # noqa: E402
from scalingrheo.collapse import _Design, _Evaluator, fit_collapse  # noqa: E402
from scalingrheo.models import ScalingModel  # noqa: E402
from scalingrheo.synthetic import make_flow_curves, paper_truth, ragged_stress_grid  # noqa: E402


def best_cpu(func, calls: int, repeats: int = 5) -> float:
    """Best CPU seconds per call over ``repeats`` rounds of ``calls`` calls."""
    func()
    best = np.inf
    for _ in range(repeats):
        start = time.process_time()
        for _ in range(calls):
            func()
        best = min(best, (time.process_time() - start) / calls)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=1250)
    parser.add_argument("--phis", type=int, default=25)
    parser.add_argument("--fit-only", action="store_true",
                        help="only the whole fit (run with PYTHONPATH at an export of another commit to compare)")
    args = parser.parse_args()
    phis = tuple(np.round(np.linspace(0.44, 0.56, args.phis), 4))
    print(f"load average at start: {os.getloadavg()[0]:.2f}")
    if not args.fit_only:
        time_evaluators(args, phis)
    warnings.simplefilter("ignore")
    truth_model, truth = paper_truth("per_phi", phis=phis)
    grids = ragged_stress_grid(phis, 46, 1e-3, 1e2, seed=3)
    flow = make_flow_curves(truth, truth_model, phis=phis, sigma_star=grids,
                            sigma_a_star=[25, 50, 75, 100, 125, 150, 175, 200], noise=0.04, seed=4)
    fit = fit_collapse(flow)
    t_fit = best_cpu(lambda: fit_collapse(flow), 1, repeats=3)
    print(f"\nfit_collapse on {flow.sizes['point']} synthetic points (default form, {fit.n_varys} free): "
          f"{t_fit:.3f} CPU s (best of 3); chi-square {fit.chisqr:.6g}, {fit.nfev} evaluations")


def time_evaluators(args, phis) -> None:
    """log_eta and log_eta_grad of the evaluator at eefd510 and now, on one random design."""
    rng = np.random.default_rng(0)
    index = rng.integers(0, len(phis), args.points)
    d = _Design(np.asarray(phis)[index], np.log(np.geomspace(1e-2, 1e3, args.points)), rng.uniform(0, 5, args.points),
                rng.normal(3, 1, args.points), np.full(args.points, 0.04), index, None, None)
    model = ScalingModel("ramaswamy", "per_phi", "stretched_exp", phis=phis)
    names = model.parameter_names
    start = {"sigma0": 0.3, "beta": 1.0, "sigma_a0": 3.0, "alpha": 2.0, "phi0": 0.6, "F0": 0.5, "A": 0.3, "delta": 1.5, "w": 1.0}
    theta = np.array([start.get(n, 0.02) for n in names])
    print(f"{args.points} points, {len(names)} parameters\n")
    print("| call | eefd510 (ms) | registry (ms) | ratio |\n|---|---|---|---|")
    old, new = ReferenceEvaluator(model, names), _Evaluator(model, names)
    for what in ("log_eta", "log_eta_grad"):
        t_old = best_cpu(lambda: getattr(old, what)(theta, d), 200)
        t_new = best_cpu(lambda: getattr(new, what)(theta, d), 200)
        print(f"| {what} | {t_old * 1e3:.3f} | {t_new * 1e3:.3f} | {t_new / t_old:.2f} |")


if __name__ == "__main__":
    main()
