"""The block DILU preconditioner of the conjugate-gradient solve of R W = b.

It works on 6 × 6 blocks, one per particle, in particle order, R = D + L + Lᵀ:
M = (D̃ + L_s) D̃⁻¹ (D̃ + L_s)ᵀ, where L_s keeps the pairs whose resistance is at least ``strong``
(25) times the drag 6π η_f a' (contacts and gaps below about 1 % of a; half the pairs at phi =
0.56) and D̃_k = D_k − Σ_(i<k) A_ki D̃_i⁻¹ A_ik are the pivots of the incomplete block
factorisation over those pairs (exact where the coupled pairs form a tree). The block-Jacobi (D
alone) and symmetric Gauss–Seidel (D̃ = D) preconditioners it replaced were measured against it in
docs/benchmarks/integrators.md; the tests build them densely as references.

M is symmetric positive definite whenever the pivots are, and they are (:func:`_dilu_factor`), so CG
stays valid. When the blocks are set up again is the stepper's choice
(:mod:`simulator.integrators.overdamped.stepper`).
"""

from __future__ import annotations

import math

from numba import njit

from simulator.integrators.overdamped.resistance import slip_force


# ---------------------------------------------------------------------------------------------
# preconditioners
# ---------------------------------------------------------------------------------------------
# R = D + L + Lᵀ in 6 × 6 blocks, particles in index order (the neighbour list has pair_i < pair_j,
# so each pair's lower index is pair_i). The pair blocks follow from B_s = [s I, a [n]×] (s = −1 at
# pair_i, +1 at pair_j; [n]× w = n × w) and C = ζ_n nn + ζ_t (I − nn), using C [n]× = ζ_t [n]× and
# [n]×ᵀ C [n]× = ζ_t (I − nn): B_rᵀ C B_c = [[s_r s_c C, s_r a_c ζ_t [n]×], [−a_r s_c ζ_t [n]×, a_r a_c ζ_t (I − nn)]].
# A sliding contact adds −c_e ee (e ⊥ n): with m = n × e, eᵀ[n]× = −mᵀ and [n]×ᵀ e = −m, so its block gains
# [[−s_r s_c c_e eeᵀ, s_r a_c c_e e mᵀ], [a_r s_c c_e m eᵀ, −a_r a_c c_e m mᵀ]].


@njit(cache=True)
def _add_pair_block(block, i, s_r, a_r, s_c, a_c, cn, ct, ce, ex, ey, ez, nx, ny, nz):
    """block[i] += B_rᵀ C B_c (6 × 6): rows for the pair end r, columns for the end c (r = c: its diagonal part)."""
    nv = (nx, ny, nz)
    if ce != 0.0:
        ev = (ex, ey, ez)
        mv = (ny * ez - nz * ey, nz * ex - nx * ez, nx * ey - ny * ex)
        for u in range(3):
            for v in range(3):
                block[i, u, v] -= s_r * s_c * ce * ev[u] * ev[v]
                block[i, u, 3 + v] += s_r * a_c * ce * ev[u] * mv[v]
                block[i, 3 + u, v] += a_r * s_c * ce * mv[u] * ev[v]
                block[i, 3 + u, 3 + v] -= a_r * a_c * ce * mv[u] * mv[v]
    d = cn - ct
    for u in range(3):
        for v in range(3):
            delta = 1.0 if u == v else 0.0
            block[i, u, v] += s_r * s_c * (ct * delta + d * nv[u] * nv[v])
            block[i, 3 + u, 3 + v] += a_r * a_c * ct * (delta - nv[u] * nv[v])
    for u in range(3):
        v = (u + 1) % 3
        w = (u + 2) % 3
        # [n]×[u, v] = −n_w, [n]×[u, w] = +n_v (cyclic u, v, w)
        block[i, u, 3 + v] += -s_r * a_c * ct * nv[w]
        block[i, u, 3 + w] += s_r * a_c * ct * nv[v]
        block[i, 3 + u, v] += a_r * s_c * ct * nv[w]
        block[i, 3 + u, w] += -a_r * s_c * ct * nv[v]


@njit(cache=True)
def _invert_spd(m, i, work):
    """m[i]⁻¹ of the symmetric positive definite 6 × 6 block m[i], in place, through its Cholesky
    factor (``work`` a 6 × 6 scratch array). An explicit inverse makes each later solve 36
    multiply-adds. (The blocks are indexed, not sliced: views cost more than the arithmetic here.)"""
    # Cholesky factor L in the lower triangle of work (multiplications by 1/L_cc, not divisions)
    for c in range(6):
        d = m[i, c, c]
        for k in range(c):
            d -= work[c, k] * work[c, k]
        d = math.sqrt(d)
        inv_d = 1.0 / d
        work[c, c] = d
        for r in range(c + 1, 6):
            v = m[i, r, c]
            for k in range(c):
                v -= work[r, k] * work[c, k]
            work[r, c] = v * inv_d
    # L⁻¹ in the lower triangle of m[i] (its diagonal first: the reciprocals the rows below need)
    for c in range(6):
        m[i, c, c] = 1.0 / work[c, c]
    for c in range(6):
        for r in range(c + 1, 6):
            s = 0.0
            for k in range(c, r):
                s -= work[r, k] * m[i, k, c]
            m[i, r, c] = s * m[i, r, r]
    # m⁻¹ = L⁻ᵀ L⁻¹, row by row from the top: entry (r, c >= r) needs L⁻¹ rows >= c only,
    # so write it into the upper triangle first and mirror it at the end
    for r in range(6):
        for c in range(r, 6):
            s = 0.0
            for k in range(c, 6):
                s += m[i, k, r] * m[i, k, c]
            work[r, c] = s
    for r in range(6):
        for c in range(r, 6):
            m[i, r, c] = work[r, c]
            m[i, c, r] = work[r, c]


@njit(cache=True, inline="always")
def _block_apply(m, i, v, k):
    """v[k] = m[i] v[k] in place for a 6 × 6 block m[i] (an inverse from :func:`_invert_spd`).

    Inlined by numba (``inline="always"``): LLVM left it a call, made twice per particle in every
    preconditioner sweep; inlined, the overdamped integrator took 0.89-0.96 of the CPU per strain
    at N = 1000 (docs/benchmarks/simulator.md, "Helpers that take many arrays")."""
    v0, v1, v2, v3, v4, v5 = v[k, 0], v[k, 1], v[k, 2], v[k, 3], v[k, 4], v[k, 5]
    for c in range(6):
        v[k, c] = (m[i, c, 0] * v0 + m[i, c, 1] * v1 + m[i, c, 2] * v2 + m[i, c, 3] * v3 + m[i, c, 4] * v4
                   + m[i, c, 5] * v5)


@njit(cache=True)
def diagonal_blocks(radius, pair_i, pair_j, n_pairs, normal, coef_n, coef_t, slide, eta_f, block):
    """The 6 × 6 diagonal blocks of R, one per particle: drag plus B_sᵀ C B_s of each pair end."""
    n = radius.shape[0]
    for i in range(n):
        a = radius[i]
        for r in range(6):
            for c in range(6):
                block[i, r, c] = 0.0
        for c in range(3):
            block[i, c, c] = 6.0 * math.pi * eta_f * a
            block[i, 3 + c, 3 + c] = 8.0 * math.pi * eta_f * a * a * a
    for p in range(n_pairs):
        cn = coef_n[p]
        ct = coef_t[p]
        if cn == 0.0 and ct == 0.0:
            continue
        i = pair_i[p]
        j = pair_j[p]
        nx, ny, nz = normal[p, 0], normal[p, 1], normal[p, 2]
        ce, ex, ey, ez = slide[p, 3], slide[p, 0], slide[p, 1], slide[p, 2]
        _add_pair_block(block, i, -1.0, radius[i], -1.0, radius[i], cn, ct, ce, ex, ey, ez, nx, ny, nz)
        _add_pair_block(block, j, 1.0, radius[j], 1.0, radius[j], cn, ct, ce, ex, ey, ez, nx, ny, nz)


@njit(cache=True)
def pair_incidence(radius, pair_i, pair_j, n_pairs, coef_n, coef_t, eta_f, strong, start, order):
    """The strongly coupled pairs grouped by their lower end pair_i (CSR): ``order[start[k]:start[k + 1]]``
    are the pairs with pair_i = k and max(ζ_n + δ k_n, ζ_t + δ k_t) >= ``strong`` · 6π η_f a'
    (``strong`` = 0: every pair with a coefficient)."""
    n = radius.shape[0]
    for k in range(n + 1):
        start[k] = 0
    for p in range(n_pairs):
        if _is_strong(radius, pair_i, pair_j, p, coef_n, coef_t, eta_f, strong):
            start[pair_i[p] + 1] += 1
    for k in range(n):
        start[k + 1] += start[k]
    # counting sort with start[k] as the cursor of group k, then shifted back by one group
    for p in range(n_pairs):
        if _is_strong(radius, pair_i, pair_j, p, coef_n, coef_t, eta_f, strong):
            k = pair_i[p]
            order[start[k]] = p
            start[k] += 1
    for k in range(n, 0, -1):
        start[k] = start[k - 1]
    start[0] = 0


@njit(cache=True)
def _is_strong(radius, pair_i, pair_j, p, coef_n, coef_t, eta_f, strong):
    c = max(coef_n[p], coef_t[p])
    return c > 0.0 and c >= strong * 6.0 * math.pi * eta_f * min(radius[pair_i[p]], radius[pair_j[p]])


@njit(cache=True)
def _add_coupling(out, row, sign, x, src, s_src, a_src, s_dst, a_dst, cn, ct, slide, p, nx, ny, nz):
    """out[row] += sign · B_dstᵀ C B_src x[src]: one pair's off-diagonal block applied to its source end."""
    wx = x[src, 3]
    wy = x[src, 4]
    wz = x[src, 5]
    # B_src x_src = s u + a n × ω
    sx = s_src * x[src, 0] + a_src * (ny * wz - nz * wy)
    sy = s_src * x[src, 1] + a_src * (nz * wx - nx * wz)
    sz = s_src * x[src, 2] + a_src * (nx * wy - ny * wx)
    fx, fy, fz, tx, ty, tz = slip_force(cn, ct, slide[p, 3], slide[p, 0], slide[p, 1], slide[p, 2], nx, ny, nz,
                                        sx, sy, sz)
    # B_dstᵀ F = (s F, a [n]×ᵀ F) = (s F, −a n × F_t)
    f = sign * s_dst
    m = -sign * a_dst
    out[row, 0] += f * fx
    out[row, 1] += f * fy
    out[row, 2] += f * fz
    out[row, 3] += m * (ny * tz - nz * ty)
    out[row, 4] += m * (nz * tx - nx * tz)
    out[row, 5] += m * (nx * ty - ny * tx)


@njit(cache=True)
def _b_rows(tmp, s, a, nx, ny, nz):
    """The three rows of B_s = [s I, a [n]×] as 6-vectors in tmp[0:3] (row c of [n]× is −(n × e_c))."""
    for c in range(3):
        for e in range(6):
            tmp[c, e] = 0.0
        tmp[c, c] = s
    tmp[0, 3], tmp[0, 4], tmp[0, 5] = 0.0, -a * nz, a * ny
    tmp[1, 3], tmp[1, 4], tmp[1, 5] = a * nz, 0.0, -a * nx
    tmp[2, 3], tmp[2, 4], tmp[2, 5] = -a * ny, a * nx, 0.0


@njit(cache=True)
def _dilu_factor(radius, pair_j, start, order, normal, coef_n, coef_t, slide, factor, tmp):
    """Block DILU in place: ``factor`` holds the diagonal blocks D on entry and the inverses of the pivots
    D̃_k = D_k − Σ_(i<k, pair (i, k)) A_ki D̃_i⁻¹ A_ik on exit (particles in index order, over the
    pairs of the incidence ``start``/``order``).

    For a pair (i, k), A_ki D̃_i⁻¹ A_ik = B_kᵀ S B_k with the 3 × 3 S = C (B_i D̃_i⁻¹ B_iᵀ) C. Each
    D̃_i >= drag + Σ over its pairs (i, k > i) of B_iᵀ C B_i, so every subtraction takes at most the
    pair's own B_kᵀ C B_k out of D_k: D̃_k >= drag_k > 0, the factorisation never breaks down.
    ``tmp`` is a (16, 6) scratch array.
    """
    n = radius.shape[0]
    for i in range(n):
        _invert_spd(factor, i, tmp[10:16])
        a_i = radius[i]
        for q in range(start[i], start[i + 1]):
            p = order[q]
            cn = coef_n[p]
            ct = coef_t[p]
            k = pair_j[p]
            a_k = radius[k]
            nx = normal[p, 0]
            ny = normal[p, 1]
            nz = normal[p, 2]
            # rows of B_i (tmp[0:3]) and D̃_i⁻¹ times them (tmp[3:6])
            _b_rows(tmp, -1.0, a_i, nx, ny, nz)
            for c in range(3):
                for e in range(6):
                    tmp[3 + c, e] = tmp[c, e]
                _block_apply(factor, i, tmp, 3 + c)
            # X = B_i D̃_i⁻¹ B_iᵀ in tmp[6:9, :3]; CX in tmp[9:12, :3]; S = C X C in tmp[12:15, :3]
            for u in range(3):
                for v in range(3):
                    s = 0.0
                    for e in range(6):
                        s += tmp[u, e] * tmp[3 + v, e]
                    tmp[6 + u, v] = s
            d = cn - ct
            ce = slide[p, 3]
            ex = slide[p, 0]
            ey = slide[p, 1]
            ez = slide[p, 2]
            for v in range(3):
                nxv = nx * tmp[6, v] + ny * tmp[7, v] + nz * tmp[8, v]
                exv = ce * (ex * tmp[6, v] + ey * tmp[7, v] + ez * tmp[8, v])
                tmp[9, v] = ct * tmp[6, v] + d * nx * nxv - exv * ex
                tmp[10, v] = ct * tmp[7, v] + d * ny * nxv - exv * ey
                tmp[11, v] = ct * tmp[8, v] + d * nz * nxv - exv * ez
            for u in range(3):
                cxn = tmp[9 + u, 0] * nx + tmp[9 + u, 1] * ny + tmp[9 + u, 2] * nz
                cxe = ce * (tmp[9 + u, 0] * ex + tmp[9 + u, 1] * ey + tmp[9 + u, 2] * ez)
                tmp[12 + u, 0] = ct * tmp[9 + u, 0] + d * cxn * nx - cxe * ex
                tmp[12 + u, 1] = ct * tmp[9 + u, 1] + d * cxn * ny - cxe * ey
                tmp[12 + u, 2] = ct * tmp[9 + u, 2] + d * cxn * nz - cxe * ez
            # D̃_k −= B_kᵀ S B_k: (B_kᵀ S B_k)[e1, e2] = Σ_uv B_k[u, e1] S[u, v] B_k[v, e2], S B_k in tmp[3:6]
            _b_rows(tmp, 1.0, a_k, nx, ny, nz)
            for u in range(3):
                for e in range(6):
                    tmp[3 + u, e] = tmp[12 + u, 0] * tmp[0, e] + tmp[12 + u, 1] * tmp[1, e] + tmp[12 + u, 2] * tmp[2, e]
            for e1 in range(6):
                for e2 in range(6):
                    factor[k, e1, e2] -= tmp[0, e1] * tmp[3, e2] + tmp[1, e1] * tmp[4, e2] + tmp[2, e1] * tmp[5, e2]


@njit(cache=True)
def coefficients_changed(n_pairs, coef_n, coef_t, slide, refresh_n, refresh_t, refresh_e, factor):
    """Whether any pair's coefficient differs from its value at the last set-up (``refresh_n``,
    ``refresh_t``, ``refresh_e``: the tangential coefficient along a sliding contact's direction,
    coef_t − ce) by more than ``factor`` either way (zero against nonzero counts as a change)."""
    for p in range(n_pairs):
        along = coef_t[p] - slide[p, 3]
        if along > factor * refresh_e[p] or refresh_e[p] > factor * along:
            return True
        if coef_n[p] > factor * refresh_n[p] or refresh_n[p] > factor * coef_n[p]:
            return True
        if coef_t[p] > factor * refresh_t[p] or refresh_t[p] > factor * coef_t[p]:
            return True
    return False


@njit(cache=True)
def prepare_preconditioner(refresh, strong, radius, pair_i, pair_j, n_pairs, normal, coef_n, coef_t, slide, eta_f,
                           factor, start, order, tmp):
    """Set up the DILU preconditioner for the current coefficients.

    Fills the pair incidence ``start`` (N + 1,), ``order`` (capacity,) of :func:`pair_incidence`
    and, when ``refresh``, ``factor`` (N, 6, 6) with the inverses of the DILU pivots D̃
    (:func:`_dilu_factor`); otherwise the pivots of the last set-up are kept.
    """
    pair_incidence(radius, pair_i, pair_j, n_pairs, coef_n, coef_t, eta_f, strong, start, order)
    if not refresh:
        return
    diagonal_blocks(radius, pair_i, pair_j, n_pairs, normal, coef_n, coef_t, slide, eta_f, factor)
    _dilu_factor(radius, pair_j, start, order, normal, coef_n, coef_t, slide, factor, tmp)


@njit(cache=True)
def precondition(factor, radius, pair_j, start, order, normal, coef_n, coef_t, slide, r, z, tmp):
    """z = M⁻¹ r, M = (D̃ + L_s) D̃⁻¹ (D̃ + L_s)ᵀ: a forward and a backward block sweep in particle order.

    D̃ are the pivots in ``factor`` (their inverses) and L_s the strictly lower block triangle of R
    over the pairs of the incidence ``start``/``order`` (all with a nonzero coefficient), applied
    pair by pair (:func:`_add_coupling`). M is symmetric positive definite whenever every D̃_i is.
    """
    n = r.shape[0]
    for i in range(n):
        for c in range(6):
            z[i, c] = r[i, c]
    # (D̃ + L) y = r, y in z: pushed from each particle k to its later neighbours j
    for k in range(n):
        _block_apply(factor, k, z, k)
        for q in range(start[k], start[k + 1]):
            p = order[q]
            j = pair_j[p]
            _add_coupling(z, j, -1.0, z, k, -1.0, radius[k], 1.0, radius[j], coef_n[p], coef_t[p], slide, p,
                          normal[p, 0], normal[p, 1], normal[p, 2])
    # (D̃ + Lᵀ) z = D̃ y: z_i = y_i − D̃_i⁻¹ Σ_(j>i) A_ij z_j
    for i in range(n - 1, -1, -1):
        for c in range(6):
            tmp[0, c] = 0.0
        for q in range(start[i], start[i + 1]):
            p = order[q]
            j = pair_j[p]
            _add_coupling(tmp, 0, 1.0, z, j, 1.0, radius[j], -1.0, radius[i], coef_n[p], coef_t[p], slide, p,
                          normal[p, 0], normal[p, 1], normal[p, 2])
        _block_apply(factor, i, tmp, 0)
        for c in range(6):
            z[i, c] -= tmp[0, c]
