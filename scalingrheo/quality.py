"""Model-free measures of how well a set of curves collapses onto one.

Both measures take one curve per volume fraction, as arrays in log-log coordinates
(ln x, ln F), and need no form for the master curve:

* :func:`houdayer_hartmann` — J. Houdayer and A. K. Hartmann, Phys. Rev. B 70, 014418 (2004):
  each point is compared with a local straight-line fit through the neighbouring points of all
  *other* curves; S = (1/N) sum (y - Y)^2/(dy^2 + dY^2). It is chi-square-like: S ~ 0 for
  noiseless data that collapse, S ~ 1 for a perfect collapse of data with correct error bars,
  S >> 1 for a bad collapse.
* :func:`bhattacharjee_seno` — S. M. Bhattacharjee and F. Seno, J. Phys. A 34, 6375 (2001):
  the mean distance between pairs of curves over their overlap, i.e. the area between two
  curves per unit width of their overlap, averaged over pairs; 0 for a perfect collapse, of the
  order of the noise in y for noisy data.

Written here from the papers' definitions.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def _clean(curves: Sequence) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Finite points of each curve, sorted by x; dy defaults to 1 (unit weights)."""
    out = []
    for c in curves:
        x, y = np.asarray(c[0], dtype=float), np.asarray(c[1], dtype=float)
        dy = np.asarray(c[2], dtype=float) if len(c) > 2 and c[2] is not None else np.ones_like(x)
        ok = np.isfinite(x) & np.isfinite(y) & np.isfinite(dy) & (dy > 0)
        order = np.argsort(x[ok], kind="stable")
        out.append((x[ok][order], y[ok][order], dy[ok][order]))
    return out


def houdayer_hartmann(curves: Sequence, *, return_count: bool = False):
    """Houdayer-Hartmann quality S of a collapse (smaller is better; ~1 is perfect with noise).

    Parameters
    ----------
    curves : sequence of (x, y) or (x, y, dy)
        One curve per volume fraction, in log-log coordinates (ln x, ln F); ``dy`` is the
        standard error of y (in ln F, i.e. the relative error of eta). Without ``dy`` every
        point has dy = 1 and S is a mean squared deviation in units of y.
    return_count : bool
        Also return N, the number of points that had an overlapping neighbour curve.

    Returns
    -------
    float, or (float, int)
        S = (1/N) sum_ij (y_ij - Y_ij)^2/(dy_ij^2 + dY_ij^2), summed over points whose abscissa
        lies inside at least one other curve's range. Y_ij and dY_ij are the value and standard
        error at x_ij of a weighted (1/dy^2) straight-line fit through, from each other curve
        that covers x_ij, the two points bracketing x_ij. NaN if no point overlaps.
    """
    data = _clean(curves)
    num, count = 0.0, 0
    for j, (xj, yj, dyj) in enumerate(data):
        if xj.size == 0:
            continue
        cols_x, cols_y, cols_w = [], [], []
        for k, (xk, yk, dyk) in enumerate(data):
            if k == j or xk.size < 2:
                continue
            inside = (xj >= xk[0]) & (xj <= xk[-1])
            hi = np.clip(np.searchsorted(xk, xj, side="right"), 1, xk.size - 1)
            lo = hi - 1
            for idx in (lo, hi):
                cols_x.append(xk[idx])
                cols_y.append(yk[idx])
                cols_w.append(np.where(inside, 1.0 / dyk[idx] ** 2, 0.0))
        if not cols_x:
            continue
        X, Yv, W = np.stack(cols_x, 1), np.stack(cols_y, 1), np.stack(cols_w, 1)
        S0 = W.sum(1)
        with np.errstate(invalid="ignore", divide="ignore"):
            xm = (W * X).sum(1) / S0
            ym = (W * Yv).sum(1) / S0
            var_x = (W * (X - xm[:, None]) ** 2).sum(1) / S0
            cov = (W * (X - xm[:, None]) * (Yv - ym[:, None])).sum(1) / S0
            slope = np.where(var_x > 0, cov / var_x, 0.0)
            Y = ym + slope * (xj - xm)
            dY2 = 1.0 / S0 + np.where(var_x > 0, (xj - xm) ** 2 / (S0 * var_x), 0.0)
        use = S0 > 0
        num += float(np.sum((yj[use] - Y[use]) ** 2 / (dyj[use] ** 2 + dY2[use])))
        count += int(use.sum())
    S = num / count if count else float("nan")
    return (S, count) if return_count else S


def bhattacharjee_seno(curves: Sequence, *, q: float = 1.0, return_count: bool = False):
    """Bhattacharjee-Seno measure P of a collapse (0 is perfect; smaller is better).

    Parameters
    ----------
    curves : sequence of (x, y) or (x, y, dy)
        One curve per volume fraction in log-log coordinates (``dy`` is ignored).
    q : float
        Power of the distance (1: mean absolute distance, the area between the curves per unit
        overlap width; 2: root-mean-square distance).
    return_count : bool
        Also return N_over, the number of (point, other curve) pairs in an overlap.

    Returns
    -------
    float, or (float, int)
        P = [(1/N_over) sum_p sum_{j != p} sum_{i in overlap} |y_{p,i} - Y_j(x_{p,i})|^q]^(1/q),
        where Y_j is curve j linearly interpolated, and the sum runs over the points of curve p
        inside curve j's range (both directions of each pair). NaN if no two curves overlap.
    """
    data = _clean(curves)
    num, count = 0.0, 0
    for p, (xp, yp, _) in enumerate(data):
        for j, (xj, yj, _) in enumerate(data):
            if j == p or xj.size < 2 or xp.size == 0:
                continue
            inside = (xp >= xj[0]) & (xp <= xj[-1])
            if not inside.any():
                continue
            Y = np.interp(xp[inside], xj, yj)
            num += float(np.sum(np.abs(yp[inside] - Y) ** q))
            count += int(inside.sum())
    P = (num / count) ** (1.0 / q) if count else float("nan")
    return (P, count) if return_count else P


def curves_from_fit(fit) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """The selected points of a :class:`~scalingrheo.collapse.CollapseFit` as (ln x, ln F, d ln F) per phi."""
    phi = np.asarray(fit.flow["phi"].values, dtype=float)
    mask = np.asarray(fit.mask, dtype=bool)
    out = []
    for p in np.unique(np.round(phi[mask], 9)):
        on = mask & (np.abs(phi - p) <= 1e-9)
        with np.errstate(divide="ignore", invalid="ignore"):
            out.append((np.log(fit.x[on]), np.log(fit.F[on]), fit.log_error[on]))
    return out


def collapse_quality(fit) -> dict[str, float]:
    """Both measures for a fitted collapse, on its selected points grouped by phi.

    Parameters
    ----------
    fit : CollapseFit
        Its ``x``, ``F`` and per-point error of ln eta (``log_error``) are used.

    Returns
    -------
    dict
        ``houdayer_hartmann`` (S), ``bhattacharjee_seno`` (P, q = 1) and the overlap counts.
    """
    curves = curves_from_fit(fit)
    S, n_hh = houdayer_hartmann(curves, return_count=True)
    P, n_bs = bhattacharjee_seno(curves, return_count=True)
    return {"houdayer_hartmann": S, "bhattacharjee_seno": P, "n_overlap_hh": n_hh, "n_overlap_bs": n_bs}
