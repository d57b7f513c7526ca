"""The resistance operator R of the overdamped integrator, applied matrix-free pair by pair.

In the St → 0 limit (docs/model.md) every particle is force- and torque-free at every
instant:

    drag(U) + lubrication(U) + contact + repulsion + activity = 0,

with the same drag and lubrication as :mod:`simulator.forces`. Both are linear in the velocities,
so with W = U − U∞ (U∞ = shear_rate y x̂ and Ω∞ = −shear_rate/2 ẑ for every particle) this is

    R · W = F_other + G(Δv∞),

where R is the resistance matrix (6N × 6N; drag 6π η_f a_i and 8π η_f a_i³ on the diagonal plus,
per pair, Bᵀ C B with B W = Δw the surface slip of W and C = ζ_n nn + ζ_t (I − nn)), and G(Δv∞) is
the lubrication force of the background flow: the pair forces that the explicit kernel computes for
particles moving affinely (relative surface velocity Δv∞ = shear_rate dy x̂ − (a_i + a_j) Ω∞ × n,
the Lees–Edwards velocity jump of an image included through the minimum-image dy). Drag vanishes on
U∞. So at any velocity the forces here are exactly those of ``forces.pair_forces`` and of the drag
in :mod:`simulator.body_forces`: the two integrators describe the same model.

R is symmetric positive definite (drag > 0, each pair block Bᵀ C B ≥ 0). Contacts and repulsion
linearised over a substep of length δ (:mod:`simulator.integrators.overdamped.stepper`) enter it as
extra pair resistance (δ k_n, δ k_t) of the same form as lubrication (:func:`pair_coefficients`).
"""

from __future__ import annotations

import math

from numba import njit

from simulator import forces as fk
from simulator.box import minimum_image


@njit(cache=True)
def pair_geometry(pos, radius, pair_i, pair_j, n_pairs, xi, sliding, params, flags, normal, distance, zeta_n, zeta_t,
                  stiff_n, stiff_t, stiff_e, slide, sliding_tangent):
    """Unit vectors, distances, lubrication coefficients and linearised stiffnesses of the listed pairs.

    Pairs beyond the interaction range (h >= reach · a') get all coefficients zero.

    Parameters
    ----------
    pos, radius, pair_i, pair_j, n_pairs, xi, sliding, params, flags : as in ``forces.pair_forces``.
    normal : (capacity, 3) float array, out
        n = r_ij/|r_ij| (nearest Lees–Edwards image).
    distance : (capacity,) float array, out
        |r_ij| (a).
    zeta_n, zeta_t : (capacity,) float arrays, out
        Squeeze and shear lubrication coefficients (``forces.resistance_coefficients``), 0 without
        the lubrication flag.
    stiff_n, stiff_t : (capacity,) float arrays, out
        d|F|/dh of the normal contact spring plus the repulsion (k_n for h < 0, f_r/λ e^(−h/λ) for
        h > 0) and of the tangential spring (k_t for every frictional contact, else 0), in
        code_force per a.
    stiff_e : (capacity,) float array, out
        With ``sliding_tangent``, k_t for a sliding contact: the tangential spring does not act along
        its sliding direction e (the Coulomb force there is explicit, at the cap); else 0.
    slide : (capacity, 4) float array, out
        Columns 0–2: e = ξ/|ξ| of a sliding contact with ``sliding_tangent`` (0 otherwise); column 3
        is left to :func:`pair_coefficients`.
    sliding_tangent : bool
        False (the integrator's default): a sliding contact has no tangential stiffness; its
        Coulomb force is explicit in the whole tangent plane. True: a sliding contact's friction is
        the cap μ_p F_n along ξ, and moving by δ Δv_t within a step turns k_t (ξ + δ Δv_t) onto the
        cap again, so the force along e stays μ_p F_n while a slip across e turns it with stiffness
        μ_p F_n / |t| for the trial t (the consistent tangent of the return to the cap). Here it gets
        k_t across e and none along it, C = ζ_n nn + (ζ_t + δ k_t)(I − nn) − δ k_t ee, and
        :func:`return_stiffness` scales k_t to k_t |ξ| / |t|.

    """
    box_length = params[0].box_length
    shift = params[0].shift
    eta_f = params[0].eta_f
    k_n = params[0].k_n
    k_t = params[0].k_t
    f_r = params[0].f_r
    debye = params[0].debye_length
    reach = params[0].reach
    clamp = params[0].gap_clamp
    use_lubrication = flags[0].lubrication
    use_friction = flags[0].friction
    use_repulsion = flags[0].repulsion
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
        stiff_e[p] = 0.0
        slide[p, 0] = 0.0
        slide[p, 1] = 0.0
        slide[p, 2] = 0.0
        if h >= reach * a_min:
            continue
        if use_lubrication:
            zn, zt = fk.resistance_coefficients(a_i, a_j, h, eta_f, clamp)
            zeta_n[p] = zn
            zeta_t[p] = zt
        if h < 0.0:
            stiff_n[p] = k_n
            if use_friction:
                if sliding[p] == 0:
                    stiff_t[p] = k_t
                elif sliding_tangent:
                    # ξ lies in the tangent plane of the last move; e is its part in the current one
                    along = xi[p, 0] * normal[p, 0] + xi[p, 1] * normal[p, 1] + xi[p, 2] * normal[p, 2]
                    ex = xi[p, 0] - along * normal[p, 0]
                    ey = xi[p, 1] - along * normal[p, 1]
                    ez = xi[p, 2] - along * normal[p, 2]
                    length = math.sqrt(ex * ex + ey * ey + ez * ez)
                    if length > 0.0:
                        stiff_t[p] = k_t
                        stiff_e[p] = k_t
                        slide[p, 0] = ex / length
                        slide[p, 1] = ey / length
                        slide[p, 2] = ez / length
        elif use_repulsion:
            stiff_n[p] = f_r / debye * math.exp(-h / debye)


@njit(cache=True)
def return_stiffness(x, radius, pair_i, pair_j, n_pairs, normal, distance, xi, stiff_t, stiff_e, dt, shear_rate):
    """Scale the tangential stiffness of each sliding contact to the consistent tangent at its predicted trial.

    The return to the cap, F = μ_p F_n t/|t| with the trial t = ξ + δ Δv_t, turns the force across e with
    stiffness μ_p F_n / |t| = k_t |ξ| / |t|: the full k_t only when the slip over the substep is small
    against the elastic range |ξ|. ``pair_geometry`` set k_t; here both ``stiff_t`` and ``stiff_e`` of a
    sliding contact are multiplied by |ξ| / |t| (at most 1), with t from the slip of the velocities ``x``
    (the warm start of the solve: the last solution, extrapolated) over ``dt``.
    """
    for p in range(n_pairs):
        if stiff_e[p] == 0.0:
            continue
        i = pair_i[p]
        j = pair_j[p]
        nx = normal[p, 0]
        ny = normal[p, 1]
        nz = normal[p, 2]
        along = xi[p, 0] * nx + xi[p, 1] * ny + xi[p, 2] * nz
        tx = xi[p, 0] - along * nx
        ty = xi[p, 1] - along * ny
        tz = xi[p, 2] - along * nz
        elastic = math.sqrt(tx * tx + ty * ty + tz * tz)
        sx, sy, sz = lab_slip(x, i, j, radius[i], radius[j], nx, ny, nz, distance[p], shear_rate)
        s_n = sx * nx + sy * ny + sz * nz
        tx += dt * (sx - s_n * nx)
        ty += dt * (sy - s_n * ny)
        tz += dt * (sz - s_n * nz)
        trial = math.sqrt(tx * tx + ty * ty + tz * tz)
        if trial > elastic:
            ratio = elastic / trial
            stiff_t[p] *= ratio
            stiff_e[p] *= ratio


@njit(cache=True)
def pair_coefficients(n_pairs, zeta_n, zeta_t, stiff_n, stiff_t, stiff_e, dt, coef_n, coef_t, slide):
    """Pair resistance of the solve: ζ + dt · k (dt = 0: the lubrication alone), and dt · stiff_e,
    the part of coef_t missing along a sliding contact's direction e, into ``slide[:, 3]``."""
    for p in range(n_pairs):
        coef_n[p] = zeta_n[p] + dt * stiff_n[p]
        coef_t[p] = zeta_t[p] + dt * stiff_t[p]
        slide[p, 3] = dt * stiff_e[p]


# ---------------------------------------------------------------------------------------------
# the resistance operator
# ---------------------------------------------------------------------------------------------
@njit(cache=True)
def slip_force(cn, ct, ce, ex, ey, ez, nx, ny, nz, sx, sy, sz):
    """F_i = C Δv, C = cn nn + ct (I − nn) − ce ee (e ⊥ n a unit vector or 0), and its tangential part."""
    s_n = sx * nx + sy * ny + sz * nz
    s_e = ce * (sx * ex + sy * ey + sz * ez)
    tx = ct * (sx - s_n * nx) - s_e * ex
    ty = ct * (sy - s_n * ny) - s_e * ey
    tz = ct * (sz - s_n * nz) - s_e * ez
    return cn * s_n * nx + tx, cn * s_n * ny + ty, cn * s_n * nz + tz, tx, ty, tz


@njit(cache=True)
def pair_frame(p, pair_i, pair_j, radius, normal):
    """List pair ``p``: its particles, their radii and its unit vector n (from :func:`pair_geometry`)."""
    i = pair_i[p]
    j = pair_j[p]
    return i, j, radius[i], radius[j], normal[p, 0], normal[p, 1], normal[p, 2]


@njit(cache=True)
def lab_slip(x, i, j, a_i, a_j, nx, ny, nz, d, shear_rate):
    """Δv of the pair (i, j) at distance ``d`` along n for the lab-frame motion U∞ + x: the
    affine part shear_rate d n_y x̂ − (a_i + a_j) Ω∞ × n plus x_j − x_i − (a_i ω_i + a_j ω_j) × n."""
    half = 0.5 * shear_rate * (a_i + a_j)
    wx = a_i * x[i, 3] + a_j * x[j, 3]
    wy = a_i * x[i, 4] + a_j * x[j, 4]
    wz = a_i * x[i, 5] + a_j * x[j, 5]
    sx = shear_rate * d * ny - half * ny + x[j, 0] - x[i, 0] - (wy * nz - wz * ny)
    sy = half * nx + x[j, 1] - x[i, 1] - (wz * nx - wx * nz)
    sz = x[j, 2] - x[i, 2] - (wx * ny - wy * nx)
    return sx, sy, sz


@njit(cache=True)
def apply_resistance(x, radius, pair_i, pair_j, n_pairs, normal, coef_n, coef_t, slide, eta_f, out):
    """out = R · x for a 6N vector x stored as (N, 6): velocities [:, :3], spins [:, 3:].

    R = diag(6π η_f a_i, 8π η_f a_i³) + Σ_pairs Bᵀ C B (C as in :func:`slip_force`, with ``slide``
    holding e and ce): the pair force on i for a motion x is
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
        i, j, a_i, a_j, nx, ny, nz = pair_frame(p, pair_i, pair_j, radius, normal)
        wx = a_i * x[i, 3] + a_j * x[j, 3]
        wy = a_i * x[i, 4] + a_j * x[j, 4]
        wz = a_i * x[i, 5] + a_j * x[j, 5]
        sx = x[j, 0] - x[i, 0] - (wy * nz - wz * ny)
        sy = x[j, 1] - x[i, 1] - (wz * nx - wx * nz)
        sz = x[j, 2] - x[i, 2] - (wx * ny - wy * nx)
        fx, fy, fz, tx, ty, tz = slip_force(cn, ct, slide[p, 3], slide[p, 0], slide[p, 1], slide[p, 2], nx, ny, nz,
                                            sx, sy, sz)
        mx = ny * tz - nz * ty
        my = nz * tx - nx * tz
        mz = nx * ty - ny * tx
        fk.scatter_pair(out, out, 3, i, j, a_i, a_j, -1.0, fx, fy, fz, mx, my, mz)


@njit(cache=True)
def background_forces(radius, pair_i, pair_j, n_pairs, normal, distance, coef_n, coef_t, slide, shear_rate, out):
    """Add the pair forces and torques of the affine motion (U∞, Ω∞) to ``out`` (N, 6).

    Δv∞ = shear_rate dy x̂ − (a_i + a_j) Ω∞ × n with Ω∞ = −shear_rate/2 ẑ and dy the y component of
    the nearest-image separation (which carries the Lees–Edwards velocity jump).
    """
    for p in range(n_pairs):
        cn = coef_n[p]
        ct = coef_t[p]
        if cn == 0.0 and ct == 0.0:
            continue
        i, j, a_i, a_j, nx, ny, nz = pair_frame(p, pair_i, pair_j, radius, normal)
        half = 0.5 * shear_rate * (a_i + a_j)
        # Ω∞ × n = (shear_rate/2)(n_y, −n_x, 0)
        sx = shear_rate * distance[p] * ny - half * ny
        sy = half * nx
        sz = 0.0
        fx, fy, fz, tx, ty, tz = slip_force(cn, ct, slide[p, 3], slide[p, 0], slide[p, 1], slide[p, 2], nx, ny, nz,
                                            sx, sy, sz)
        mx = ny * tz - nz * ty
        my = nz * tx - nx * tz
        mz = nx * ty - ny * tx
        fk.scatter_pair(out, out, 3, i, j, a_i, a_j, 1.0, fx, fy, fz, mx, my, mz)
