"""The overdamped (St → 0) integrator: solve R·(U − U∞) = F each substep by preconditioned CG.

The resistance operator R is in :mod:`.resistance`, its preconditioners in :mod:`.preconditioners`
and the solver in :mod:`.cg`; this module steps. R is inverted by preconditioned conjugate gradients,
warm-started from the previous step's velocities (linearly extrapolated from the two previous
substeps within an outer step). The preconditioner's blocks (the DILU pivots D̃) are set up again at the first
solve of an outer step, after a rebuild of the neighbour list, when a pair's coefficient has changed
by more than a factor ``refresh_change`` (4) since the last set-up (a contact that starts or stops
sliding or touching), and at least every :data:`REFRESH_EVERY` (32) solves; in between they are used
with the current L_s (M is still SPD).

Contacts and repulsion are stiff. They are linearised over
the step (linearly implicit Euler): a contact with normal stiffness k_n and (sticking) tangential
stiffness k_t exerts at the end of a step of length δ the force k_n (h + δ Δv·n) n + k_t (ξ + δ Δv_t),
so its stiffness enters R as extra pair resistance (δ k_n, δ k_t) of the same form as lubrication
(and the repulsion's δ f_r/λ e^(−h/λ) in the normal part). A sliding contact keeps its Coulomb
force explicit in the whole tangent plane (the default). With ``sliding_tangent=True`` it is explicit
only along its sliding direction e = ξ/|ξ| and linearised across it with the consistent tangent of
the return to the cap, stiffness μ_p F_n/|t| = k_t |ξ|/|t| for the trial t = ξ + δ Δv_t
(``pair_geometry``, ``return_stiffness``; pair resistance ζ_t + δ k' in the tangent plane less δ k' ee).
Explicit in the whole plane, a slip across e comes out up to 7 times larger than the spring allows,
the contact is judged to reverse and re-stuck, and 93 % of the substeps solve twice with 5 times the
CG iterations; linearised, that chatter is gone and a run costs 2.8-4.6 times less, but its long-run
eta_r at sigma* = inf came out 20-40 % higher than the default scheme's
(:data:`SLIDING_TANGENT`; docs/benchmarks/integrators.md, "Sliding contacts linearised across their direction").
A sliding contact whose solved slip turns back against its friction force is made sticking
again and the system solved again (:func:`restick`); without that, explicit
Coulomb forces chatter between ± the cap once δ k_t exceeds the pair's tangential resistance, which
biased eta_r by up to −75 % at phi = 0.56 (docs/benchmarks/integrators.md). Then the step is limited only by
the displacement per step. (The linearised stiffnesses act on the whole relative motion, so G(Δv∞)
above then also carries their affine part, δ k Δv∞.) Explicit contacts, with the step bounded by
ζ / k over the contacts, needed a step about as small as the inertial one; that measurement, and
those of the block-Jacobi and symmetric Gauss–Seidel preconditioners and of CG without deflation,
are in docs/benchmarks/integrators.md (the solvers themselves are in the git history).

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
from typing import NamedTuple

import numpy as np
from numba import njit

from simulator import body_forces as bf
from simulator import forces as fk
from simulator import parameters
from simulator.integrators.base import (OK, OVERFLOW, OVERLAP, Integrator, grow_list, list_arrays, particles_of,
                                        rebuild_list, run_arrays, start_list)
from simulator.integrators.overdamped.cg import solve_resistance
from simulator.integrators.overdamped.preconditioners import coefficients_changed, prepare_preconditioner
from simulator.integrators.overdamped.resistance import (background_forces, lab_slip, pair_coefficients, pair_frame,
                                                         pair_geometry, return_stiffness, slip_force)
from simulator.neighbours import needs_rebuild
from simulator.state import (C_BUILDS, C_STEP, C_STEP_AT_BUILD, C_STRESS_STEPS, System, in_box, le_shift_at,
                             wrap_counting_images)

TOLERANCE = 1e-4
"""Default CG stopping rule: |b − R W| <= TOLERANCE |b| (Euclidean norm over the 6N force/torque entries).
At phi = 0.56 the window means of eta_r and n_fc do not change between 1e-3 and 1e-6 (docs/benchmarks/integrators.md)."""

MAX_DISPLACEMENT = 5e-4
"""Default largest relative displacement of a near pair per substep, in units of a. With the default
(explicit) sliding contacts, larger substeps need disproportionately more CG iterations. With the
option ``sliding_tangent=True``, 1e-3 and 2e-3 cost 1.3-2.1 times less CPU than 5e-4 at phi = 0.56
and shift the mean eta_r of a 0.02-strain window by up to 0.5 % and 1.0 % (sigma* = inf;
docs/benchmarks/integrators.md, "Sliding contacts linearised across their direction")."""

REFRESH_EVERY = 32
"""The preconditioner's blocks are set up again after at most this many CG solves (setting them up
at every solve took the same iterations and up to 50 % more time at k_n = 1e7:
docs/benchmarks/integrators.md, the preconditioner table)."""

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

SLIDING_TANGENT = False
"""Default of ``OverdampedImplicit(sliding_tangent=...)``: sliding contacts explicit in the whole
tangent plane (False), the scheme whose eta_r agrees with the inertial integrator (452 ± 14 against
437 ± 29 at N = 1000, sigma* = inf over 2 strain). Linearising them across their direction (True)
costs 2.8-5.6 times less CPU per strain there, but from the same packing it gave 578-642 over 2-8
strain (607 with max_displacement 1e-4) against 452-511 over 2-5.5 strain for the default, with more
contacts (n_fc 3.12-3.16 against 3.06-3.10), a difference that 0.02-strain windows do not show and a
smaller step does not remove (docs/benchmarks/time_to_accuracy.md, 2026-12-24). From four packings
(2026-12-25) it is +22 ± 11 % in eta_r against the inertial default, with the standard error from the
scatter between packings, and +0.082 ± 0.015 in n_fc: about 40 more sticking contacts of 1540. At
sigma* ~ 5 it is +16-28 % (one packing, 1.3-2 standard errors) and, with its larger fluctuations, slower
to a 5 % error bar than the inertial default; at sigma* ~ 0.05 it agrees. A CG tolerance of 1e-6 instead
of 1e-4 leaves it there (644 ± 49, n_fc 3.16, at 2.1 times the CPU). It stays an option until that is
understood."""

RESTICK_ROUNDS = 3
"""Re-solves per substep at most after sliding contacts re-stick (see :func:`restick`)."""


# ---------------------------------------------------------------------------------------------
# pair geometry and coefficients
# ---------------------------------------------------------------------------------------------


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
        i, j, a_i, a_j, nx, ny, nz = pair_frame(p, pair_i, pair_j, radius, normal)
        d = distance[p]
        sx, sy, sz = lab_slip(x, i, j, a_i, a_j, nx, ny, nz, d, shear_rate)
        fx, fy, fz, tx, ty, tz = slip_force(zn, zt, 0.0, 0.0, 0.0, 0.0, nx, ny, nz, sx, sy, sz)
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
def restick(x, radius, pair_i, pair_j, n_pairs, normal, distance, xi, sliding, stiff_t, stiff_e, k_t, shear_rate):
    """Give back the tangential stiffness along e to sliding contacts whose solved slip reverses.

    A sliding contact keeps its Coulomb force k_t ξ (at the cap) explicit along its direction
    e = ξ/|ξ| in the solve (``pair_geometry``). If the solved slip Δv_t of the pair (affine plus
    disturbance) points against ξ, the contact is unloading and should stick: kept explicit, it
    would slide back by δ |Δv_t|, overshoot its elastic range |ξ| = μ_p |F_n| / k_t whenever δ k_t
    exceeds the pair's tangential resistance, and chatter between ± the cap. Returns the number of
    contacts switched (``stiff_t`` = k_t and ``stiff_e`` = 0: sticking; the caller then solves again).
    """
    changed = 0
    for p in range(n_pairs):
        if sliding[p] == 0 or (stiff_e[p] == 0.0 and stiff_t[p] != 0.0):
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
        sx, sy, sz = lab_slip(x, i, j, a_i, a_j, nx, ny, nz, d, shear_rate)
        # ξ is tangential (re-projected by pair_forces), so Δv · ξ = Δv_t · ξ
        if sx * xi[p, 0] + sy * xi[p, 1] + sz * xi[p, 2] < 0.0:
            stiff_t[p] = k_t
            stiff_e[p] = 0.0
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
    sub_params[0] = params[0]
    sub_params[0].dt = dt
    explicit_flags[0] = flags[0]
    explicit_flags[0].lubrication = False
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


class SolverScratch(NamedTuple):
    """The work arrays of the overdamped kernel (per particle, per list pair, and its diagnostics
    ``work``), as one argument; allocated once, again only when the list grows."""

    x: np.ndarray
    previous: np.ndarray
    b: np.ndarray
    r: np.ndarray
    z: np.ndarray
    p: np.ndarray
    q: np.ndarray
    factor: np.ndarray
    start: np.ndarray
    order: np.ndarray
    tmp: np.ndarray
    normal: np.ndarray
    distance: np.ndarray
    zeta_n: np.ndarray
    zeta_t: np.ndarray
    stiff_n: np.ndarray
    stiff_t: np.ndarray
    stiff_e: np.ndarray
    slide: np.ndarray
    coef_n: np.ndarray
    coef_t: np.ndarray
    refresh_n: np.ndarray
    refresh_t: np.ndarray
    refresh_e: np.ndarray
    sub_params: np.ndarray
    explicit_flags: np.ndarray
    scratch_stress: np.ndarray
    work: np.ndarray


class SolverSettings(NamedTuple):
    """The numerical settings of :class:`OverdampedImplicit`, as one kernel argument."""

    tolerance: float
    max_iterations: int
    max_displacement: float
    refresh_change: float
    strong: float
    sliding_tangent: bool


@njit(cache=True)
def _advance_overdamped(particles, lists, run, scratch, settings, n_steps, overlap_abort):
    pos, vel, omega, radius, mass, inertia, orientation, disp, force, torque, image = particles
    pair_i, pair_j, xi, sliding, n_pairs = lists.pair_i, lists.pair_j, lists.xi, lists.sliding, lists.n_pairs
    skin = lists.skin
    params, flags, counters, stress, stats, seed, tumble_steps, max_range, body_stress = run
    (x, previous, b, r, z, p, q, factor, start, order, tmp, normal, distance, zeta_n, zeta_t, stiff_n,
     stiff_t, stiff_e, slide, coef_n, coef_t, refresh_n, refresh_t, refresh_e, sub_params, explicit_flags,
     scratch_stress, work) = scratch
    tolerance, max_iterations, max_displacement, refresh_change, strong, sliding_tangent = settings
    n = pos.shape[0]
    big_dt = params[0].dt
    shear_rate = params[0].shear_rate
    box_length = params[0].box_length
    eta_f = params[0].eta_f
    use_activity = flags[0].activity
    use_friction = flags[0].friction
    k_t = params[0].k_t
    a_min = radius[0]
    for i in range(n):
        a_min = min(a_min, radius[i])
    pending_overflow = False
    for s in range(n_steps):
        step = counters[C_STEP]
        since = (step - counters[C_STEP_AT_BUILD]) * big_dt
        # look ahead over the whole outer step so that a rebuild mid-step is rare
        if needs_rebuild(pos, vel, disp, shear_rate, since, big_dt, max_range, skin):
            if not rebuild_list(particles, lists, run):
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
        since_refresh = REFRESH_EVERY  # the first solve of an outer step sets the preconditioner up
        builds_at_refresh = counters[C_BUILDS]
        while elapsed < big_dt:
            n_pair = n_pairs[0]
            pair_geometry(pos, radius, pair_i, pair_j, n_pair, xi, sliding, params, flags, normal, distance,
                          zeta_n, zeta_t, stiff_n, stiff_t, stiff_e, slide, sliding_tangent)
            # step size from the displacement bound
            # (spins slide surfaces past each other but do not change gaps: they do not enter)
            v_max = 0.0
            for i in range(n):
                v2 = x[i, 0] * x[i, 0] + x[i, 1] * x[i, 1] + x[i, 2] * x[i, 2]
                if v2 > v_max:
                    v_max = v2
            speed = 2.0 * math.sqrt(v_max) + shear_rate * max_range
            dt_max = max_displacement * a_min / speed if speed > 0.0 else big_dt
            remaining = big_dt - elapsed
            pieces = math.ceil(remaining / dt_max * (1.0 - 1e-12))
            if pieces < 1:
                pieces = 1
            dt = remaining / pieces
            if pieces == 1:
                dt = remaining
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
            if sliding_tangent:
                return_stiffness(x, radius, pair_i, pair_j, n_pair, normal, distance, xi, stiff_t, stiff_e, dt,
                                 shear_rate)
            pair_coefficients(n_pair, zeta_n, zeta_t, stiff_n, stiff_t, stiff_e, dt, coef_n, coef_t, slide)
            work[W_SUBSTEPS] += 1
            for attempt in range(RESTICK_ROUNDS + 1):
                # right-hand side: explicit pair forces, activity, and the background flow
                for i in range(n):
                    for c in range(3):
                        b[i, c] = force[i, c]
                        b[i, 3 + c] = torque[i, c]
                # the body forces but the drag, which is in R (simulator.body_forces)
                mean_x, mean_y, mean_z = bf.driving_means(orientation, flags)
                for i in range(n):
                    bf.add_driving_forces(i, orientation, mean_x, mean_y, mean_z, params, flags, b)
                background_forces(radius, pair_i, pair_j, n_pair, normal, distance, coef_n, coef_t, slide, shear_rate, b)
                refresh = (since_refresh >= REFRESH_EVERY or counters[C_BUILDS] != builds_at_refresh
                           or coefficients_changed(n_pair, coef_n, coef_t, slide, refresh_n, refresh_t, refresh_e,
                                                   refresh_change))
                if refresh:
                    since_refresh = 0
                    builds_at_refresh = counters[C_BUILDS]
                    for k in range(n_pair):
                        refresh_n[k] = coef_n[k]
                        refresh_t[k] = coef_t[k]
                        refresh_e[k] = coef_t[k] - slide[k, 3]
                    work[W_REFRESHES] += 1
                since_refresh += 1
                prepare_preconditioner(refresh, strong, radius, pair_i, pair_j, n_pair, normal, coef_n, coef_t, slide,
                                       eta_f, factor, start, order, tmp)
                its = solve_resistance(x, b, radius, pair_i, pair_j, n_pair, normal, coef_n, coef_t, slide, eta_f,
                                       factor, start, order, r, z, p, q, tmp,
                                       tolerance, max_iterations)
                if its < 0:
                    work[W_UNCONVERGED] += 1
                    work[W_ITERATIONS] += max_iterations
                else:
                    work[W_ITERATIONS] += its
                if not use_friction or attempt == RESTICK_ROUNDS:
                    break
                # sliding contacts whose slip turned back against the friction stick again (see restick)
                if restick(x, radius, pair_i, pair_j, n_pair, normal, distance, xi, sliding, stiff_t, stiff_e, k_t,
                           shear_rate) == 0:
                    break
                work[W_RESTICKS] += 1
                pair_coefficients(n_pair, zeta_n, zeta_t, stiff_n, stiff_t, stiff_e, dt, coef_n, coef_t, slide)
            weight = dt / big_dt
            lubrication_stress(x, radius, pair_i, pair_j, n_pair, normal, distance, zeta_n, zeta_t, shear_rate, weight, stress)
            bf.one_body_stress(pos, x, True, radius, orientation, image, shear_rate * (t0 + elapsed), params, flags, weight,
                               body_stress)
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
            params[0].shift = shift
            for i in range(n):
                if not in_box(pos[i, 0], pos[i, 1], pos[i, 2], box_length):
                    wrap_counting_images(pos, vel, image, i, box_length, shift, shear_rate, shear_rate * (t0 + elapsed))
            # a list that might miss a pair during the next substep is rebuilt now
            since = (step - counters[C_STEP_AT_BUILD]) * big_dt + elapsed
            if elapsed < big_dt and needs_rebuild(pos, vel, disp, shear_rate, since, dt, max_range, skin):
                if not rebuild_list(particles, lists, run):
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
        if use_activity:
            bf.update_orientations(seed, step, tumble_steps, params, orientation)
        if pending_overflow:
            return OVERFLOW, s + 1
    return OK, n_steps


class OverdampedImplicit(Integrator):
    """Overdamped (St → 0) dynamics: velocities from R·(U − U∞) = F by preconditioned CG each substep.

    Runs (:func:`simulator.simulate`, the command line, sweeps) use the defaults; the options are
    the numerical knobs that ``benchmarks/bench_integrators.py`` and
    ``benchmarks/bench_overdamped_stiffness.py`` vary and the tests tighten.

    Parameters
    ----------
    tolerance : float
        CG relative residual |b − R W| / |b| at which a solve stops.
    max_displacement : float
        Largest relative displacement of a near pair per substep, in units of the smallest radius.
    max_iterations : int
        CG iterations per solve before giving up (the step continues with the last iterate and
        ``work[W_UNCONVERGED]`` counts it).
    refresh_change : float
        Set the DILU pivots up again when a pair coefficient has changed by more than this factor
        since the last set-up (and at least every :data:`REFRESH_EVERY` solves; module docstring).
    strong : float
        The DILU sweeps couple the pairs with max(ζ_n + δ k_n, ζ_t + δ k_t) at least ``strong``
        times 6π η_f a' (0: all pairs); the others enter only through the diagonal blocks.
    sliding_tangent : bool
        True: solve a sliding contact with the tangential stiffness across its sliding direction
        (the consistent tangent of the return to the cap; module docstring), 2.8-4.6 times cheaper
        at phi = 0.56, but its eta_r at sigma* = inf, N = 1000 came out 20-40 % higher over 2-8
        strain (:data:`SLIDING_TANGENT`). False (the default): no tangential stiffness for sliding
        contacts.

    Attributes
    ----------
    work : int64 array (N_WORK,)
        Substeps, CG iterations, unconverged solves, mid-step list overflows, re-solves after
        re-sticking and preconditioner set-ups since creation (diagnostics only; not part of the
        physical state). CG solves = substeps + re-solves.
    """

    name = "overdamped"

    def __init__(self, tolerance: float = TOLERANCE, max_displacement: float = MAX_DISPLACEMENT,
                 max_iterations: int = MAX_ITERATIONS, refresh_change: float = REFRESH_CHANGE, strong: float = STRONG,
                 sliding_tangent: bool = SLIDING_TANGENT):
        if not (tolerance > 0 and max_displacement > 0 and max_iterations >= 1):
            raise ValueError(
                f"OverdampedImplicit: tolerance = {tolerance}, max_displacement = {max_displacement}, "
                f"max_iterations = {max_iterations}: all must be > 0")
        if not refresh_change > 1:
            raise ValueError(f"OverdampedImplicit: refresh_change = {refresh_change}; must be > 1")
        self.refresh_change = float(refresh_change)
        if not strong >= 0:
            raise ValueError(f"OverdampedImplicit: strong = {strong}; must be >= 0")
        self.strong = float(strong)
        self.sliding_tangent = bool(sliding_tangent)
        self.tolerance = float(tolerance)
        self.max_displacement = float(max_displacement)
        self.max_iterations = int(max_iterations)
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
            s["sub_params"] = parameters.record(parameters.PARAMS_DTYPE)
            s["explicit_flags"] = parameters.record(parameters.FLAGS_DTYPE)
            s["scratch_stress"] = np.zeros((3, 6))
            s["capacity"] = -1
        if s["capacity"] != capacity:
            s["normal"] = np.zeros((capacity, 3))
            s["slide"] = np.zeros((capacity, 4))
            s["order"] = np.zeros(capacity, np.int64)
            for name in ("distance", "zeta_n", "zeta_t", "stiff_n", "stiff_t", "stiff_e", "coef_n", "coef_t", "refresh_n",
                         "refresh_t", "refresh_e"):
                s[name] = np.zeros(capacity)
            s["capacity"] = capacity
        self._scratch = s
        return s

    def _refuse_unsupported(self, system: System) -> None:
        # the explicit kernel runs with lubrication off here, so a rotational couple would be dropped silently
        if system.flags[0].rotation:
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
        scratch = SolverScratch(**{name: s[name] for name in SolverScratch._fields if name != "work"}, work=self.work)
        settings = SolverSettings(self.tolerance, self.max_iterations, self.max_displacement, self.refresh_change,
                                  self.strong, self.sliding_tangent)
        return _advance_overdamped(particles_of(system), list_arrays(nl), run_arrays(system), scratch, settings,
                                   n_steps, overlap_abort)
