"""Steady-state means of simulation time series, with error bars from block averaging.

A simulator's log is one run: it starts from an unsheared packing, goes through a start-up
transient of a few strain units and then fluctuates about a steady state. The importers cut the
transient (a fraction of the rows or an amount of strain), average the rest, and estimate the
standard error of that mean with block averaging: successive samples are correlated, so the naive
``std / sqrt(n)`` is too small; means over blocks longer than the correlation time are nearly
independent, and their scatter gives an honest error (Flyvbjerg & Petersen, J. Chem. Phys. 91,
461 (1989)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["BlockAverage", "block_average", "steady_start"]


@dataclass(frozen=True)
class BlockAverage:
    """Mean of a time series and its block-averaged standard error.

    Attributes
    ----------
    mean : float
        Mean of the samples (same units as the samples).
    sem : float
        Standard error of the mean; NaN with fewer than two samples.
    block_size : int
        Samples per block at the level the error was read from.
    n_blocks : int
        Number of blocks at that level.
    converged : bool
        Whether the error reached a plateau as the blocks grew. If not, the series is too short
        for its correlation time and ``sem`` is a lower bound.
    """

    mean: float
    sem: float
    block_size: int
    n_blocks: int
    converged: bool


def block_average(x, *, min_blocks: int = 8) -> BlockAverage:
    """Mean and standard error of a correlated series by repeated block doubling.

    The block size doubles (1, 2, 4, ...) while at least ``min_blocks`` blocks remain. At each
    level the standard error of the block means is ``s / sqrt(m)`` for ``m`` blocks, itself
    uncertain by the factor ``1 / sqrt(2 (m - 1))``. The error grows with the block size until the
    blocks are longer than the correlation time; the plateau is the first level whose next two
    levels lie within their uncertainty of it, and the larger error of the first two of those
    levels is returned. Without a plateau the largest error over all levels is returned with
    ``converged = False``. (Checked on AR(1) series in tests/test_importers.py: within about 10 %
    of the exact error once the series is a few hundred correlation times long.)

    Parameters
    ----------
    x : array-like, 1-D
        Samples at equal spacing in time or strain. NaNs are not allowed.
    min_blocks : int
        Fewest blocks a level may have (default 8).

    Returns
    -------
    BlockAverage
    """
    x = np.asarray(x, dtype=np.float64).ravel()
    n = x.size
    if n == 0:
        return BlockAverage(math.nan, math.nan, 0, 0, False)
    mean = float(x.mean())
    if n < 2:
        return BlockAverage(mean, math.nan, 1, n, False)
    sizes, errors, spreads = [], [], []
    size = 1
    while n // size >= max(min_blocks, 2):
        m = n // size
        # Drop the first samples rather than the last, which are the most steady.
        means = x[n - m * size:].reshape(m, size).mean(axis=1)
        se = float(means.std(ddof=1) / math.sqrt(m))
        sizes.append(size)
        errors.append(se)
        spreads.append(se / math.sqrt(2.0 * (m - 1)))
        size *= 2
    if not sizes:  # fewer samples than min_blocks: the naive error is all there is
        return BlockAverage(mean, float(x.std(ddof=1) / math.sqrt(n)), 1, n, False)
    # A plateau needs two successive levels within their error bars: one can be a fluke.
    for i in range(len(sizes) - 2):
        if errors[i + 1] - errors[i] <= spreads[i + 1] and errors[i + 2] - errors[i] <= spreads[i + 2]:
            j = i if errors[i] >= errors[i + 1] else i + 1
            return BlockAverage(mean, errors[j], sizes[j], n // sizes[j], True)
    j = int(np.argmax(errors))
    return BlockAverage(mean, errors[j], sizes[j], n // sizes[j], False)


def steady_start(n_rows: int, *, discard: float = 0.2, strain=None, discard_strain: float | None = None) -> int:
    """Index of the first row of the steady state.

    Parameters
    ----------
    n_rows : int
        Number of rows of the series.
    discard : float
        Fraction of the rows to drop from the start, in [0, 1) (default 0.2). Ignored when
        ``discard_strain`` is given.
    strain : array-like, optional
        Accumulated shear strain of each row (dimensionless); needed for ``discard_strain``.
    discard_strain : float, optional
        Strain to drop from the start, counted from the first row's strain.

    Returns
    -------
    int
        The first row to keep (``n_rows`` if nothing is left).
    """
    if discard_strain is not None:
        if strain is None:
            raise ValueError("discard_strain needs a strain column; map 'strain' to a column or use discard")
        gamma = np.asarray(strain, dtype=np.float64)
        later = np.flatnonzero(gamma - gamma[0] >= discard_strain) if gamma.size else np.array([], int)
        return int(later[0]) if later.size else int(n_rows)
    if not 0.0 <= discard < 1.0:
        raise ValueError(f"discard is {discard}; expected a fraction in [0, 1)")
    return int(math.ceil(discard * n_rows))
