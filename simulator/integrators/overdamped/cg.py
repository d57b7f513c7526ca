"""Preconditioned, deflated conjugate gradients for R W = b (:mod:`.resistance`, :mod:`.preconditioners`).

Warm-started by the caller. The three uniform translations, which no pair resists
and which are therefore close to the slowest modes once the contact network spans the box, are
solved exactly and projected out of the search directions (deflated CG). Why this is needed at the
default stiffness (docs/benchmarks/integrators.md): the conditioning of R hardly depends on k_n (the
clamped lubrication of touching pairs dominates it), but at k_n = 4.16e7 the sliding contacts that
re-stick flip between sliding and sticking from substep to substep, so the warm start is off by
about 30 % where at k_n = 1e7 it is nearly converged; block Jacobi without deflation (the solver
before this one) needed about 47 iterations per solve there, DILU with deflation about 15.
"""

from __future__ import annotations

import math

from numba import njit

from simulator.integrators.overdamped.preconditioners import precondition
from simulator.integrators.overdamped.resistance import apply_resistance


@njit(cache=True)
def _mean_translation(radius, eta_f, v, weighted):
    """(Σ_i w_i v_i)/(Σ_i ζ_i) over the translational entries, ζ_i = 6π η_f a_i, w_i = ζ_i if weighted else 1."""
    total = 0.0
    ux = 0.0
    uy = 0.0
    uz = 0.0
    for i in range(v.shape[0]):
        zeta = 6.0 * math.pi * eta_f * radius[i]
        w = zeta if weighted else 1.0
        total += zeta
        ux += w * v[i, 0]
        uy += w * v[i, 1]
        uz += w * v[i, 2]
    return ux / total, uy / total, uz / total


@njit(cache=True)
def _dot(x, y):
    s = 0.0
    for i in range(x.shape[0]):
        for c in range(6):
            s += x[i, c] * y[i, c]
    return s


@njit(cache=True)
def _search_direction(factor, radius, pair_j, start, order, normal, coef_n, coef_t, slide, eta_f, r, z, tmp):
    """z = M⁻¹ r, then z −= Z (Zᵀ R Z)⁻¹ (R Z)ᵀ z: R-orthogonal to the uniform translations Z."""
    precondition(factor, radius, pair_j, start, order, normal, coef_n, coef_t, slide, r, z, tmp)
    ux, uy, uz = _mean_translation(radius, eta_f, z, True)
    for i in range(z.shape[0]):
        z[i, 0] -= ux
        z[i, 1] -= uy
        z[i, 2] -= uz


@njit(cache=True)
def solve_resistance(x, b, radius, pair_i, pair_j, n_pairs, normal, coef_n, coef_t, slide, eta_f,
                     factor, start, order, r, z, p, q, tmp, tolerance, max_iterations):
    """Solve R x = b by DILU-preconditioned, deflated CG, starting from the given x.

    ``factor``, ``start``, ``order`` must hold :func:`prepare_preconditioner` of the same
    coefficients; r, z, p, q are (N, 6) and tmp (16, 6) scratch arrays. The
    three uniform translations Z (R Z = drag, pairs do not resist them: the slowest modes of a
    contact network spanning the box) are solved exactly and projected out of the search
    directions (deflated CG, Saad et al. 2000). Stops when |b − R x| <= tolerance |b|.

    Returns
    -------
    int
        Iterations used; −1 if ``max_iterations`` were not enough (x is the last iterate).
    """
    b_norm = math.sqrt(_dot(b, b))
    if b_norm == 0.0:
        x[:, :] = 0.0
        return 0
    apply_resistance(x, radius, pair_i, pair_j, n_pairs, normal, coef_n, coef_t, slide, eta_f, q)
    n = x.shape[0]
    for i in range(n):
        for c in range(6):
            r[i, c] = b[i, c] - q[i, c]
    # x += Z (Zᵀ R Z)⁻¹ Zᵀ r: the uniform velocity that balances the net force, so that Zᵀ r = 0
    ux, uy, uz = _mean_translation(radius, eta_f, r, False)
    for i in range(n):
        zeta = 6.0 * math.pi * eta_f * radius[i]
        x[i, 0] += ux
        x[i, 1] += uy
        x[i, 2] += uz
        r[i, 0] -= zeta * ux
        r[i, 1] -= zeta * uy
        r[i, 2] -= zeta * uz
    target = tolerance * b_norm
    if math.sqrt(_dot(r, r)) <= target:
        return 0
    _search_direction(factor, radius, pair_j, start, order, normal, coef_n, coef_t, slide, eta_f, r, z, tmp)
    for i in range(n):
        for c in range(6):
            p[i, c] = z[i, c]
    rz = _dot(r, z)
    for it in range(max_iterations):
        apply_resistance(p, radius, pair_i, pair_j, n_pairs, normal, coef_n, coef_t, slide, eta_f, q)
        alpha = rz / _dot(p, q)
        rr = 0.0
        for i in range(n):
            for c in range(6):
                x[i, c] += alpha * p[i, c]
                r[i, c] -= alpha * q[i, c]
                rr += r[i, c] * r[i, c]
        if math.sqrt(rr) <= target:
            return it + 1
        _search_direction(factor, radius, pair_j, start, order, normal, coef_n, coef_t, slide, eta_f, r, z, tmp)
        rz_new = _dot(r, z)
        beta = rz_new / rz
        rz = rz_new
        for i in range(n):
            for c in range(6):
                p[i, c] = z[i, c] + beta * p[i, c]
    return -1
