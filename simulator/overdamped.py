"""The overdamped (St → 0) integrator: solve R·(U − U∞) = F each step by preconditioned CG.

In the St → 0 limit of PHYSICS.md 2, every particle is force- and torque-free at every instant:

    drag(U) + lubrication(U) + contact + repulsion + activity = 0,

with the same drag and lubrication as :mod:`simulator.forces`. Both are linear in the velocities,
so with W = U − U∞ (U∞ = shear_rate y x̂ and Ω∞ = −shear_rate/2 ẑ for every particle) this is

    R · W = F_other + G(Δv∞),

where R is the resistance matrix (6N × 6N; drag 6π η_f a_i and 8π η_f a_i³ on the diagonal plus,
per pair, Bᵀ C B with B W = Δw the surface slip of W and C = ζ_n nn + ζ_t (I − nn)), and G(Δv∞) is
the lubrication force of the background flow: the pair forces that the explicit kernel computes for
particles moving affinely (relative surface velocity Δv∞ = shear_rate dy x̂ − (a_i + a_j) Ω∞ × n,
the Lees–Edwards velocity jump of an image included through the minimum-image dy). Drag vanishes on
U∞. So at any velocity the forces here are exactly those of ``forces.pair_forces`` and
``forces.drag_forces``: the two integrators describe the same model.

R is symmetric positive definite (drag > 0, each pair block Bᵀ C B ≥ 0). It is applied matrix-free
pair by pair over the neighbour list and inverted by preconditioned conjugate gradients,
warm-started from the previous step's velocities (linearly extrapolated from the two previous
substeps within an outer step). The preconditioner works on 6 × 6 blocks, one per particle, in
particle order, R = D + L + Lᵀ:

* ``"dilu"`` (default): block DILU, M = (D̃ + L_s) D̃⁻¹ (D̃ + L_s)ᵀ, where L_s keeps the pairs whose
  resistance is at least ``strong`` (25) times the drag 6π η_f a' (contacts and gaps below about
  1 % of a; half the pairs at phi = 0.56) and D̃_k = D_k − Σ_(i<k) A_ki D̃_i⁻¹ A_ik are the pivots of
  the incomplete block factorisation over those pairs (exact where the coupled pairs form a tree);
* ``"sgs"``: the same with D̃ = D, symmetric block Gauss–Seidel;
* ``"jacobi"``: D alone (the preconditioner before the DILU one).

M is symmetric positive definite whenever the pivots are, and they are (:func:`_dilu_factor`), so CG
stays valid. Its blocks (D or D̃) are set up again at the first solve of an outer step, after a
rebuild of the neighbour list, when a pair's coefficient has changed by more than a factor
``refresh_change`` (4) since the last set-up (a contact that starts or stops sliding or touching),
and at least every ``refresh_every`` (32) solves; in between they are used with the current L_s
(M is still SPD). With ``deflate`` (default) the three uniform translations, which no pair
resists and which are therefore close to the slowest modes once the contact network spans the
box, are solved exactly and projected out of the search directions (deflated CG). Why this is needed at the default stiffness (docs/benchmarks/integrators.md): the
conditioning of R hardly depends on k_n (the clamped lubrication of touching pairs dominates it),
but at k_n = 4.16e7 the sliding contacts that re-stick (below) flip between sliding and sticking
from substep to substep, so the warm start is off by about 30 % where at k_n = 1e7 it is nearly
converged; block Jacobi then needs about 47 iterations per solve, DILU with deflation about 15.

Contacts and repulsion are stiff. By default (``implicit_contacts=True``) they are linearised over
the step (linearly implicit Euler): a contact with normal stiffness k_n and (sticking) tangential
stiffness k_t exerts at the end of a step of length δ the force k_n (h + δ Δv·n) n + k_t (ξ + δ Δv_t),
so its stiffness enters R as extra pair resistance (δ k_n, δ k_t) of the same form as lubrication
(and the repulsion's δ f_r/λ e^(−h/λ) in the normal part). Sliding contacts keep their Coulomb
force explicit, except that a sliding contact whose solved slip turns back against its friction
force is made sticking again and the system solved again (:func:`restick`); without that, explicit
Coulomb forces chatter between ± the cap once δ k_t exceeds the pair's tangential resistance, which
biased eta_r by up to −75 % at phi = 0.56 (docs/benchmarks/integrators.md). Then the step is limited only by
the displacement per step. (The linearised stiffnesses act on the whole relative motion, so G(Δv∞)
above then also carries their affine part, δ k Δv∞.) With ``implicit_contacts=False`` everything but the hydrodynamics is explicit and the step is also
bounded by ``spring_safety`` · ζ / k over the contacts (ζ the pair's clamped lubrication plus the
reduced drag), which with the tangential spring against the weak logarithmic shear resistance is
about as small as the inertial step.

Time: the :class:`~simulator.state.System` step is a fixed outer step Δ = ``config.time_step``
(so t = step · Δ stays exact and the driver, checkpoints and measurements are unchanged). Each
outer step is covered by adaptive substeps δ ≤ ``max_displacement`` · a_min / v, v = 2 max|u − U∞| +
shear_rate · r_max (r_max the largest centre distance of an interacting pair; the velocities of the
last solve; spins slide surfaces but do not change gaps and are left out), equal in length within
an outer step. Per substep: solve W at the current positions; record the lubrication stress
with the solved velocities; move (explicit Euler) and wrap; re-evaluate contact and repulsion at the
new positions with ``forces.pair_forces`` (which advances the Cundall–Strack history by δ Δv_t with
the solved velocities, re-projects and caps it, exactly as in the inertial scheme) and record their
stress. Stresses are weighted by δ/Δ so that each outer step adds one time-averaged evaluation to
``system.stress`` (``counters[C_STRESS_STEPS]`` += 1), as :mod:`simulator.measure` expects.
``system.force``/``system.torque`` hold the explicit pair forces (contact + repulsion) of the
current state; ``system.vel``/``system.omega`` the last solved velocities (lab frame).

The Stokes number and the masses are not used: this is the St → 0 limit.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from simulator import forces as fk
from simulator.box import minimum_image, wrap_particle
from simulator.integrators import INTEGRATORS, OK, OVERFLOW, OVERLAP, Integrator, list_args, grow_list, rebuild_list, start_list
from simulator.neighbours import needs_rebuild
from simulator.state import C_BUILDS, C_STEP, C_STEP_AT_BUILD, C_STRESS_STEPS, System, le_shift_at

TOLERANCE = 1e-4
"""Default CG stopping rule: |b − R W| <= TOLERANCE |b| (Euclidean norm over the 6N force/torque entries).
At phi = 0.56 the window means of eta_r and n_fc do not change between 1e-3 and 1e-6 (docs/benchmarks/integrators.md)."""

MAX_DISPLACEMENT = 5e-4
"""Default largest relative displacement of a near pair per substep, in units of a. At phi = 0.56,
sigma* ~ 7 (docs/benchmarks/integrators.md) it is both the cheapest and within 1.5 % of the converged eta_r:
larger substeps need disproportionately more CG iterations (the contact stiffness δ k grows)."""

SPRING_SAFETY = 0.5
"""Explicit-contact mode: δ <= SPRING_SAFETY · ζ / k for every contact (and repulsive) pair."""

PRECONDITIONER = "dilu"
"""Default CG preconditioner (see :data:`PRECONDITIONERS`)."""

DEFLATE = True
"""Default: solve the three uniform translations exactly inside CG (see :func:`solve_resistance`)."""

REFRESH_EVERY = 32
"""Default: the preconditioner's blocks are set up again after at most this many CG solves."""

REFRESH_CHANGE = 4.0
"""Default: the preconditioner's blocks are also set up again when a pair's coefficient (ζ + δ k,
normal or tangential) has changed by more than this factor since the last set-up (a contact that
starts or stops sliding or touching), or when the neighbour list was rebuilt (see
:func:`coefficients_changed`). 2 instead of 4 set it up more often at
N = 500, k_n = 1e7 (every 1.9 against 2.3 solves) for the same iterations and 10 % more time
(docs/benchmarks/integrators.md)."""

STRONG = 25.0
"""Default: the Gauss–Seidel and DILU sweeps couple only pairs with a resistance of at least this
many times the drag 6π η_f a' (see :func:`pair_incidence`; 0: all pairs)."""

MAX_ITERATIONS = 2000
"""CG iterations per solve before giving up (counted in ``work[W_UNCONVERGED]``)."""

# Entries of the diagnostics vector ``OverdampedImplicit.work`` (not physics state, not checkpointed).
W_SUBSTEPS = 0
W_ITERATIONS = 1
W_UNCONVERGED = 2
W_MIDSTEP_OVERFLOWS = 3
W_RESTICKS = 4
W_REFRESHES = 5
N_WORK = 6

RESTICK_ROUNDS = 3
"""Re-solves per substep at most after sliding contacts re-stick (see :func:`restick`)."""


# ---------------------------------------------------------------------------------------------
# pair geometry and coefficients
# ---------------------------------------------------------------------------------------------
@njit(cache=True)
def pair_geometry(pos, radius, pair_i, pair_j, n_pairs, sliding, params, flags, normal, distance, zeta_n, zeta_t,
                  stiff_n, stiff_t):
    """Unit vectors, distances, lubrication coefficients and linearised stiffnesses of the listed pairs.

    Pairs beyond the interaction range (h >= reach · a') get all coefficients zero.

    Parameters
    ----------
    pos, radius, pair_i, pair_j, n_pairs, sliding, params, flags : as in ``forces.pair_forces``.
    normal : (capacity, 3) float array, out
        n = r_ij/|r_ij| (nearest Lees–Edwards image).
    distance : (capacity,) float array, out
        |r_ij| (a).
    zeta_n, zeta_t : (capacity,) float arrays, out
        Squeeze and shear lubrication coefficients (``forces.resistance_coefficients``), 0 without
        the lubrication flag.
    stiff_n, stiff_t : (capacity,) float arrays, out
        d|F|/dh of the normal contact spring plus the repulsion (k_n for h < 0, f_r/λ e^(−h/λ) for
        h > 0) and of the tangential spring (k_t for sticking frictional contacts, else 0), in
        code_force per a.

    Returns
    -------
    rate_limit : float
        The smallest ζ/k over the pairs with a stiffness (ζ = lubrication + reduced drag
        3π η_f a'), the relaxation time that bounds an explicit step (inf if none).
    """
    box_length = params[fk.P_L]
    shift = params[fk.P_SHIFT]
    eta_f = params[fk.P_ETA]
    k_n = params[fk.P_KN]
    k_t = params[fk.P_KT]
    f_r = params[fk.P_FR]
    debye = params[fk.P_DEBYE]
    reach = params[fk.P_REACH]
    clamp = params[fk.P_CLAMP]
    use_lubrication = flags[fk.F_LUBRICATION] != 0
    use_friction = flags[fk.F_FRICTION] != 0
    use_repulsion = flags[fk.F_REPULSION] != 0
    rate_limit = math.inf
    for p in range(n_pairs):
        i = pair_i[p]
        j = pair_j[p]
        dx, dy, dz, k = minimum_image(pos[j, 0] - pos[i, 0], pos[j, 1] - pos[i, 1], pos[j, 2] - pos[i, 2], box_length, shift)
        r = math.sqrt(dx * dx + dy * dy + dz * dz)
        a_i = radius[i]
        a_j = radius[j]
        a_min = min(a_i, a_j)
        h = r - a_i - a_j
        distance[p] = r
        normal[p, 0] = dx / r
        normal[p, 1] = dy / r
        normal[p, 2] = dz / r
        zeta_n[p] = 0.0
        zeta_t[p] = 0.0
        stiff_n[p] = 0.0
        stiff_t[p] = 0.0
        if h >= reach * a_min:
            continue
        if use_lubrication:
            zn, zt = fk.resistance_coefficients(a_i, a_j, h, eta_f, clamp)
            zeta_n[p] = zn
            zeta_t[p] = zt
        if h < 0.0:
            stiff_n[p] = k_n
            if use_friction and sliding[p] == 0:
                stiff_t[p] = k_t
        elif use_repulsion:
            stiff_n[p] = f_r / debye * math.exp(-h / debye)
        drag = 3.0 * math.pi * eta_f * a_min
        if stiff_n[p] > 0.0:
            rate_limit = min(rate_limit, (zeta_n[p] + drag) / stiff_n[p])
        if stiff_t[p] > 0.0:
            rate_limit = min(rate_limit, (zeta_t[p] + drag) / stiff_t[p])
    return rate_limit


@njit(cache=True)
def pair_coefficients(n_pairs, zeta_n, zeta_t, stiff_n, stiff_t, dt, coef_n, coef_t):
    """Pair resistance of the solve: ζ + dt · k (dt = 0 for explicit contacts)."""
    for p in range(n_pairs):
        coef_n[p] = zeta_n[p] + dt * stiff_n[p]
        coef_t[p] = zeta_t[p] + dt * stiff_t[p]


# ---------------------------------------------------------------------------------------------
# the resistance operator
# ---------------------------------------------------------------------------------------------
@njit(cache=True)
def _pair_force(cn, ct, nx, ny, nz, sx, sy, sz):
    """F_i = cn (Δv·n) n + ct (I − nn) Δv and its tangential part."""
    s_n = sx * nx + sy * ny + sz * nz
    tx = ct * (sx - s_n * nx)
    ty = ct * (sy - s_n * ny)
    tz = ct * (sz - s_n * nz)
    return cn * s_n * nx + tx, cn * s_n * ny + ty, cn * s_n * nz + tz, tx, ty, tz


@njit(cache=True)
def apply_resistance(x, radius, pair_i, pair_j, n_pairs, normal, coef_n, coef_t, eta_f, out):
    """out = R · x for a 6N vector x stored as (N, 6): velocities [:, :3], spins [:, 3:].

    R = diag(6π η_f a_i, 8π η_f a_i³) + Σ_pairs Bᵀ C B: the pair force on i for a motion x is
    F_i = C Δv with Δv = x_j − x_i − (a_i ω_i + a_j ω_j) × n, and R x holds minus the pair forces
    and torques (−F_i, +F_i, −a_i n × F_i^t, −a_j n × F_i^t) (code_force, code_force · a).
    """
    n = x.shape[0]
    for i in range(n):
        a = radius[i]
        zeta = 6.0 * math.pi * eta_f * a
        zeta_r = 8.0 * math.pi * eta_f * a * a * a
        for c in range(3):
            out[i, c] = zeta * x[i, c]
            out[i, 3 + c] = zeta_r * x[i, 3 + c]
    for p in range(n_pairs):
        cn = coef_n[p]
        ct = coef_t[p]
        if cn == 0.0 and ct == 0.0:
            continue
        i = pair_i[p]
        j = pair_j[p]
        a_i = radius[i]
        a_j = radius[j]
        nx = normal[p, 0]
        ny = normal[p, 1]
        nz = normal[p, 2]
        wx = a_i * x[i, 3] + a_j * x[j, 3]
        wy = a_i * x[i, 4] + a_j * x[j, 4]
        wz = a_i * x[i, 5] + a_j * x[j, 5]
        sx = x[j, 0] - x[i, 0] - (wy * nz - wz * ny)
        sy = x[j, 1] - x[i, 1] - (wz * nx - wx * nz)
        sz = x[j, 2] - x[i, 2] - (wx * ny - wy * nx)
        fx, fy, fz, tx, ty, tz = _pair_force(cn, ct, nx, ny, nz, sx, sy, sz)
        mx = ny * tz - nz * ty
        my = nz * tx - nx * tz
        mz = nx * ty - ny * tx
        out[i, 0] -= fx
        out[i, 1] -= fy
        out[i, 2] -= fz
        out[j, 0] += fx
        out[j, 1] += fy
        out[j, 2] += fz
        out[i, 3] -= a_i * mx
        out[i, 4] -= a_i * my
        out[i, 5] -= a_i * mz
        out[j, 3] -= a_j * mx
        out[j, 4] -= a_j * my
        out[j, 5] -= a_j * mz


@njit(cache=True)
def background_forces(radius, pair_i, pair_j, n_pairs, normal, distance, coef_n, coef_t, shear_rate, out):
    """Add the pair forces and torques of the affine motion (U∞, Ω∞) to ``out`` (N, 6).

    Δv∞ = shear_rate dy x̂ − (a_i + a_j) Ω∞ × n with Ω∞ = −shear_rate/2 ẑ and dy the y component of
    the nearest-image separation (which carries the Lees–Edwards velocity jump).
    """
    for p in range(n_pairs):
        cn = coef_n[p]
        ct = coef_t[p]
        if cn == 0.0 and ct == 0.0:
            continue
        i = pair_i[p]
        j = pair_j[p]
        a_i = radius[i]
        a_j = radius[j]
        nx = normal[p, 0]
        ny = normal[p, 1]
        nz = normal[p, 2]
        half = 0.5 * shear_rate * (a_i + a_j)
        # Ω∞ × n = (shear_rate/2)(n_y, −n_x, 0)
        sx = shear_rate * distance[p] * ny - half * ny
        sy = half * nx
        sz = 0.0
        fx, fy, fz, tx, ty, tz = _pair_force(cn, ct, nx, ny, nz, sx, sy, sz)
        mx = ny * tz - nz * ty
        my = nz * tx - nx * tz
        mz = nx * ty - ny * tx
        out[i, 0] += fx
        out[i, 1] += fy
        out[i, 2] += fz
        out[j, 0] -= fx
        out[j, 1] -= fy
        out[j, 2] -= fz
        out[i, 3] += a_i * mx
        out[i, 4] += a_i * my
        out[i, 5] += a_i * mz
        out[j, 3] += a_j * mx
        out[j, 4] += a_j * my
        out[j, 5] += a_j * mz


# ---------------------------------------------------------------------------------------------
# preconditioners
# ---------------------------------------------------------------------------------------------
# R = D + L + Lᵀ in 6 × 6 blocks, particles in index order (the neighbour list has pair_i < pair_j,
# so each pair's lower index is pair_i). The pair blocks follow from B_s = [s I, a [n]×] (s = −1 at
# pair_i, +1 at pair_j; [n]× w = n × w) and C = ζ_n nn + ζ_t (I − nn), using C [n]× = ζ_t [n]× and
# [n]×ᵀ C [n]× = ζ_t (I − nn): B_rᵀ C B_c = [[s_r s_c C, s_r a_c ζ_t [n]×], [−a_r s_c ζ_t [n]×, a_r a_c ζ_t (I − nn)]].
PRECONDITIONERS = {"jacobi": 0, "sgs": 1, "dilu": 2}
"""Preconditioner names and their codes in the kernels (see :func:`prepare_preconditioner`)."""
PC_JACOBI = 0
PC_SGS = 1
PC_DILU = 2


@njit(cache=True)
def _add_pair_block(block, i, s_r, a_r, s_c, a_c, cn, ct, nx, ny, nz):
    """block[i] += B_rᵀ C B_c (6 × 6): rows for the pair end r, columns for the end c (r = c: its diagonal part)."""
    nv = (nx, ny, nz)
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


@njit(cache=True)
def _block_apply(m, i, v, k):
    """v[k] = m[i] v[k] in place for a 6 × 6 block m[i] (an inverse from :func:`_invert_spd`)."""
    v0, v1, v2, v3, v4, v5 = v[k, 0], v[k, 1], v[k, 2], v[k, 3], v[k, 4], v[k, 5]
    for c in range(6):
        v[k, c] = (m[i, c, 0] * v0 + m[i, c, 1] * v1 + m[i, c, 2] * v2 + m[i, c, 3] * v3 + m[i, c, 4] * v4
                   + m[i, c, 5] * v5)


@njit(cache=True)
def diagonal_blocks(radius, pair_i, pair_j, n_pairs, normal, coef_n, coef_t, eta_f, block):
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
        _add_pair_block(block, i, -1.0, radius[i], -1.0, radius[i], cn, ct, nx, ny, nz)
        _add_pair_block(block, j, 1.0, radius[j], 1.0, radius[j], cn, ct, nx, ny, nz)


@njit(cache=True)
def block_jacobi(radius, pair_i, pair_j, n_pairs, normal, coef_n, coef_t, eta_f, factor, work):
    """Inverses of the 6 × 6 diagonal blocks of R, one per particle (``work`` a 6 × 6 scratch array)."""
    diagonal_blocks(radius, pair_i, pair_j, n_pairs, normal, coef_n, coef_t, eta_f, factor)
    for i in range(radius.shape[0]):
        _invert_spd(factor, i, work)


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
def _add_coupling(out, row, sign, x, src, s_src, a_src, s_dst, a_dst, cn, ct, nx, ny, nz):
    """out[row] += sign · B_dstᵀ C B_src x[src]: one pair's off-diagonal block applied to its source end."""
    wx = x[src, 3]
    wy = x[src, 4]
    wz = x[src, 5]
    # B_src x_src = s u + a n × ω
    sx = s_src * x[src, 0] + a_src * (ny * wz - nz * wy)
    sy = s_src * x[src, 1] + a_src * (nz * wx - nx * wz)
    sz = s_src * x[src, 2] + a_src * (nx * wy - ny * wx)
    fx, fy, fz, tx, ty, tz = _pair_force(cn, ct, nx, ny, nz, sx, sy, sz)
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
def _dilu_factor(radius, pair_j, start, order, normal, coef_n, coef_t, factor, tmp):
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
            for v in range(3):
                nxv = nx * tmp[6, v] + ny * tmp[7, v] + nz * tmp[8, v]
                tmp[9, v] = ct * tmp[6, v] + d * nx * nxv
                tmp[10, v] = ct * tmp[7, v] + d * ny * nxv
                tmp[11, v] = ct * tmp[8, v] + d * nz * nxv
            for u in range(3):
                cxn = tmp[9 + u, 0] * nx + tmp[9 + u, 1] * ny + tmp[9 + u, 2] * nz
                tmp[12 + u, 0] = ct * tmp[9 + u, 0] + d * cxn * nx
                tmp[12 + u, 1] = ct * tmp[9 + u, 1] + d * cxn * ny
                tmp[12 + u, 2] = ct * tmp[9 + u, 2] + d * cxn * nz
            # D̃_k −= B_kᵀ S B_k: (B_kᵀ S B_k)[e1, e2] = Σ_uv B_k[u, e1] S[u, v] B_k[v, e2], S B_k in tmp[3:6]
            _b_rows(tmp, 1.0, a_k, nx, ny, nz)
            for u in range(3):
                for e in range(6):
                    tmp[3 + u, e] = tmp[12 + u, 0] * tmp[0, e] + tmp[12 + u, 1] * tmp[1, e] + tmp[12 + u, 2] * tmp[2, e]
            for e1 in range(6):
                for e2 in range(6):
                    factor[k, e1, e2] -= tmp[0, e1] * tmp[3, e2] + tmp[1, e1] * tmp[4, e2] + tmp[2, e1] * tmp[5, e2]


@njit(cache=True)
def coefficients_changed(n_pairs, coef_n, coef_t, refresh_n, refresh_t, factor):
    """Whether any pair's coefficient differs from its value at the last set-up (``refresh_n``,
    ``refresh_t``) by more than ``factor`` either way (zero against nonzero counts as a change)."""
    for p in range(n_pairs):
        if coef_n[p] > factor * refresh_n[p] or refresh_n[p] > factor * coef_n[p]:
            return True
        if coef_t[p] > factor * refresh_t[p] or refresh_t[p] > factor * coef_t[p]:
            return True
    return False


@njit(cache=True)
def prepare_preconditioner(kind, refresh, strong, radius, pair_i, pair_j, n_pairs, normal, coef_n, coef_t, eta_f,
                           factor, start, order, tmp):
    """Set up the preconditioner ``kind`` (PC_JACOBI, PC_SGS or PC_DILU) for the current coefficients.

    Fills ``factor`` (N, 6, 6) with the inverses of the diagonal blocks D of R (Jacobi and symmetric
    Gauss–Seidel) or of the DILU pivots D̃ (:func:`_dilu_factor`), and, except for
    Jacobi, the pair incidence ``start`` (N + 1,), ``order`` (capacity,) of :func:`pair_incidence`.
    """
    if kind != PC_JACOBI:
        pair_incidence(radius, pair_i, pair_j, n_pairs, coef_n, coef_t, eta_f, strong, start, order)
    if not refresh:
        return
    if kind == PC_DILU:
        diagonal_blocks(radius, pair_i, pair_j, n_pairs, normal, coef_n, coef_t, eta_f, factor)
        _dilu_factor(radius, pair_j, start, order, normal, coef_n, coef_t, factor, tmp)
    else:
        block_jacobi(radius, pair_i, pair_j, n_pairs, normal, coef_n, coef_t, eta_f, factor, tmp[10:16])


@njit(cache=True)
def _precondition_jacobi(factor, r, z):
    """z = D⁻¹ r with D the block diagonal of R."""
    for i in range(r.shape[0]):
        for c in range(6):
            z[i, c] = r[i, c]
        _block_apply(factor, i, z, i)


@njit(cache=True)
def _precondition_sweeps(factor, radius, pair_j, start, order, normal, coef_n, coef_t, r, z, tmp):
    """z = M⁻¹ r, M = (F + L) F⁻¹ (F + L)ᵀ: a forward and a backward block sweep in particle order.

    F are the blocks of ``factor`` (F = D: symmetric Gauss–Seidel; F = D̃: DILU) and L the strictly
    lower block triangle of R over the pairs of the incidence ``start``/``order`` (all with a
    nonzero coefficient), applied pair by pair (:func:`_add_coupling`). M is symmetric positive
    definite whenever every F_i is.
    """
    n = r.shape[0]
    for i in range(n):
        for c in range(6):
            z[i, c] = r[i, c]
    # (F + L) y = r, y in z: pushed from each particle k to its later neighbours j
    for k in range(n):
        _block_apply(factor, k, z, k)
        for q in range(start[k], start[k + 1]):
            p = order[q]
            j = pair_j[p]
            _add_coupling(z, j, -1.0, z, k, -1.0, radius[k], 1.0, radius[j], coef_n[p], coef_t[p],
                          normal[p, 0], normal[p, 1], normal[p, 2])
    # (F + Lᵀ) z = F y: z_i = y_i − F_i⁻¹ Σ_(j>i) A_ij z_j
    for i in range(n - 1, -1, -1):
        for c in range(6):
            tmp[0, c] = 0.0
        for q in range(start[i], start[i + 1]):
            p = order[q]
            j = pair_j[p]
            _add_coupling(tmp, 0, 1.0, z, j, 1.0, radius[j], -1.0, radius[i], coef_n[p], coef_t[p],
                          normal[p, 0], normal[p, 1], normal[p, 2])
        _block_apply(factor, i, tmp, 0)
        for c in range(6):
            z[i, c] -= tmp[0, c]


@njit(cache=True)
def precondition(kind, factor, radius, pair_j, start, order, normal, coef_n, coef_t, r, z, tmp):
    """z = M⁻¹ r for the preconditioner set up by :func:`prepare_preconditioner`."""
    if kind == PC_JACOBI:
        _precondition_jacobi(factor, r, z)
    else:
        _precondition_sweeps(factor, radius, pair_j, start, order, normal, coef_n, coef_t, r, z, tmp)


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
def _search_direction(kind, deflate, factor, radius, pair_j, start, order, normal, coef_n, coef_t, eta_f, r, z, tmp):
    """z = M⁻¹ r, then with ``deflate`` z −= Z (Zᵀ R Z)⁻¹ (R Z)ᵀ z: R-orthogonal to the uniform translations Z."""
    precondition(kind, factor, radius, pair_j, start, order, normal, coef_n, coef_t, r, z, tmp)
    if deflate:
        ux, uy, uz = _mean_translation(radius, eta_f, z, True)
        for i in range(z.shape[0]):
            z[i, 0] -= ux
            z[i, 1] -= uy
            z[i, 2] -= uz


@njit(cache=True)
def solve_resistance(x, b, radius, pair_i, pair_j, n_pairs, normal, coef_n, coef_t, eta_f, kind, deflate,
                     factor, start, order, r, z, p, q, tmp, tolerance, max_iterations):
    """Solve R x = b by preconditioned CG, starting from the given x.

    ``factor``, ``start``, ``order`` must hold :func:`prepare_preconditioner` of the same ``kind``
    and coefficients; r, z, p, q are (N, 6) and tmp (16, 6) scratch arrays. With ``deflate`` the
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
    apply_resistance(x, radius, pair_i, pair_j, n_pairs, normal, coef_n, coef_t, eta_f, q)
    n = x.shape[0]
    for i in range(n):
        for c in range(6):
            r[i, c] = b[i, c] - q[i, c]
    if deflate:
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
    _search_direction(kind, deflate, factor, radius, pair_j, start, order, normal, coef_n, coef_t, eta_f, r, z, tmp)
    for i in range(n):
        for c in range(6):
            p[i, c] = z[i, c]
    rz = _dot(r, z)
    for it in range(max_iterations):
        apply_resistance(p, radius, pair_i, pair_j, n_pairs, normal, coef_n, coef_t, eta_f, q)
        alpha = rz / _dot(p, q)
        rr = 0.0
        for i in range(n):
            for c in range(6):
                x[i, c] += alpha * p[i, c]
                r[i, c] -= alpha * q[i, c]
                rr += r[i, c] * r[i, c]
        if math.sqrt(rr) <= target:
            return it + 1
        _search_direction(kind, deflate, factor, radius, pair_j, start, order, normal, coef_n, coef_t, eta_f, r, z, tmp)
        rz_new = _dot(r, z)
        beta = rz_new / rz
        rz = rz_new
        for i in range(n):
            for c in range(6):
                p[i, c] = z[i, c] + beta * p[i, c]
    return -1


@njit(cache=True)
def lubrication_stress(x, radius, pair_i, pair_j, n_pairs, normal, distance, zeta_n, zeta_t, shear_rate, weight, stress):
    """Add weight · Σ r_ij ⊗ F_i of the lubrication at the velocities U∞ + x to ``stress[S_LUBRICATION]``.

    The same force as ``forces.pair_forces``: F_i = ζ_n (u_ij·n) n + ζ_t (I − nn) Δv with the
    lab-frame (affine plus disturbance) velocities.
    """
    for p in range(n_pairs):
        zn = zeta_n[p]
        zt = zeta_t[p]
        if zn == 0.0 and zt == 0.0:
            continue
        i = pair_i[p]
        j = pair_j[p]
        a_i = radius[i]
        a_j = radius[j]
        nx = normal[p, 0]
        ny = normal[p, 1]
        nz = normal[p, 2]
        d = distance[p]
        half = 0.5 * shear_rate * (a_i + a_j)
        wx = a_i * x[i, 3] + a_j * x[j, 3]
        wy = a_i * x[i, 4] + a_j * x[j, 4]
        wz = a_i * x[i, 5] + a_j * x[j, 5]
        sx = shear_rate * d * ny - half * ny + x[j, 0] - x[i, 0] - (wy * nz - wz * ny)
        sy = half * nx + x[j, 1] - x[i, 1] - (wz * nx - wx * nz)
        sz = x[j, 2] - x[i, 2] - (wx * ny - wy * nx)
        fx, fy, fz, tx, ty, tz = _pair_force(zn, zt, nx, ny, nz, sx, sy, sz)
        dx = d * nx
        dy = d * ny
        dz = d * nz
        row = fk.S_LUBRICATION
        stress[row, 0] += weight * dx * fx
        stress[row, 1] += weight * dy * fy
        stress[row, 2] += weight * dz * fz
        stress[row, 3] += weight * dx * fy
        stress[row, 4] += weight * dx * fz
        stress[row, 5] += weight * dy * fz


@njit(cache=True)
def restick(x, radius, pair_i, pair_j, n_pairs, normal, distance, xi, sliding, stiff_t, k_t, shear_rate):
    """Give back the tangential stiffness k_t to sliding contacts whose solved slip reverses.

    A sliding contact keeps its Coulomb force k_t ξ (at the cap) explicit in the solve. If the solved
    slip Δv_t of the pair (affine plus disturbance) points against ξ, the contact is unloading and
    should stick: kept explicit, it would slide back by δ |Δv_t|, overshoot its elastic range
    |ξ| = μ_p |F_n| / k_t whenever δ k_t exceeds the pair's tangential resistance, and chatter
    between ± the cap. Returns the number of contacts switched (the caller then solves again).
    """
    changed = 0
    for p in range(n_pairs):
        if sliding[p] == 0 or stiff_t[p] != 0.0:
            continue
        i = pair_i[p]
        j = pair_j[p]
        a_i = radius[i]
        a_j = radius[j]
        d = distance[p]
        if d >= a_i + a_j:
            continue
        nx = normal[p, 0]
        ny = normal[p, 1]
        nz = normal[p, 2]
        half = 0.5 * shear_rate * (a_i + a_j)
        wx = a_i * x[i, 3] + a_j * x[j, 3]
        wy = a_i * x[i, 4] + a_j * x[j, 4]
        wz = a_i * x[i, 5] + a_j * x[j, 5]
        sx = shear_rate * d * ny - half * ny + x[j, 0] - x[i, 0] - (wy * nz - wz * ny)
        sy = half * nx + x[j, 1] - x[i, 1] - (wz * nx - wx * nz)
        sz = x[j, 2] - x[i, 2] - (wx * ny - wy * nx)
        # ξ is tangential (re-projected by pair_forces), so Δv · ξ = Δv_t · ξ
        if sx * xi[p, 0] + sy * xi[p, 1] + sz * xi[p, 2] < 0.0:
            stiff_t[p] = k_t
            changed += 1
    return changed


# ---------------------------------------------------------------------------------------------
# the step
# ---------------------------------------------------------------------------------------------
@njit(cache=True)
def explicit_forces(pos, vel, omega, radius, pair_i, pair_j, n_pairs, xi, sliding, sub_params, params, flags,
                    explicit_flags, dt, force, torque, scratch_stress, stress, weight, stats):
    """Contact and repulsion forces of the current state into ``force``/``torque`` (overwritten).

    Calls ``forces.pair_forces`` without lubrication and with the step ``dt`` (the Cundall–Strack
    history advances by dt · Δv_t of the given velocities), adding weight × their stress to
    ``stress``.
    """
    for c in range(sub_params.shape[0]):
        sub_params[c] = params[c]
    sub_params[fk.P_DT] = dt
    for c in range(flags.shape[0]):
        explicit_flags[c] = flags[c]
    explicit_flags[fk.F_LUBRICATION] = 0
    force[:, :] = 0.0
    torque[:, :] = 0.0
    scratch_stress[:, :] = 0.0
    fk.pair_forces(pos, vel, omega, radius, pair_i, pair_j, n_pairs[0], xi, sliding, sub_params, explicit_flags,
                   force, torque, scratch_stress, stats)
    for row in range(scratch_stress.shape[0]):
        if row == fk.S_LUBRICATION:
            continue
        for c in range(scratch_stress.shape[1]):
            stress[row, c] += weight * scratch_stress[row, c]


@njit(cache=True)
def _advance_overdamped(pos, vel, omega, radius, orientation, disp, force, torque,
                        pair_i, pair_j, xi, sliding, n_pairs, old_i, old_j, old_xi, old_sliding,
                        cell_head, cell_next, n_cells, skin, reach, max_range,
                        params, flags, counters, stress, stats, seed, tumble_steps, n_steps, overlap_abort,
                        external, x, previous, b, r, z, p, q, factor, start, order, tmp, normal, distance, zeta_n,
                        zeta_t, stiff_n, stiff_t, coef_n, coef_t, sub_params, explicit_flags, scratch_stress,
                        tolerance, max_iterations, max_displacement, implicit_contacts, spring_safety,
                        preconditioner, deflate, refresh_every, refresh_change, refresh_n, refresh_t, strong, work):
    n = pos.shape[0]
    big_dt = params[fk.P_DT]
    shear_rate = params[fk.P_SHEAR]
    box_length = params[fk.P_L]
    eta_f = params[fk.P_ETA]
    f_a = params[fk.P_FA]
    use_activity = flags[fk.F_ACTIVITY] != 0
    use_friction = flags[fk.F_FRICTION] != 0
    k_t = params[fk.P_KT]
    a_min = radius[0]
    for i in range(n):
        a_min = min(a_min, radius[i])
    pending_overflow = False
    for s in range(n_steps):
        step = counters[C_STEP]
        since = (step - counters[C_STEP_AT_BUILD]) * big_dt
        # look ahead over the whole outer step so that a rebuild mid-step is rare
        if needs_rebuild(pos, vel, disp, shear_rate, since, big_dt, max_range, skin):
            if not rebuild_list(pos, radius, params, flags, counters, disp, pair_i, pair_j, xi, sliding, n_pairs,
                                 old_i, old_j, old_xi, old_sliding, cell_head, cell_next, n_cells, skin, reach):
                return OVERFLOW, s
        # disturbance velocities of the last solve: the warm start
        for i in range(n):
            x[i, 0] = vel[i, 0] - shear_rate * pos[i, 1]
            x[i, 1] = vel[i, 1]
            x[i, 2] = vel[i, 2]
            x[i, 3] = omega[i, 0]
            x[i, 4] = omega[i, 1]
            x[i, 5] = omega[i, 2] + 0.5 * shear_rate
        elapsed = 0.0
        t0 = step * big_dt
        have_previous = False
        previous_dt = 1.0
        since_refresh = refresh_every  # the first solve of an outer step sets the preconditioner up
        builds_at_refresh = counters[C_BUILDS]
        while elapsed < big_dt:
            n_pair = n_pairs[0]
            rate_limit = pair_geometry(pos, radius, pair_i, pair_j, n_pair, sliding, params, flags, normal, distance,
                                       zeta_n, zeta_t, stiff_n, stiff_t)
            # step size from the displacement bound (and the springs when they are explicit)
            # (spins slide surfaces past each other but do not change gaps: they do not enter)
            v_max = 0.0
            for i in range(n):
                v2 = x[i, 0] * x[i, 0] + x[i, 1] * x[i, 1] + x[i, 2] * x[i, 2]
                if v2 > v_max:
                    v_max = v2
            speed = 2.0 * math.sqrt(v_max) + shear_rate * max_range
            dt_max = max_displacement * a_min / speed if speed > 0.0 else big_dt
            if not implicit_contacts:
                dt_max = min(dt_max, spring_safety * rate_limit)
            remaining = big_dt - elapsed
            pieces = math.ceil(remaining / dt_max * (1.0 - 1e-12))
            if pieces < 1:
                pieces = 1
            dt = remaining / pieces
            if pieces == 1:
                dt = remaining
            pair_coefficients(n_pair, zeta_n, zeta_t, stiff_n, stiff_t, dt if implicit_contacts else 0.0, coef_n, coef_t)
            # warm start: the last solution, linearly extrapolated from the one before within an outer step
            # (the outer step starts from the stored velocities alone, so runs do not depend on chunking)
            if have_previous:
                for i in range(n):
                    for c in range(6):
                        current = x[i, c]
                        x[i, c] = current + (current - previous[i, c]) * (dt / previous_dt)
                        previous[i, c] = current
            else:
                for i in range(n):
                    for c in range(6):
                        previous[i, c] = x[i, c]
            have_previous = True
            previous_dt = dt
            work[W_SUBSTEPS] += 1
            for attempt in range(RESTICK_ROUNDS + 1):
                # right-hand side: explicit pair forces, activity, external, and the background flow
                for i in range(n):
                    for c in range(3):
                        b[i, c] = force[i, c] + external[i, c]
                        b[i, 3 + c] = torque[i, c] + external[i, 3 + c]
                if use_activity:
                    for c in range(3):
                        mean = 0.0
                        for i in range(n):
                            mean += orientation[i, c]
                        mean /= n
                        for i in range(n):
                            b[i, c] += f_a * (orientation[i, c] - mean)
                background_forces(radius, pair_i, pair_j, n_pair, normal, distance, coef_n, coef_t, shear_rate, b)
                refresh = (since_refresh >= refresh_every or counters[C_BUILDS] != builds_at_refresh
                           or coefficients_changed(n_pair, coef_n, coef_t, refresh_n, refresh_t, refresh_change))
                if refresh:
                    since_refresh = 0
                    builds_at_refresh = counters[C_BUILDS]
                    for k in range(n_pair):
                        refresh_n[k] = coef_n[k]
                        refresh_t[k] = coef_t[k]
                    work[W_REFRESHES] += 1
                since_refresh += 1
                prepare_preconditioner(preconditioner, refresh, strong, radius, pair_i, pair_j, n_pair, normal, coef_n, coef_t, eta_f,
                                       factor, start, order, tmp)
                its = solve_resistance(x, b, radius, pair_i, pair_j, n_pair, normal, coef_n, coef_t, eta_f,
                                       preconditioner, deflate, factor, start, order, r, z, p, q, tmp,
                                       tolerance, max_iterations)
                if its < 0:
                    work[W_UNCONVERGED] += 1
                    work[W_ITERATIONS] += max_iterations
                else:
                    work[W_ITERATIONS] += its
                if not (implicit_contacts and use_friction) or attempt == RESTICK_ROUNDS:
                    break
                # sliding contacts whose slip turned back against the friction stick again (see restick)
                if restick(x, radius, pair_i, pair_j, n_pair, normal, distance, xi, sliding, stiff_t, k_t, shear_rate) == 0:
                    break
                work[W_RESTICKS] += 1
                pair_coefficients(n_pair, zeta_n, zeta_t, stiff_n, stiff_t, dt, coef_n, coef_t)
            weight = dt / big_dt
            lubrication_stress(x, radius, pair_i, pair_j, n_pair, normal, distance, zeta_n, zeta_t, shear_rate, weight, stress)
            # move with the solved velocities (explicit Euler), then wrap with the new Lees–Edwards shift
            for i in range(n):
                vel[i, 0] = shear_rate * pos[i, 1] + x[i, 0]
                vel[i, 1] = x[i, 1]
                vel[i, 2] = x[i, 2]
                omega[i, 0] = x[i, 3]
                omega[i, 1] = x[i, 4]
                omega[i, 2] = x[i, 5] - 0.5 * shear_rate
                for c in range(3):
                    disp[i, c] += dt * x[i, c]
                    pos[i, c] += dt * vel[i, c]
            elapsed += dt
            if pieces == 1:
                elapsed = big_dt
                shift = le_shift_at(step + 1, big_dt, shear_rate, box_length)
            else:
                strain = shear_rate * (t0 + elapsed)
                shift = (strain - math.floor(strain)) * box_length
            params[fk.P_SHIFT] = shift
            for i in range(n):
                wrap_particle(pos, vel, i, box_length, shift, shear_rate)
            # a list that might miss a pair during the next substep is rebuilt now
            since = (step - counters[C_STEP_AT_BUILD]) * big_dt + elapsed
            if elapsed < big_dt and needs_rebuild(pos, vel, disp, shear_rate, since, dt, max_range, skin):
                if not rebuild_list(pos, radius, params, flags, counters, disp, pair_i, pair_j, xi, sliding, n_pairs,
                                     old_i, old_j, old_xi, old_sliding, cell_head, cell_next, n_cells, skin, reach):
                    # keep the old list for the rest of this outer step and grow it before the next
                    pending_overflow = True
                    work[W_MIDSTEP_OVERFLOWS] += 1
            explicit_forces(pos, vel, omega, radius, pair_i, pair_j, n_pairs, xi, sliding, sub_params, params, flags,
                            explicit_flags, dt, force, torque, scratch_stress, stress, weight, stats)
            worst = stats[fk.STAT_MAX_REL_OVERLAP]
            if worst > overlap_abort or not math.isfinite(worst):
                counters[C_STEP] = step + 1
                counters[C_STRESS_STEPS] += 1
                return OVERLAP, s + 1
        step += 1
        counters[C_STEP] = step
        counters[C_STRESS_STEPS] += 1
        if use_activity and step % tumble_steps == 0:
            fk.draw_orientations(seed, step // tumble_steps, orientation)
        if pending_overflow:
            return OVERFLOW, s + 1
    return OK, n_steps


class OverdampedImplicit(Integrator):
    """Overdamped (St → 0) dynamics: velocities from R·(U − U∞) = F by preconditioned CG each substep.

    Parameters
    ----------
    tolerance : float
        CG relative residual |b − R W| / |b| at which a solve stops.
    max_displacement : float
        Largest relative displacement of a near pair per substep, in units of the smallest radius.
    implicit_contacts : bool
        Linearise the contact springs and the repulsion over the substep (default), or keep them
        explicit with the step bounded by ``spring_safety`` · ζ/k.
    spring_safety : float
        See ``implicit_contacts``.
    max_iterations : int
        CG iterations per solve before giving up (the step continues with the last iterate and
        ``work[W_UNCONVERGED]`` counts it).
    external : (N, 6) array, optional
        A constant external force (code_force) and torque on each particle, e.g. for tests.
    preconditioner : {"dilu", "sgs", "jacobi"}
        CG preconditioner (module docstring). ``preconditioner="jacobi", deflate=False,
        refresh_every=1`` is the solver as it was before the DILU preconditioner.
    deflate : bool
        Solve the uniform translations exactly inside CG (:func:`solve_resistance`).
    refresh_every, refresh_change : int, float
        Set the preconditioner's diagonal blocks (D or the DILU pivots) up again after at most
        ``refresh_every`` CG solves (1: every solve), or when a pair coefficient has changed by more
        than the factor ``refresh_change`` since the last set-up (module docstring).
    strong : float
        The Gauss–Seidel and DILU sweeps couple the pairs with max(ζ_n + δ k_n, ζ_t + δ k_t) at least
        ``strong`` times 6π η_f a' (0: all pairs); the others enter only through D.

    Attributes
    ----------
    work : int64 array (N_WORK,)
        Substeps, CG iterations, unconverged solves, mid-step list overflows, re-solves after
        re-sticking and preconditioner set-ups since creation (diagnostics only; not part of the
        physical state). CG solves = substeps + re-solves.
    """

    name = "overdamped"

    def __init__(self, tolerance: float = TOLERANCE, max_displacement: float = MAX_DISPLACEMENT,
                 implicit_contacts: bool = True, spring_safety: float = SPRING_SAFETY,
                 max_iterations: int = MAX_ITERATIONS, external: np.ndarray | None = None,
                 preconditioner: str = PRECONDITIONER, deflate: bool = DEFLATE, refresh_every: int = REFRESH_EVERY,
                 refresh_change: float = REFRESH_CHANGE, strong: float = STRONG):
        if not (tolerance > 0 and max_displacement > 0 and spring_safety > 0 and max_iterations >= 1):
            raise ValueError(
                f"OverdampedImplicit: tolerance = {tolerance}, max_displacement = {max_displacement}, "
                f"spring_safety = {spring_safety}, max_iterations = {max_iterations}: all must be > 0")
        if preconditioner not in PRECONDITIONERS:
            raise ValueError(f"OverdampedImplicit: preconditioner = {preconditioner!r}; "
                             f"expected one of {', '.join(map(repr, PRECONDITIONERS))}")
        self.preconditioner = preconditioner
        self.deflate = bool(deflate)
        if not refresh_every >= 1:
            raise ValueError(f"OverdampedImplicit: refresh_every = {refresh_every}; must be >= 1")
        self.refresh_every = int(refresh_every)
        if not refresh_change > 1:
            raise ValueError(f"OverdampedImplicit: refresh_change = {refresh_change}; must be > 1")
        self.refresh_change = float(refresh_change)
        if not strong >= 0:
            raise ValueError(f"OverdampedImplicit: strong = {strong}; must be >= 0")
        self.strong = float(strong)
        self.tolerance = float(tolerance)
        self.max_displacement = float(max_displacement)
        self.implicit_contacts = bool(implicit_contacts)
        self.spring_safety = float(spring_safety)
        self.max_iterations = int(max_iterations)
        self.external = None if external is None else np.ascontiguousarray(external, dtype=np.float64)
        self.work = np.zeros(N_WORK, np.int64)
        self._scratch = None

    # per-particle and per-pair work arrays, allocated once (again only when the list grows)
    def _arrays(self, system: System) -> dict:
        n = system.n
        capacity = system.nlist.capacity
        s = self._scratch
        if s is None or s["x"].shape[0] != n:
            s = {name: np.zeros((n, 6)) for name in ("x", "previous", "b", "r", "z", "p", "q")}
            s["factor"] = np.zeros((n, 6, 6))
            s["start"] = np.zeros(n + 1, np.int64)
            s["tmp"] = np.zeros((16, 6))
            s["sub_params"] = np.zeros(fk.N_PARAMS)
            s["explicit_flags"] = np.zeros(fk.N_FLAGS, np.int64)
            s["scratch_stress"] = np.zeros((3, 6))
            s["capacity"] = -1
            if self.external is None:
                s["external"] = np.zeros((n, 6))
            else:
                if self.external.shape != (n, 6):
                    raise ValueError(f"external force of shape {self.external.shape}; expected ({n}, 6)")
                s["external"] = self.external
        if s["capacity"] != capacity:
            s["normal"] = np.zeros((capacity, 3))
            s["order"] = np.zeros(capacity, np.int64)
            for name in ("distance", "zeta_n", "zeta_t", "stiff_n", "stiff_t", "coef_n", "coef_t", "refresh_n", "refresh_t"):
                s[name] = np.zeros(capacity)
            s["capacity"] = capacity
        self._scratch = s
        return s

    def _refuse_unsupported(self, system: System) -> None:
        # the explicit kernel runs with lubrication off here, so a rotational couple would be dropped silently
        if system.flags[fk.F_ROTATION]:
            raise NotImplementedError(
                "the overdamped integrator has no rotational ('pump') lubrication in its resistance matrix yet; "
                "run with integrator = 'inertial' or lubrication_rotation = False")

    def prepare(self, system: System) -> None:
        self._refuse_unsupported(system)
        nl = start_list(system)
        s = self._arrays(system)
        # contact forces of the initial state; dt = 0 leaves the history as it is
        explicit_forces(system.pos, system.vel, system.omega, system.radius, nl.pair_i, nl.pair_j, nl.n_pairs,
                        nl.xi, nl.sliding, s["sub_params"], system.params, system.flags, s["explicit_flags"], 0.0,
                        system.force, system.torque, s["scratch_stress"], np.zeros((3, 6)), 0.0, np.zeros(fk.N_STATS))

    def advance(self, system: System, n_steps: int, overlap_abort: float) -> tuple[int, int]:
        self._refuse_unsupported(system)
        return super().advance(system, n_steps, overlap_abort)

    def run_kernel(self, system: System, n_steps: int, overlap_abort: float) -> tuple[int, int]:
        nl = system.nlist
        # headroom, so that a rebuild in the middle of an outer step practically never overflows
        if nl.n_pairs[0] > 0.8 * nl.capacity:
            nl = grow_list(system)
        s = self._arrays(system)
        return _advance_overdamped(
            system.pos, system.vel, system.omega, system.radius, system.orientation, system.disp,
            system.force, system.torque,
            *list_args(nl), system.max_range,
            system.params, system.flags, system.counters, system.stress, system.stats,
            system.seed, system.tumble_steps, n_steps, overlap_abort,
            s["external"], s["x"], s["previous"], s["b"], s["r"], s["z"], s["p"], s["q"], s["factor"], s["start"],
            s["order"], s["tmp"], s["normal"], s["distance"],
            s["zeta_n"], s["zeta_t"], s["stiff_n"], s["stiff_t"], s["coef_n"], s["coef_t"],
            s["sub_params"], s["explicit_flags"], s["scratch_stress"],
            self.tolerance, self.max_iterations, self.max_displacement, self.implicit_contacts,
            self.spring_safety, PRECONDITIONERS[self.preconditioner], self.deflate, self.refresh_every,
            self.refresh_change, s["refresh_n"], s["refresh_t"], self.strong, self.work)


INTEGRATORS[OverdampedImplicit.name] = OverdampedImplicit
