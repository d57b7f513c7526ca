"""The overdamped (St → 0) integrator: solve R·(U − U∞) = F each step with block-Jacobi CG.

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
pair by pair over the neighbour list and inverted by preconditioned conjugate gradients, with a
6 × 6 block-Jacobi preconditioner (drag plus the pair blocks of each particle, Cholesky-factored
once per step), warm-started from the previous step's velocities (linearly extrapolated from the two
previous substeps within an outer step).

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
from simulator.state import C_STEP, C_STEP_AT_BUILD, C_STRESS_STEPS, System, le_shift_at

TOLERANCE = 1e-4
"""Default CG stopping rule: |b − R W| <= TOLERANCE |b| (Euclidean norm over the 6N force/torque entries).
At phi = 0.56 the window means of eta_r and n_fc do not change between 1e-3 and 1e-6 (docs/benchmarks/integrators.md)."""

MAX_DISPLACEMENT = 5e-4
"""Default largest relative displacement of a near pair per substep, in units of a. At phi = 0.56,
sigma* ~ 7 (docs/benchmarks/integrators.md) it is both the cheapest and within 1.5 % of the converged eta_r:
larger substeps need disproportionately more CG iterations (the contact stiffness δ k grows)."""

SPRING_SAFETY = 0.5
"""Explicit-contact mode: δ <= SPRING_SAFETY · ζ / k for every contact (and repulsive) pair."""

MAX_ITERATIONS = 2000
"""CG iterations per solve before giving up (counted in ``work[W_UNCONVERGED]``)."""

# Entries of the diagnostics vector ``OverdampedImplicit.work`` (not physics state, not checkpointed).
W_SUBSTEPS = 0
W_ITERATIONS = 1
W_UNCONVERGED = 2
W_MIDSTEP_OVERFLOWS = 3
W_RESTICKS = 4
N_WORK = 5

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


@njit(cache=True)
def _b_column(c, s, a, nx, ny, nz):
    """Column c of B_s = [s I, a [n]x]: a translation s e_c (c < 3) or a rotation a (n x e_(c-3))."""
    if c < 3:
        return (s if c == 0 else 0.0), (s if c == 1 else 0.0), (s if c == 2 else 0.0)
    e = c - 3
    ex = 1.0 if e == 0 else 0.0
    ey = 1.0 if e == 1 else 0.0
    ez = 1.0 if e == 2 else 0.0
    return a * (ny * ez - nz * ey), a * (nz * ex - nx * ez), a * (nx * ey - ny * ex)


@njit(cache=True)
def _add_block(block, s, a, cn, ct, nx, ny, nz):
    """block += B_sᵀ C B_s for one end of a pair, B_s = [s I, a [n]×] (s = −1 for i, +1 for j)."""
    for c1 in range(6):
        b1x, b1y, b1z = _b_column(c1, s, a, nx, ny, nz)
        dn = b1x * nx + b1y * ny + b1z * nz
        cx = ct * b1x + (cn - ct) * dn * nx
        cy = ct * b1y + (cn - ct) * dn * ny
        cz = ct * b1z + (cn - ct) * dn * nz
        for c2 in range(6):
            b2x, b2y, b2z = _b_column(c2, s, a, nx, ny, nz)
            block[c1, c2] += cx * b2x + cy * b2y + cz * b2z


@njit(cache=True)
def block_jacobi(radius, pair_i, pair_j, n_pairs, normal, coef_n, coef_t, eta_f, factor):
    """Cholesky factors (lower, in place) of the 6 × 6 diagonal blocks of R, one per particle."""
    n = radius.shape[0]
    for i in range(n):
        a = radius[i]
        for r in range(6):
            for c in range(6):
                factor[i, r, c] = 0.0
        for c in range(3):
            factor[i, c, c] = 6.0 * math.pi * eta_f * a
            factor[i, 3 + c, 3 + c] = 8.0 * math.pi * eta_f * a * a * a
    for p in range(n_pairs):
        cn = coef_n[p]
        ct = coef_t[p]
        if cn == 0.0 and ct == 0.0:
            continue
        i = pair_i[p]
        j = pair_j[p]
        _add_block(factor[i], -1.0, radius[i], cn, ct, normal[p, 0], normal[p, 1], normal[p, 2])
        _add_block(factor[j], 1.0, radius[j], cn, ct, normal[p, 0], normal[p, 1], normal[p, 2])
    for i in range(n):
        m = factor[i]
        for c in range(6):
            d = m[c, c]
            for k in range(c):
                d -= m[c, k] * m[c, k]
            d = math.sqrt(d)
            m[c, c] = d
            for r in range(c + 1, 6):
                v = m[r, c]
                for k in range(c):
                    v -= m[r, k] * m[c, k]
                m[r, c] = v / d
            for r in range(c):
                m[r, c] = 0.0


@njit(cache=True)
def _precondition(factor, r, z):
    """z = M⁻¹ r with M the block diagonal of R (forward and back substitution per particle)."""
    for i in range(r.shape[0]):
        m = factor[i]
        for c in range(6):
            v = r[i, c]
            for k in range(c):
                v -= m[c, k] * z[i, k]
            z[i, c] = v / m[c, c]
        for c in range(5, -1, -1):
            v = z[i, c]
            for k in range(c + 1, 6):
                v -= m[k, c] * z[i, k]
            z[i, c] = v / m[c, c]


@njit(cache=True)
def _dot(x, y):
    s = 0.0
    for i in range(x.shape[0]):
        for c in range(6):
            s += x[i, c] * y[i, c]
    return s


@njit(cache=True)
def solve_resistance(x, b, radius, pair_i, pair_j, n_pairs, normal, coef_n, coef_t, eta_f, factor,
                     r, z, p, q, tolerance, max_iterations):
    """Solve R x = b by block-Jacobi preconditioned CG, starting from the given x.

    ``factor`` must hold :func:`block_jacobi` of the same coefficients; r, z, p, q are (N, 6)
    scratch arrays. Stops when |b − R x| <= tolerance |b|.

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
    target = tolerance * b_norm
    if math.sqrt(_dot(r, r)) <= target:
        return 0
    _precondition(factor, r, z)
    for i in range(n):
        for c in range(6):
            p[i, c] = z[i, c]
    rz = _dot(r, z)
    for it in range(max_iterations):
        apply_resistance(p, radius, pair_i, pair_j, n_pairs, normal, coef_n, coef_t, eta_f, q)
        alpha = rz / _dot(p, q)
        for i in range(n):
            for c in range(6):
                x[i, c] += alpha * p[i, c]
                r[i, c] -= alpha * q[i, c]
        if math.sqrt(_dot(r, r)) <= target:
            return it + 1
        _precondition(factor, r, z)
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
                        external, x, previous, b, r, z, p, q, factor, normal, distance, zeta_n, zeta_t, stiff_n, stiff_t,
                        coef_n, coef_t, sub_params, explicit_flags, scratch_stress,
                        tolerance, max_iterations, max_displacement, implicit_contacts, spring_safety, work):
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
                block_jacobi(radius, pair_i, pair_j, n_pair, normal, coef_n, coef_t, eta_f, factor)
                its = solve_resistance(x, b, radius, pair_i, pair_j, n_pair, normal, coef_n, coef_t, eta_f, factor,
                                       r, z, p, q, tolerance, max_iterations)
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
    """Overdamped (St → 0) dynamics: velocities from R·(U − U∞) = F by block-Jacobi CG each substep.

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

    Attributes
    ----------
    work : int64 array (N_WORK,)
        Substeps, CG iterations, unconverged solves and mid-step list overflows since creation
        (diagnostics only; not part of the physical state).
    """

    name = "overdamped"

    def __init__(self, tolerance: float = TOLERANCE, max_displacement: float = MAX_DISPLACEMENT,
                 implicit_contacts: bool = True, spring_safety: float = SPRING_SAFETY,
                 max_iterations: int = MAX_ITERATIONS, external: np.ndarray | None = None):
        if not (tolerance > 0 and max_displacement > 0 and spring_safety > 0 and max_iterations >= 1):
            raise ValueError(
                f"OverdampedImplicit: tolerance = {tolerance}, max_displacement = {max_displacement}, "
                f"spring_safety = {spring_safety}, max_iterations = {max_iterations}: all must be > 0")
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
            for name in ("distance", "zeta_n", "zeta_t", "stiff_n", "stiff_t", "coef_n", "coef_t"):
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
            s["external"], s["x"], s["previous"], s["b"], s["r"], s["z"], s["p"], s["q"], s["factor"], s["normal"], s["distance"],
            s["zeta_n"], s["zeta_t"], s["stiff_n"], s["stiff_t"], s["coef_n"], s["coef_t"],
            s["sub_params"], s["explicit_flags"], s["scratch_stress"],
            self.tolerance, self.max_iterations, self.max_displacement, self.implicit_contacts,
            self.spring_safety, self.work)


INTEGRATORS[OverdampedImplicit.name] = OverdampedImplicit
