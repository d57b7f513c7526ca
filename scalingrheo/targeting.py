"""Hitting a target dimensionless stress sigma* in a rate-controlled simulation.

The simulator controls the rate: the knob is the repulsion f_r (through gamma_dot* = 6 pi eta_f
a^2 shear_rate / f_r) and sigma* = eta_r gamma_dot* / (6 pi) is measured. To sit at a given sigma*
(the paper's sigma* = 7.29 for its activity scans) one either sweeps gamma_dot* and reads sigma*
off the flow curve, or iterates f_r with short runs until the measured sigma* is close enough:
:func:`find_f_r_for_sigma_star`.

It lives in scalingrheo, not in the simulator, because it measures (with
:mod:`scalingrheo.steady`): the simulator makes runs and knows nothing of their analysis. Any
runner that turns a config into a RUN dataset will do; the default is :func:`simulator.simulate`.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from scalingrheo.steady import steady_state_of_run

if TYPE_CHECKING:  # for the annotations only: importing scalingrheo must not start the simulator
    from simulator import SimulationConfig

__all__ = ["TargetResult", "TargetWarning", "find_f_r_for_sigma_star", "measure_sigma_star"]

# Largest change of ln f_r in one step: a factor of 30. Keeps a noisy secant from throwing the
# next run into a jammed or an absurdly fast state.
MAX_LOG_STEP = math.log(30.0)


class TargetWarning(UserWarning):
    """The iteration for f_r stopped before reaching the target within the tolerance."""


@dataclass(frozen=True)
class TargetResult:
    """The outcome of :func:`find_f_r_for_sigma_star`.

    Attributes
    ----------
    f_r : float
        Repulsion amplitude (code force) of the best run.
    sigma_star, sigma_star_err : float
        Its measured steady-state sigma* and standard error.
    converged : bool
        ``|ln(sigma_star / target)| <= ln(1 + tol)``.
    config : SimulationConfig
        The input config with the best ``f_r`` (and the input strain, for the production run).
    history : tuple of (f_r, sigma_star, sigma_star_err)
        Every evaluation, in order.
    """

    f_r: float
    sigma_star: float
    sigma_star_err: float
    converged: bool
    config: SimulationConfig
    history: tuple[tuple[float, float, float], ...]

    @property
    def gamma_dot_star(self) -> float:
        return self.config.gamma_dot_star


def measure_sigma_star(run) -> tuple[float, float]:
    """Steady-state mean and standard error of sigma* of a RUN dataset (MSER-5 + blocking)."""
    result = steady_state_of_run(run, ("sigma_star",), warn=False)["sigma_star"]
    return result.mean, result.stderr


def find_f_r_for_sigma_star(
    config: SimulationConfig,
    target: float,
    runner: Callable[..., Any] | None = None,
    tol: float = 0.02,
    max_iter: int = 12,
    *,
    strain: float | None = None,
    measure: Callable[[Any], tuple[float, float]] = measure_sigma_star,
    progress: bool = False,
) -> TargetResult:
    """Find the repulsion f_r at which a run's steady sigma* equals ``target``.

    Works on ln f_r with the residual ``r = ln(sigma*_measured / target)``, which falls as f_r
    grows (sigma* = sigma_xy a^2 / f_r, and sigma_xy grows with sigma* only sublinearly outside
    DST). The first step assumes eta_r constant (sigma* proportional to 1/f_r: a step of r); then
    secant steps, regula falsi once the root is bracketed (Illinois variant, so one end cannot
    stick), bisection when a secant step would leave the bracket, and a slope of -1 whenever noise
    gives a secant slope of the wrong sign. Every run uses the config's seed (common random
    numbers: the noise of successive short runs is correlated, which steadies the secant).

    Parameters
    ----------
    config : SimulationConfig
        The state point; its ``f_r`` is the first guess (f_r = 0 starts from f_r = 1).
    target : float
        Target sigma* (> 0; inf gives f_r = 0 without running anything).
    runner : callable, optional
        ``runner(config, *, checkpoint_path, progress) -> RUN dataset``; default
        :func:`simulator.simulate` (the simulator's public API, imported only when needed).
    tol : float
        Relative tolerance on sigma*. Should exceed the relative standard error of sigma* of the
        short runs, or the iteration chases noise.
    max_iter : int
        Largest number of runs.
    strain : float, optional
        Strain of the trial runs (default: ``config.strain``).
    measure : callable
        ``measure(run) -> (sigma_star, stderr)``; default :func:`measure_sigma_star`.
    progress : bool
        Passed to the runner.

    Returns
    -------
    TargetResult
    """
    if not target > 0:
        raise ValueError(f"target sigma* = {target}: expected a value > 0 (inf for f_r = 0)")
    if math.isinf(target):
        return TargetResult(0.0, math.inf, math.nan, True, config.replace(f_r=0.0), ())
    if max_iter < 1:
        raise ValueError(f"max_iter = {max_iter}: expected >= 1")
    if runner is None:
        from simulator import simulate

        runner = simulate
    trial = config if strain is None else config.replace(strain=float(strain))
    threshold = math.log1p(tol)
    history: list[tuple[float, float, float]] = []
    points: list[tuple[float, float]] = []  # (ln f_r, residual)

    def evaluate(log_f_r: float) -> float:
        f_r = math.exp(log_f_r)
        sigma_star, err = measure(runner(trial.replace(f_r=f_r), checkpoint_path=None, progress=progress))
        if not (sigma_star > 0 and math.isfinite(sigma_star)):
            raise RuntimeError(f"the run at f_r = {f_r:.6g} gave sigma* = {sigma_star}; cannot steer towards {target}")
        history.append((f_r, float(sigma_star), float(err)))
        residual = math.log(sigma_star / target)
        points.append((log_f_r, residual))
        return residual

    u = math.log(config.f_r) if config.f_r > 0 else 0.0
    r = evaluate(u)
    bracket: list[tuple[float, float]] | None = None  # [(u_lo, r_lo), (u_hi, r_hi)], r signs differ
    side_count = {0: 0, 1: 0}
    while abs(r) > threshold and len(history) < max_iter:
        if bracket is None:
            opposite = [p for p in points[:-1] if p[1] * r < 0]
            if opposite:
                bracket = sorted([opposite[-1], points[-1]])
        if bracket is not None:
            (u0, r0), (u1, r1) = bracket
            new = u0 - r0 * (u1 - u0) / (r1 - r0)
            if not (min(u0, u1) < new < max(u0, u1)):
                new = 0.5 * (u0 + u1)
        elif len(points) >= 2:
            (ua, ra), (ub, rb) = points[-2], points[-1]
            slope = (rb - ra) / (ub - ua) if ub != ua else -1.0
            if not slope < 0:
                slope = -1.0
            new = ub - rb / slope
        else:
            new = u + r  # eta_r constant: sigma* ~ 1/f_r
        new = points[-1][0] + max(-MAX_LOG_STEP, min(MAX_LOG_STEP, new - points[-1][0]))
        r = evaluate(new)
        u = new
        if bracket is not None:
            (u0, r0), (u1, r1) = bracket
            # Replace the end with the same sign; Illinois: halve the residual of the end kept twice.
            if r * r0 > 0:
                bracket = [(new, r), (u1, r1 / 2 if side_count[1] >= 1 else r1)]
                side_count = {0: 0, 1: side_count[1] + 1}
            else:
                bracket = [(u0, r0 / 2 if side_count[0] >= 1 else r0), (new, r)]
                side_count = {0: side_count[0] + 1, 1: 0}
    best = min(range(len(points)), key=lambda i: abs(points[i][1]))
    f_r, sigma_star, err = history[best]
    converged = abs(points[best][1]) <= threshold
    if not converged:
        warnings.warn(
            f"sigma* = {sigma_star:.4g} at f_r = {f_r:.4g} after {len(history)} runs; target {target} within "
            f"{tol:.0%} not reached (raise max_iter or strain, or check for DST / jamming)", TargetWarning, stacklevel=2)
    return TargetResult(f_r, sigma_star, err, converged, config.replace(f_r=f_r), tuple(history))
