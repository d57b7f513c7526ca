"""Steady-state averages of run time series, with error bars that respect correlation in time.

A sheared suspension starts from a packing that is not in steady state; the first strain units
of a run are a transient to be thrown away (docs/model.md section 3). What remains is a correlated time
series whose mean is the steady-state value. This module

* finds the transient with the Marginal Standard Error Rule on batches of 5 samples (MSER-5,
  White 1997): discard the first d batches where the squared standard error of the rest,
  ``sum((z_i - mean)^2) / (n - d)^2``, is smallest, searching only the first half of the run;
* estimates the error of the mean by blocking (Flyvbjerg & Petersen 1989): average neighbouring
  samples pairwise again and again; the naive standard error of the block means grows with the
  block size until blocks are independent, then stays on a plateau. The start of the plateau is
  found with the test of Jonsson (Phys. Rev. E 98, 043304, 2018): the first blocking level from
  which on the lag-1 autocorrelations of all coarser levels are consistent with zero,
  ``M_j = sum_{k >= j} n_k rho_k^2 < chi2_{0.99}(levels - j)``; the estimate is then read two
  levels further on (blocks 4x longer), where the remaining bias, about tau_int / block size, is
  below 10 % (see docs/sweeps.md for the coverage measured on AR(1) series);
* warns with :class:`ShortRunWarning` when a run is too short for that to mean much: fewer than
  8 blocks at the plateau, plateau blocks shorter than 5 tau_int, no plateau at all, or a
  transient that takes more than half the run.

Works on any run dataset (simulator, LAMMPS, …) and on plain arrays.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import xarray as xr
from scipy import stats

__all__ = ["ShortRunWarning", "SteadyState", "blocking_levels", "mser_truncation", "steady_state", "steady_state_of_run"]

MSER_BATCH = 5
# Fewer blocks than this at the plateau level: the error bar is itself uncertain by more than
# 1/sqrt(2 (8 - 1)) = 27 %, and the plateau test has almost no power.
MIN_BLOCKS = 8
PLATEAU_CONFIDENCE = 0.99
PLATEAU_SHIFT = 2
# Blocks shorter than this many integrated correlation times are not independent: for an AR(1)
# series the variance of the mean is then low by > 20 %. When the run is much shorter than the
# correlation time, blocking cannot see the plateau at all and this is what gives it away
# (measured: runs of 300 samples with tau_int = 100 end at block/tau_int of about 2).
BLOCK_OVER_TAU = 5.0


class ShortRunWarning(UserWarning):
    """A run is too short to give a trustworthy steady state.

    Raised (as a warning) when too few independent blocks remain after the transient, when the
    blocking estimate never reaches a plateau, or when the transient takes most of the run. The
    numbers are still returned; extend the run (more strain) to make the warning go away.
    """


@dataclass(frozen=True)
class SteadyState:
    """Steady-state mean of one time series and how far to trust it.

    Attributes
    ----------
    mean : float
        Mean over the kept (steady) samples, in the units of the series.
    stderr : float
        Standard error of ``mean`` from blocking (correlation-aware). 0 for a constant series,
        NaN when it cannot be estimated (one sample, infinite values).
    discard_strain : float
        Samples with strain below this were dropped as transient (the strain of the first kept
        sample; sample index if no strain was given).
    n_effective : float
        Number of effectively independent samples, ``var / stderr^2``.
    tau_int : float
        Integrated autocorrelation time, in strain (samples if no strain was given), defined by
        ``stderr^2 = 2 tau_int var / n`` with the sample spacing.
    n_samples : int
        Samples kept.
    n_discarded : int
        Samples dropped as transient.
    std : float
        Standard deviation of the kept samples (ddof = 1).
    block_size : int
        Samples per block at the plateau level.
    n_blocks : int
        Blocks at the plateau level.
    block_sizes, block_stderr, block_stderr_err : tuple of float
        The blocking curve: naive standard error of the mean at each blocking level and its
        own uncertainty ``stderr / sqrt(2 (n_blocks - 1))``.
    warnings : tuple of str
        Why the run may be too short (empty: looks steady).
    """

    mean: float
    stderr: float
    discard_strain: float
    n_effective: float
    tau_int: float
    n_samples: int
    n_discarded: int
    std: float
    block_size: int
    n_blocks: int
    block_sizes: tuple[float, ...] = field(default=(), repr=False)
    block_stderr: tuple[float, ...] = field(default=(), repr=False)
    block_stderr_err: tuple[float, ...] = field(default=(), repr=False)
    warnings: tuple[str, ...] = ()

    @property
    def steady(self) -> bool:
        """No warning: enough independent blocks and a transient well inside the run."""
        return not self.warnings

    def plot(self, ax=None):
        """Plot the blocking curve (see :func:`scalingrheo.plotting.plot_blocking`); returns the Axes."""
        from scalingrheo.plotting import plot_blocking

        return plot_blocking(self, ax=ax)

    def _repr_png_(self) -> bytes:
        from scalingrheo.plotting import figure_png

        return figure_png(self.plot().figure)


def mser_truncation(x: np.ndarray, batch: int = MSER_BATCH) -> tuple[int, bool]:
    """Samples to discard at the start of ``x`` by MSER on batch means.

    Parameters
    ----------
    x : array of float
        The time series, finite.
    batch : int
        Samples per batch (5 for MSER-5).

    Returns
    -------
    n_discard : int
        Samples to drop (a multiple of ``batch``).
    at_limit : bool
        The minimum lies at the end of the searched first half: the transient may be longer
        than half the run.
    """
    x = np.asarray(x, dtype=float)
    nb = x.size // batch
    if nb < 4:
        return 0, False
    z = x[: nb * batch].reshape(nb, batch).mean(axis=1)
    # Tail sums from each truncation point d: sum z[d:], sum z[d:]^2, count nb - d.
    s1 = np.cumsum(z[::-1])[::-1]
    s2 = np.cumsum((z * z)[::-1])[::-1]
    m = np.arange(nb, 0, -1, dtype=float)
    sse = np.maximum(s2 - s1 * s1 / m, 0.0)
    statistic = sse / m**2
    limit = nb // 2
    d = int(np.argmin(statistic[: limit + 1]))
    return d * batch, d >= limit - 1 and limit >= 2


def blocking_levels(x: np.ndarray) -> list[tuple[int, float, float]]:
    """Flyvbjerg–Petersen blocking: ``(n_k, s2_k, gamma_k)`` at each level k (block size 2^k).

    ``s2_k`` is the biased variance of the n_k block means and ``gamma_k`` their biased lag-1
    autocovariance. When a level has an odd number of blocks the oldest one is dropped (the
    transient end of a run) before pairing.
    """
    x = np.asarray(x, dtype=float)
    levels = []
    while x.size >= 2:
        dev = x - x.mean()
        n = x.size
        levels.append((n, float(dev @ dev) / n, float(dev[:-1] @ dev[1:]) / n))
        if n % 2:
            x = x[1:]
        x = 0.5 * (x[0::2] + x[1::2])
    return levels


def _plateau_level(levels: list[tuple[int, float, float]]) -> int | None:
    """First level j whose coarser levels all look uncorrelated (Jonsson's chi-square test)."""
    terms = np.array([n * (g / s2) ** 2 if s2 > 0 else 0.0 for n, s2, g in levels])
    m = np.cumsum(terms[::-1])[::-1]
    d = len(levels)
    for j in range(d):
        if m[j] < stats.chi2.ppf(PLATEAU_CONFIDENCE, d - j):
            return j
    return None


def _last_level_with(levels: list[tuple[int, float, float]], min_blocks: int) -> int:
    """The coarsest blocking level that still has at least ``min_blocks`` blocks (0 if none)."""
    ok = [k for k, (n, _, _) in enumerate(levels) if n >= min_blocks]
    return ok[-1] if ok else 0


def _as_arrays(series: Any, strain: Any) -> tuple[np.ndarray, np.ndarray | None]:
    if isinstance(series, xr.DataArray):
        if strain is None and "strain" in series.coords:
            strain = series["strain"].values
        series = series.values
    x = np.asarray(series, dtype=float).ravel()
    s = None if strain is None else np.asarray(strain, dtype=float).ravel()
    if s is not None and s.shape != x.shape:
        raise ValueError(f"strain has {s.size} values but the series has {x.size}")
    return x, s


def steady_state(
    series: Any,
    strain: Any = None,
    discard: None | str | float = "auto",
    *,
    min_blocks: int = MIN_BLOCKS,
    name: str = "series",
    warn: bool = True,
) -> SteadyState:
    """Steady-state mean and correlation-aware standard error of a time series.

    Parameters
    ----------
    series : array-like or xarray.DataArray
        Samples in time order (any units; the result is in the same units). A DataArray with a
        ``strain`` coordinate supplies ``strain`` itself.
    strain : array-like, optional
        Strain of each sample; without it, discard and tau_int are in samples.
    discard : "auto", float or None
        ``"auto"``: MSER-5 transient detection; a number: drop samples with strain below it;
        None: keep everything.
    min_blocks : int
        Fewer blocks than this at the plateau level gives a :class:`ShortRunWarning`.
    name : str
        Name of the series, for messages.
    warn : bool
        Emit the warnings (they are always listed in the result).

    Returns
    -------
    SteadyState
    """
    x, s = _as_arrays(series, strain)
    if x.size == 0:
        raise ValueError(f"{name}: the series is empty")
    position = s if s is not None else np.arange(x.size, dtype=float)
    spacing = float(np.median(np.diff(position))) if x.size > 1 else 1.0
    notes: list[str] = []

    finite = np.isfinite(x)
    if isinstance(discard, str):
        if discard != "auto":
            raise ValueError(f"{name}: discard = {discard!r}; expected 'auto', a strain or None")
        start, at_limit = mser_truncation(x) if finite.all() else (0, False)
        if at_limit:
            notes.append(f"{name}: the start-up transient may take more than half the run (MSER-5 minimum at the end of the searched first half, strain {position[start]:g})")
    elif discard is None:
        start = 0
    else:
        start = int(np.searchsorted(position, float(discard), side="left"))
        if start >= x.size:
            raise ValueError(f"{name}: discard = {discard} leaves no samples (the series ends at {position[-1]:g})")
        if start > x.size / 2:
            notes.append(f"{name}: discarding below {discard} drops {start} of {x.size} samples, more than half the run")
    kept = x[start:]
    n = kept.size
    discard_strain = float(position[start])

    def result(mean, stderr, n_eff, tau, std, block_size, n_blocks, curve=((), (), ())):
        if warn:
            for text in notes:
                warnings.warn(text, ShortRunWarning, stacklevel=3)
        return SteadyState(float(mean), float(stderr), discard_strain, float(n_eff), float(tau), n, start,
                           float(std), int(block_size), int(n_blocks), *curve, warnings=tuple(notes))

    if not np.isfinite(kept).all():
        if np.all(kept == kept[0]):  # all +inf (sigma_star without repulsion) or all -inf
            return result(kept[0], math.nan, math.nan, math.nan, math.nan, 1, n)
        notes.append(f"{name}: {int((~np.isfinite(kept)).sum())} non-finite sample(s) in the steady part")
        return result(math.nan, math.nan, math.nan, math.nan, math.nan, 1, n)
    mean = float(kept.mean())
    if n < 2:
        notes.append(f"{name}: only {n} sample(s) after the transient")
        return result(mean, math.nan, n, math.nan, math.nan, 1, n)
    var = float(kept.var(ddof=1))
    if var == 0.0:
        return result(mean, 0.0, n, 0.5 * spacing, 0.0, 1, n)

    levels = blocking_levels(kept)
    curve_n = np.array([lv[0] for lv in levels], dtype=float)
    curve_se = np.sqrt(np.array([lv[1] for lv in levels]) / np.maximum(curve_n - 1, 1))
    curve_err = curve_se / np.sqrt(2 * np.maximum(curve_n - 1, 1))
    curve = (tuple(2.0 ** np.arange(len(levels))), tuple(curve_se), tuple(curve_err))
    j = _plateau_level(levels)
    if j is None:
        j = len(levels) - 1
        notes.append(f"{name}: the blocking error never reaches a plateau ({n} samples); the error bar is a lower bound")
    else:
        # At the first level that passes the test, blocks still overlap in correlation: the
        # variance of the mean is low by about tau_int / block_size (25-35 % for AR(1) series,
        # measured in docs/sweeps.md). Blocks PLATEAU_SHIFT levels coarser cut that bias by
        # 2^PLATEAU_SHIFT, as long as enough blocks remain.
        j = max(j, min(j + PLATEAU_SHIFT, _last_level_with(levels, min_blocks)))
    n_blocks = levels[j][0]
    stderr = float(curve_se[j])
    if n_blocks < min_blocks:
        notes.append(f"{name}: only {n_blocks} independent block(s) of {2 ** j} samples after the transient (at least {min_blocks} wanted)")
    if stderr == 0.0:
        # The block means are all equal though the samples are not (a series alternating between
        # two values): the mean is exact at this level, and there is no correlation time to report.
        return result(mean, 0.0, math.inf, 0.0, math.sqrt(var), 2**j, n_blocks, curve)
    n_eff = var / stderr**2
    tau_samples = 0.5 * n / n_eff
    if 2**j < BLOCK_OVER_TAU * tau_samples:
        notes.append(f"{name}: the plateau blocks ({2 ** j} samples) are shorter than {BLOCK_OVER_TAU:g} tau_int "
                     f"(tau_int = {tau_samples:.3g} samples): the error bar is probably too small; run longer")
    tau = tau_samples * spacing
    return result(mean, stderr, n_eff, tau, math.sqrt(var), 2**j, n_blocks, curve)


def steady_state_of_run(
    run_ds: xr.Dataset,
    variables: Iterable[str] = ("eta_r", "sigma_star", "n_fc"),
    discard: None | str | float = "auto",
    *,
    min_blocks: int = MIN_BLOCKS,
    warn: bool = True,
) -> dict[str, SteadyState]:
    """Steady states of several variables of a RUN dataset, with one common transient.

    With ``discard="auto"`` the transient is detected (MSER-5) in every finite variable and the
    latest end is used for all of them, so that means of, say, ``eta_r`` and ``n_fc`` describe
    the same stretch of the run.

    Parameters
    ----------
    run_ds : xarray.Dataset
        A run (data_schema.RUN) from any source, with a ``strain`` coordinate.
    variables : iterable of str
        Time series to average.
    discard : "auto", float or None
        As in :func:`steady_state`; a number is a strain.
    min_blocks : int
        See :func:`steady_state`.
    warn : bool
        Emit :class:`ShortRunWarning` (once per variable with a problem).

    Returns
    -------
    dict of str to SteadyState
    """
    variables = tuple(variables)
    missing = [v for v in variables if v not in run_ds]
    if missing:
        raise KeyError(f"the run has no variable(s) {missing}; it has {sorted(run_ds.data_vars)}")
    strain = np.asarray(run_ds["strain"].values, dtype=float)
    if discard == "auto":
        ends = []
        for v in variables:
            x = np.asarray(run_ds[v].values, dtype=float)
            if np.isfinite(x).all():
                start, _ = mser_truncation(x)
                ends.append(start)
        start = max(ends, default=0)
        common = float(strain[start]) if strain.size else 0.0
        out = {}
        for v in variables:
            res = steady_state(run_ds[v].values, strain, common, min_blocks=min_blocks, name=v, warn=warn)
            x = np.asarray(run_ds[v].values, dtype=float)
            if np.isfinite(x).all():
                _, at_limit = mser_truncation(x)
                if at_limit:
                    text = f"{v}: the start-up transient may take more than half the run"
                    if warn:
                        warnings.warn(text, ShortRunWarning, stacklevel=2)
                    res = _add_note(res, text)
            out[v] = res
        return out
    return {v: steady_state(run_ds[v].values, strain, discard, min_blocks=min_blocks, name=v, warn=warn) for v in variables}


def _add_note(res: SteadyState, text: str) -> SteadyState:
    from dataclasses import replace

    return replace(res, warnings=res.warnings + (text,))


def summary_table(results: Mapping[str, SteadyState]) -> str:
    """A plain-text table of steady states (for the CLI)."""
    lines = [f"{'variable':<16}{'mean':>14}{'stderr':>12}{'n_eff':>9}{'tau_int':>10}{'discard':>9}  notes"]
    for name, r in results.items():
        lines.append(f"{name:<16}{r.mean:>14.6g}{r.stderr:>12.3g}{r.n_effective:>9.1f}{r.tau_int:>10.3g}{r.discard_strain:>9.3g}  {'; '.join(r.warnings)}")
    return "\n".join(lines)
