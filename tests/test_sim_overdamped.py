"""The overdamped integrator: its resistance matrix against a dense brute force and the explicit
kernels, CG against a dense solve, analytic one- and two-body motion, and agreement with the
inertial integrator at small Stokes number."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from simulator import forces as fk
from simulator import measure
from simulator.box import minimum_image_array
from simulator.config import SimulationConfig
from simulator import body_forces as bf
from simulator.integrators.inertial import InertialVerlet
from simulator.neighbours import allocate, rebuild
from simulator.integrators.overdamped.cg import solve_resistance
from simulator.integrators.overdamped.preconditioners import (coefficients_changed, diagonal_blocks, precondition,
                                                              prepare_preconditioner)
from simulator.integrators.overdamped.resistance import apply_resistance, background_forces, pair_coefficients, pair_geometry
from simulator.integrators.overdamped.stepper import OverdampedImplicit
from simulator.packing import make_packing
from simulator.parameters import FLAGS_DTYPE, PARAMS_DTYPE, record
from simulator.state import make_system

BOX = 20.0


def _params(box=BOX, shift=0.0, shear=1.0, k_n=1e4, f_r=0.0, mu_p=1.0, dt=1e-3):
    return record(PARAMS_DTYPE, box_length=box, shift=shift, shear_rate=shear, eta_f=1.0, k_n=k_n,
                  k_t=2.0 / 7.0 * k_n, mu_p=mu_p, f_r=f_r, debye_length=0.02, f_a=0.0, reach=0.5, gap_clamp=0.001,
                  dt=dt)


def _flags(lubrication=1, friction=1, repulsion=1):
    return record(FLAGS_DTYPE, lubrication=lubrication, friction=friction, repulsion=repulsion)


def _random_scene(seed):
    """A dense random configuration (overlaps allowed) in a small box, with a random Lees–Edwards
    shift, and its pair list; some contacts are flagged as sliding."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(20, 40))
    radius = np.where(np.arange(n) < n // 2, 1.0, 1.4)
    box = 8.0
    pos = rng.uniform(0, box, (n, 3))
    shift = float(rng.uniform(0, box))
    nl = allocate(radius, box, 0.5, 0.3)
    nl = nl.grown(n * n)
    rebuild(pos, radius, box, shift, 0.5, 0.3, nl.n_cells, nl.cell_head, nl.cell_next, nl.pair_i, nl.pair_j, nl.xi,
            nl.sliding, nl.n_pairs, nl.old_i, nl.old_j, nl.old_xi, nl.old_sliding, False)
    m = int(nl.n_pairs[0])
    nl.sliding[:m] = rng.integers(0, 2, m)
    # histories in any direction (the kernels take their part in the tangent plane); a few zero
    nl.xi[:m] = rng.normal(size=(m, 3)) * 1e-3 * (rng.random((m, 1)) < 0.9)
    params = _params(box=box, shift=shift, shear=float(rng.uniform(0.5, 2.0)), k_n=float(rng.uniform(1e2, 1e4)),
                     f_r=float(rng.uniform(0, 50)))
    return pos, radius, nl, m, params, rng


def _coefficients(pos, radius, nl, m, params, flags, dt):
    cap = nl.capacity
    normal = np.zeros((cap, 3))
    slide = np.zeros((cap, 4))
    arrays = [np.zeros(cap) for _ in range(8)]
    distance, zeta_n, zeta_t, stiff_n, stiff_t, stiff_e, coef_n, coef_t = arrays
    # sliding_tangent: sliding contacts with their direction e, the general form of R (without it e is absent)
    pair_geometry(pos, radius, nl.pair_i, nl.pair_j, m, nl.xi, nl.sliding, params, flags, normal, distance,
                  zeta_n, zeta_t, stiff_n, stiff_t, stiff_e, slide, True)
    pair_coefficients(m, zeta_n, zeta_t, stiff_n, stiff_t, stiff_e, dt, coef_n, coef_t, slide)
    return normal, distance, zeta_n, zeta_t, coef_n, coef_t, slide


def _cross_matrix(n):
    """[n]× with [n]× w = n × w."""
    return np.array([[0.0, -n[2], n[1]], [n[2], 0.0, -n[0]], [-n[1], n[0], 0.0]])


def _dense_resistance(pos, radius, pairs, sliding, params, flags, dt, xi=None):
    """R assembled from docs/model.md section 2 directly, in NumPy: drag + Σ Bᵀ C B, unknowns (u_0, ω_0, u_1, ...).

    A sliding contact (``sliding`` and a history ``xi`` with a part e in the tangent plane) has the
    tangential spring across e only: C −= dt k_t ee."""
    n = len(radius)
    L, shift, eta = params[0].box_length, params[0].shift, params[0].eta_f
    R = np.zeros((6 * n, 6 * n))
    for i in range(n):
        R[6 * i:6 * i + 3, 6 * i:6 * i + 3] = 6 * math.pi * eta * radius[i] * np.eye(3)
        R[6 * i + 3:6 * i + 6, 6 * i + 3:6 * i + 6] = 8 * math.pi * eta * radius[i] ** 3 * np.eye(3)
    for p, (i, j) in enumerate(pairs):
        dr, _ = minimum_image_array((pos[j] - pos[i])[None, :], L, shift)
        r = np.linalg.norm(dr[0])
        nv = dr[0] / r
        a_i, a_j = radius[i], radius[j]
        a_min = min(a_i, a_j)
        h = r - a_i - a_j
        if h >= 0.5 * a_min:
            continue
        h_eff = max(h, 0.001 * a_min)
        cn = ct = 0.0
        e = np.zeros(3)
        if flags[0].lubrication:
            a_hat = a_i * a_j / (a_i + a_j)
            y = 4 / 15 * a_i * a_j * (2 * a_i**2 + a_i * a_j + 2 * a_j**2) / (a_i + a_j) ** 3
            cn += 6 * math.pi * eta * a_hat**2 / h_eff
            ct += 6 * math.pi * eta * y * math.log((a_i + a_j) / 2 / h_eff)
        if h < 0:
            cn += dt * params[0].k_n
            tangent = np.zeros(3) if xi is None else xi[p] - xi[p].dot(nv) * nv
            if flags[0].friction and (sliding[p] == 0 or np.linalg.norm(tangent) > 0):
                ct += dt * params[0].k_t
            if flags[0].friction and sliding[p] != 0 and np.linalg.norm(tangent) > 0:
                e = math.sqrt(dt * params[0].k_t) * tangent / np.linalg.norm(tangent)
        elif flags[0].repulsion:
            cn += dt * params[0].f_r / params[0].debye_length * math.exp(-h / params[0].debye_length)
        C = ct * np.eye(3) + (cn - ct) * np.outer(nv, nv) - np.outer(e, e)
        B = np.zeros((3, 6 * n))
        N = _cross_matrix(nv)
        B[:, 6 * i:6 * i + 3] = -np.eye(3)
        B[:, 6 * j:6 * j + 3] = np.eye(3)
        B[:, 6 * i + 3:6 * i + 6] = a_i * N   # −a ω × n = a n × ω
        B[:, 6 * j + 3:6 * j + 6] = a_j * N
        R += B.T @ C @ B
    return R


@pytest.mark.parametrize("seed", range(12))
def test_matrix_free_resistance_equals_dense_assembly_and_is_spd(seed):
    pos, radius, nl, m, params, rng = _random_scene(seed)
    flags = _flags(lubrication=1, friction=int(seed % 3 != 0), repulsion=int(seed % 2))
    dt = float(rng.uniform(0, 1e-3))
    normal, distance, zeta_n, zeta_t, coef_n, coef_t, slide = _coefficients(pos, radius, nl, m, params, flags, dt)
    n = len(radius)
    dense = _dense_resistance(pos, radius, list(zip(nl.pair_i[:m], nl.pair_j[:m])), nl.sliding, params, flags, dt, nl.xi)
    assert (coef_n[:m] > 0).sum() > n // 2  # a dense scene: many interacting pairs, some in contact
    assert ((distance[:m] < radius[nl.pair_i[:m]] + radius[nl.pair_j[:m]])).any()
    # columns of the matrix-free operator
    matrix = np.zeros((6 * n, 6 * n))
    x = np.zeros((n, 6))
    out = np.zeros((n, 6))
    for col in range(6 * n):
        x[:] = 0.0
        x.flat[col] = 1.0
        apply_resistance(x, radius, nl.pair_i, nl.pair_j, m, normal, coef_n, coef_t, slide, 1.0, out)
        matrix[:, col] = out.ravel()
    scale = np.abs(dense).max()
    np.testing.assert_allclose(matrix, dense, rtol=0, atol=1e-11 * scale)
    np.testing.assert_allclose(matrix, matrix.T, rtol=0, atol=1e-11 * scale)
    assert np.linalg.eigvalsh(matrix).min() > 0
    if flags[0].friction:  # sliding contacts with a direction e, whose spring is missing along e
        assert (slide[:m, 3] > 0).any()
    # the diagonal blocks that the DILU pivots start from
    blocks = np.zeros((n, 6, 6))
    diagonal_blocks(radius, nl.pair_i, nl.pair_j, m, normal, coef_n, coef_t, slide, 1.0, blocks)
    for i in range(n):
        np.testing.assert_allclose(blocks[i], dense[6 * i:6 * i + 6, 6 * i:6 * i + 6], rtol=0, atol=1e-11 * scale)


def _dense_preconditioner(dense, kind, coupled=None):
    """M of ``kind`` from the dense R in NumPy, the references of the kernels' preconditioner: D
    (jacobi, block Jacobi) or (D̃ + L) D̃⁻¹ (D̃ + L)ᵀ with the DILU pivots
    D̃_k = D_k − Σ_(i<k) A_ki D̃_i⁻¹ A_ik (dilu), L and the sum over the particle pairs in ``coupled``
    (a boolean N × N matrix; default: every nonzero block)."""
    n = dense.shape[0] // 6
    blocks = dense.reshape(n, 6, n, 6).transpose(0, 2, 1, 3)
    if coupled is None:
        coupled = np.abs(blocks).max(axis=(2, 3)) > 0
    pivots = [blocks[i, i].copy() for i in range(n)]
    if kind == "dilu":
        for k in range(n):
            for i in range(k):
                if coupled[k, i]:
                    pivots[k] -= blocks[k, i] @ np.linalg.solve(pivots[i], blocks[i, k])
    diagonal = np.zeros_like(dense)
    lower = np.zeros_like(dense)
    for i in range(n):
        diagonal[6 * i:6 * i + 6, 6 * i:6 * i + 6] = pivots[i]
        for j in range(i):
            if coupled[i, j]:
                lower[6 * i:6 * i + 6, 6 * j:6 * j + 6] = blocks[i, j]
    if kind == "jacobi":
        return diagonal
    return (diagonal + lower) @ np.linalg.solve(diagonal, (diagonal + lower).T)


def _preconditioner_arrays(n, capacity, radius, nl, m, normal, coef_n, coef_t, slide, strong=0.0):
    factor, start, order, tmp = np.zeros((n, 6, 6)), np.zeros(n + 1, np.int64), np.zeros(capacity, np.int64), np.zeros((16, 6))
    prepare_preconditioner(True, strong, radius, nl.pair_i, nl.pair_j, m, normal, coef_n, coef_t, slide,
                           1.0, factor, start, order, tmp)
    return factor, start, order, tmp


@pytest.mark.parametrize("strong", [0.0, 25.0])
@pytest.mark.parametrize("seed", range(5))
def test_the_dilu_preconditioner_applies_the_inverse_of_its_dense_assembly_which_is_spd(seed, strong):
    pos, radius, nl, m, params, rng = _random_scene(300 + seed)
    flags = _flags(friction=int(seed % 3 != 0), repulsion=int(seed % 2))
    normal, distance, zeta_n, zeta_t, coef_n, coef_t, slide = _coefficients(pos, radius, nl, m, params, flags, 1e-3)
    n = len(radius)
    dense = _dense_resistance(pos, radius, list(zip(nl.pair_i[:m], nl.pair_j[:m])), nl.sliding, params, flags, 1e-3, nl.xi)
    # the sweeps couple the pairs with max(coef_n, coef_t) >= strong · 6π η_f a'
    pi, pj = nl.pair_i[:m], nl.pair_j[:m]
    resistance = np.maximum(coef_n[:m], coef_t[:m])
    keep = (resistance > 0) & (resistance >= strong * 6 * math.pi * np.minimum(radius[pi], radius[pj]))
    assert 0 < keep.sum() < (resistance > 0).sum() or strong == 0
    coupled = np.zeros((n, n), bool)
    coupled[pi[keep], pj[keep]] = coupled[pj[keep], pi[keep]] = True
    # shuffled pair order: the incidence, not the list order, must decide the sweeps
    shuffle = rng.permutation(m)
    nl.pair_i[:m], nl.pair_j[:m] = pi[shuffle], pj[shuffle]
    normal[:m], coef_n[:m], coef_t[:m] = normal[:m][shuffle], coef_n[:m][shuffle], coef_t[:m][shuffle]
    slide[:m] = slide[:m][shuffle]
    factor, start, order, tmp = _preconditioner_arrays(n, nl.capacity, radius, nl, m, normal, coef_n, coef_t, slide,
                                                       strong)
    inverse = np.zeros((6 * n, 6 * n))
    e, z = np.zeros((n, 6)), np.zeros((n, 6))
    for col in range(6 * n):
        e[:] = 0.0
        e.flat[col] = 1.0
        precondition(factor, radius, nl.pair_j, start, order, normal, coef_n, coef_t, slide, e, z, tmp)
        inverse[:, col] = z.ravel()
    M = _dense_preconditioner(dense, "dilu", coupled)
    np.testing.assert_allclose(M @ inverse, np.eye(6 * n), rtol=0, atol=1e-9)
    np.testing.assert_allclose(inverse, inverse.T, rtol=0, atol=1e-10 * np.abs(inverse).max())
    assert np.linalg.eigvalsh(M).min() > 0
    # a preconditioner that sees the pairs, not the diagonal alone
    assert np.abs(M - _dense_preconditioner(dense, "jacobi")).max() > 1e-3 * np.abs(dense).max()


@pytest.mark.parametrize("seed", range(8))
def test_cg_converges_to_the_dense_solution(seed):
    pos, radius, nl, m, params, rng = _random_scene(100 + seed)
    flags = _flags()
    dt = 1e-3
    normal, distance, zeta_n, zeta_t, coef_n, coef_t, slide = _coefficients(pos, radius, nl, m, params, flags, dt)
    n = len(radius)
    dense = _dense_resistance(pos, radius, list(zip(nl.pair_i[:m], nl.pair_j[:m])), nl.sliding, params, flags, dt, nl.xi)
    b = rng.normal(size=(n, 6))
    exact = np.linalg.solve(dense, b.ravel()).reshape(n, 6)
    strong = 25.0 if seed % 2 else 0.0
    factor, start, order, tmp = _preconditioner_arrays(n, nl.capacity, radius, nl, m, normal, coef_n, coef_t, slide, strong)
    x = rng.normal(size=(n, 6))  # a poor start
    scratch = [np.zeros((n, 6)) for _ in range(4)]

    def solve(tolerance):
        return solve_resistance(x, b, radius, nl.pair_i, nl.pair_j, m, normal, coef_n, coef_t, slide, 1.0,
                                factor, start, order, *scratch, tmp, tolerance, 5000)

    its = solve(1e-10)  # near the round-off floor of the true residual (~2e-12 here)
    assert its > 0
    np.testing.assert_allclose(x, exact, rtol=0, atol=1e-7 * np.abs(exact).max())
    # a warm start at the answer needs (almost) no iterations
    assert solve(1e-6) <= 1
    # from a poor start to the default tolerance: the true residual meets it
    x[:] = rng.normal(size=(n, 6))
    its = solve(1e-4)
    assert its > 0
    assert np.linalg.norm(b.ravel() - dense @ x.ravel()) <= 1e-4 * np.linalg.norm(b)


@pytest.mark.parametrize("seed", range(6))
def test_same_forces_as_the_explicit_kernels_and_pair_forces_sum_to_zero(seed):
    """At any velocities U = U∞ + W, drag + lubrication of ``forces`` equal −R W + G(Δv∞)."""
    pos, radius, nl, m, params, rng = _random_scene(200 + seed)
    flags = _flags(lubrication=1, friction=0, repulsion=0)
    normal, distance, zeta_n, zeta_t, coef_n, coef_t, slide = _coefficients(pos, radius, nl, m, params, flags, 0.0)
    n = len(radius)
    shear = params[0].shear_rate
    w = rng.normal(size=(n, 6))
    vel = w[:, :3].copy()
    vel[:, 0] += shear * pos[:, 1]
    omega = w[:, 3:].copy()
    omega[:, 2] -= 0.5 * shear
    force = np.zeros((n, 3))
    torque = np.zeros((n, 3))
    fk.pair_forces(pos, vel, omega, radius, nl.pair_i, nl.pair_j, m, nl.xi, nl.sliding, params, flags, force, torque,
                   np.zeros((3, 6)), np.zeros(fk.N_STATS))
    bf.drag_forces(pos, vel, omega, radius, params, force, torque)
    # pair_forces always adds the normal contact spring of overlapping pairs: take it out again
    contact_force = np.zeros((n, 3))
    contact_torque = np.zeros((n, 3))
    fk.pair_forces(pos, vel, omega, radius, nl.pair_i, nl.pair_j, m, nl.xi, nl.sliding, params,
                   _flags(lubrication=0, friction=0, repulsion=0), contact_force, contact_torque,
                   np.zeros((3, 6)), np.zeros(fk.N_STATS))
    assert np.abs(contact_force).max() > 0
    force -= contact_force
    torque -= contact_torque
    rw = np.zeros((n, 6))
    apply_resistance(w, radius, nl.pair_i, nl.pair_j, m, normal, coef_n, coef_t, slide, 1.0, rw)
    mine = -rw
    background_forces(radius, nl.pair_i, nl.pair_j, m, normal, distance, coef_n, coef_t, slide, shear, mine)
    scale = np.abs(mine).max()
    np.testing.assert_allclose(mine[:, :3], force, rtol=0, atol=1e-10 * scale)
    np.testing.assert_allclose(mine[:, 3:], torque, rtol=0, atol=1e-10 * scale)
    # momentum: the pair part of R W (R W minus drag) sums to zero, as does the background force
    drag = np.concatenate([6 * math.pi * radius[:, None] * w[:, :3], 8 * math.pi * radius[:, None] ** 3 * w[:, 3:]], axis=1)
    pair_part = rw - drag
    np.testing.assert_allclose(pair_part[:, :3].sum(axis=0), 0.0, atol=1e-10 * scale)
    bg = np.zeros((n, 6))
    background_forces(radius, nl.pair_i, nl.pair_j, m, normal, distance, coef_n, coef_t, slide, shear, bg)
    np.testing.assert_allclose(bg[:, :3].sum(axis=0), 0.0, atol=1e-10 * scale)


def _overdamped_config(**kw):
    base = dict(phi=0.01, N=2, f_r=0.0, mu_p=0.0, stokes_number=0.0, integrator="overdamped", dt=0.01, strain=0.1)
    base.update(kw)
    return SimulationConfig(**base)


def test_lone_spheres_move_with_the_flow_and_spin_with_the_vorticity():
    config = _overdamped_config(shear_rate=1.7)
    system = make_system(config, np.array([[5.0, 3.0, 5.0], [15.0, 16.0, 15.0]]), np.array([1.0, 1.4]), BOX)
    integrator = OverdampedImplicit()
    integrator.prepare(system)
    start = system.pos.copy()
    status, done = integrator.advance(system, 10, 0.1)
    assert (status, done) == (0, 10)
    np.testing.assert_allclose(system.vel[:, 0], 1.7 * start[:, 1], rtol=0, atol=1e-12)
    np.testing.assert_allclose(system.vel[:, 1:], 0.0, atol=1e-12)
    np.testing.assert_allclose(system.omega, [[0, 0, -0.85]] * 2, atol=1e-12)
    np.testing.assert_allclose(system.pos[:, 0], start[:, 0] + 1.7 * start[:, 1] * 10 * system.dt, rtol=1e-12)


@pytest.mark.parametrize("a_i,a_j", [(1.0, 1.0), (1.0, 1.4)])
def test_two_spheres_pushed_together_approach_at_the_lubrication_rate(a_i, a_j):
    """dh/dt = −F/(6π η_f â²/h + ζ_i ζ_j/(ζ_i + ζ_j)) with ζ = 6π η_f a (solve the 2-body system by hand),
    so ζ_red (h − h0) + 6π â² ln(h/h0) = −F t. The push F is the active force f_a (e_i − mean e)
    with the two directions set to ±z and a persistence far longer than the run."""
    h0, push = 0.4, 5.0
    z_j = 10.0 + a_i + a_j + h0
    config = _overdamped_config(dt=0.02, f_a=push, tau_p=1e6)
    system = make_system(config, np.array([[10.0, 10.0, 10.0], [10.0, 10.0, z_j]]), np.array([a_i, a_j]), BOX)
    integrator = OverdampedImplicit(tolerance=1e-12, max_displacement=1e-3)
    integrator.prepare(system)  # draws the run-and-tumble directions of step 0; replaced by ±z
    system.orientation[:] = [[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]]
    a_hat = a_i * a_j / (a_i + a_j)
    z_i, z_k = 6 * math.pi * a_i, 6 * math.pi * a_j
    reduced = z_i * z_k / (z_i + z_k)

    def analytic(t):
        return brentq(lambda h: reduced * (h - h0) + 6 * math.pi * a_hat**2 * math.log(h / h0) + push * t, 1e-6, h0)

    for _ in range(10):
        integrator.advance(system, 25, 0.1)
        t = system.step * system.dt
        gap = system.pos[1, 2] - system.pos[0, 2] - a_i - a_j
        assert gap == pytest.approx(analytic(t), rel=2e-3)
    assert gap < 0.1  # the squeeze got into the strongly lubricated regime
    # the pair stays on the z axis: it moves with the flow and does not rotate relative to it
    np.testing.assert_allclose(system.pos[:, 0] - system.pos[0, 0], 0.0, atol=1e-9)
    np.testing.assert_allclose(system.omega, [[0, 0, -0.5]] * 2, atol=1e-9)


def test_runs_are_deterministic_and_split_independent():
    config = _overdamped_config(phi=0.5, N=40, f_r=2.0, mu_p=1.0, f_a=3.0, dt=1e-3, seed=3)
    packing = make_packing(config.N, config.phi, config.radius_ratio, config.seed, config.a)

    def run(chunks):
        system = make_system(config, packing.position, packing.radius, packing.box_length)
        integrator = OverdampedImplicit()
        integrator.prepare(system)
        for c in chunks:
            assert integrator.advance(system, c, 0.1)[0] == 0
        return system

    one = run([20])
    two = run([7, 13])
    np.testing.assert_array_equal(one.pos, two.pos)
    np.testing.assert_array_equal(one.nlist.xi, two.nlist.xi)
    np.testing.assert_array_equal(one.stress, two.stress)
    assert np.abs(one.vel[:, 1]).max() > 0  # the particles did interact


def _block_mean(values, blocks=5):
    chunks = np.array_split(np.asarray(values), blocks)
    means = np.array([c.mean() for c in chunks])
    return means.mean(), means.std(ddof=1) / math.sqrt(blocks)


def _eta_series(integrator, config, strain):
    packing = make_packing(config.N, config.phi, config.radius_ratio, config.seed, config.a)
    system = make_system(config, packing.position, packing.radius, packing.box_length)
    integrator.prepare(system)
    steps = config.steps_per_sample
    eta, n_fc = [], []
    for _ in range(int(round(strain / config.sample_every))):
        measure.reset_accumulators(system)
        assert integrator.advance(system, steps, config.max_overlap_abort)[0] == 0
        row = measure.sample(system, config)
        eta.append(row["eta_r"])
        n_fc.append(row["n_fc"])
    return np.array(eta), np.array(n_fc)


def test_overdamped_and_inertial_agree_on_eta_r_at_small_stokes_number():
    common = dict(phi=0.5, N=40, f_r=2.0, mu_p=1.0, seed=5, sample_every=0.02)
    strain, skip = 0.6, 0.2
    inertial = SimulationConfig(**common, stokes_number=0.02)
    overdamped = SimulationConfig(**common, stokes_number=0.0, integrator="overdamped", dt=2e-3)
    eta_i, _ = _eta_series(InertialVerlet(), inertial, strain)
    eta_o, _ = _eta_series(OverdampedImplicit(), overdamped, strain)
    keep = int(round(skip / common["sample_every"]))
    mean_i, err_i = _block_mean(eta_i[keep:])
    mean_o, err_o = _block_mean(eta_o[keep:])
    assert mean_o > 5  # a dense, strongly lubricated suspension
    assert abs(mean_i - mean_o) < 3 * math.hypot(err_i, err_o) + 0.05 * mean_i


def test_simulate_with_the_overdamped_integrator_gives_a_valid_resumable_run(tmp_path):
    from data_schema import RUN
    from simulator import simulate

    config = SimulationConfig(phi=0.5, N=40, f_r=2.0, f_a=5.0, strain=0.04, sample_every=0.01, seed=4,
                              integrator="overdamped", stokes_number=0.0, checkpoint_every=0.02)
    whole = simulate(config, progress=False)
    RUN.validate(whole)
    assert whole.attrs["integrator"] == "overdamped"
    parts = whole["sigma_xy_contact"] + whole["sigma_xy_lubrication"] + whole["sigma_xy_repulsion"] + whole["sigma_xy_solvent"]
    np.testing.assert_allclose(whole["sigma_xy"], parts, rtol=1e-12)
    assert (whole["sigma_xy_lubrication"] > 0).all() and (whole["pressure"] > 0).all()
    path = tmp_path / "run.npz"
    simulate(config.replace(strain=0.02), checkpoint_path=path, progress=False)
    resumed = simulate(config, checkpoint_path=path, progress=False)
    np.testing.assert_array_equal(whole["sigma_xy"].values, resumed["sigma_xy"].values)
    np.testing.assert_array_equal(whole["position"].values, resumed["position"].values)


def test_a_sliding_contact_sticks_again_when_its_slip_reverses():
    from simulator.integrators.overdamped.stepper import restick

    radius = np.array([1.0, 1.0])
    pair_i, pair_j = np.array([0]), np.array([1])
    normal = np.array([[0.0, 0.0, 1.0]])
    distance = np.array([1.99])           # in contact, along the vorticity axis (no affine slip)
    xi = np.array([[1e-4, 0.0, 0.0]])     # friction on 0 along +x: 1 has been sliding along +x relative to 0
    sliding = np.array([1], np.int8)
    for stiff_t_sliding in (7.0, 0.0):   # sliding contacts solved across e only, or fully explicit (the old scheme)
        for slip, expected in ((+1.0, 0), (-1.0, 1)):
            x = np.zeros((2, 6))
            x[1, 0] = slip
            stiff_t, stiff_e = np.array([stiff_t_sliding]), np.array([stiff_t_sliding])
            assert restick(x, radius, pair_i, pair_j, 1, normal, distance, xi, sliding, stiff_t, stiff_e, 7.0, 1.0) == expected
            # re-stuck: the full spring in the tangent plane
            assert (stiff_t[0], stiff_e[0]) == ((7.0, 0.0) if expected else (stiff_t_sliding, stiff_t_sliding))
    # a sideways slip (across e) is not a reversal
    x = np.zeros((2, 6))
    x[1, 1] = -1.0
    stiff_t, stiff_e = np.array([7.0]), np.array([7.0])
    assert restick(x, radius, pair_i, pair_j, 1, normal, distance, xi, sliding, stiff_t, stiff_e, 7.0, 1.0) == 0
    # a sticking contact or a pair out of contact is left alone
    x[1, 0] = -1.0
    assert restick(x, radius, pair_i, pair_j, 1, normal, np.array([2.01]), xi, sliding, stiff_t, stiff_e, 7.0, 1.0) == 0
    assert restick(x, radius, pair_i, pair_j, 1, normal, distance, xi, np.array([0], np.int8), stiff_t, stiff_e, 7.0,
                   1.0) == 0


def test_a_sliding_contact_turns_its_force_with_the_consistent_tangent_of_the_return_to_the_cap():
    """Across its sliding direction a sliding contact is stiff with μ_p F_n / |t| = k_t |ξ| / |t|, t the
    trial ξ + δ Δv_t: the full k_t for a slip small against the elastic range, less for a larger one."""
    from simulator.integrators.overdamped.resistance import return_stiffness

    radius = np.array([1.0, 1.0])
    pair_i, pair_j = np.array([0]), np.array([1])
    normal = np.array([[0.0, 0.0, 1.0]])
    distance = np.array([1.99])
    xi = np.array([[1e-4, 0.0, 0.0]])
    dt = 1e-4
    for slip, ratio in (((1.0, 0.0), 0.5),                    # forward: |t| = 2 |ξ|
                        ((0.0, 1.0), 1 / math.sqrt(2.0)),       # across: |t| = √2 |ξ|
                        ((-0.5, 0.0), 1.0),                     # back: inside the cap, the full k_t
                        ((1e-3, 0.0), 1 / 1.001)):              # a slip small against |ξ|
        x = np.zeros((2, 6))
        x[1, 0], x[1, 1] = slip
        stiff_t, stiff_e = np.array([7.0]), np.array([7.0])
        return_stiffness(x, radius, pair_i, pair_j, 1, normal, distance, xi, stiff_t, stiff_e, dt, 1.0)
        np.testing.assert_allclose([stiff_t[0], stiff_e[0]], 7.0 * ratio, rtol=1e-12)
    # a sticking contact (stiff_e = 0) keeps its k_t whatever its slip
    stiff_t, stiff_e = np.array([7.0]), np.array([0.0])
    return_stiffness(x, radius, pair_i, pair_j, 1, normal, distance, xi, stiff_t, stiff_e, dt, 1.0)
    assert (stiff_t[0], stiff_e[0]) == (7.0, 0.0)


def test_the_default_solve_gives_the_tightly_converged_trajectory_within_the_solver_tolerance():
    """Over a short window (before the trajectories of a dense suspension diverge), the default solve
    stays as close to a tightly converged run as the CG tolerance allows. (Its iterations against
    the block-Jacobi solver it replaced: docs/benchmarks/integrators.md.)"""
    from simulator.integrators.overdamped.stepper import W_RESTICKS, W_UNCONVERGED

    config = SimulationConfig(phi=0.56, N=40, f_r=2.0, mu_p=1.0, seed=5, sample_every=0.01, stokes_number=0.0,
                              integrator="overdamped")
    strain = 0.1
    runs = {}
    for label, integrator in (("tight", OverdampedImplicit(tolerance=1e-8)), ("default", OverdampedImplicit())):
        eta, n_fc = _eta_series(integrator, config, strain)
        runs[label] = eta, integrator.work.copy()
    tight = runs["tight"][0]
    assert runs["tight"][1][W_RESTICKS] > 0 and tight.mean() > 20  # frictional contacts that stick and slip
    assert runs["default"][1][W_UNCONVERGED] == 0
    # a relative residual of 1e-4 per solve moves the samples by well under 1 % and the window
    # mean by well under 0.2 % (these bounds held for every solver measured on this window)
    error = np.abs(runs["default"][0] - tight) / tight
    assert error.max() < 1e-2
    assert abs(runs["default"][0].mean() - tight.mean()) < 2e-3 * tight.mean()


def test_the_preconditioner_is_set_up_again_when_a_coefficient_changes_by_the_factor():
    coef_n, coef_t = np.array([10.0, 0.0, 5.0]), np.array([1.0, 2.0, 0.0])
    slide = np.zeros((3, 4))
    slide[1, 3] = 1.5   # pair 1 slides: its tangential coefficient along e is 2.0 - 1.5
    along = coef_t - slide[:, 3]

    def changed(n_pairs, now_n, now_t, now_slide):
        return coefficients_changed(n_pairs, now_n, now_t, now_slide, coef_n, coef_t, along, 2.0)

    assert not changed(3, coef_n, coef_t, slide)
    for which, p, value, expected in (("n", 0, 19.9, False), ("n", 0, 20.1, True), ("n", 0, 4.9, True),
                                      ("t", 1, 2.02, False), ("t", 1, 4.1, True), ("t", 2, 1e-9, True),
                                      ("n", 1, 1e-9, True), ("e", 1, 1.3, False), ("e", 1, 0.0, True),
                                      ("e", 0, 0.6, True)):
        now_n, now_t, now_slide = coef_n.copy(), coef_t.copy(), slide.copy()
        if which == "e":
            now_slide[p, 3] = value     # a contact that starts or stops sliding changes only this
        else:
            (now_n if which == "n" else now_t)[p] = value
        assert changed(3, now_n, now_t, now_slide) == expected, (which, p, value)
    # only the first n_pairs count
    now_t = coef_t.copy()
    now_t[2] = 1.0
    assert not changed(2, coef_n, now_t, slide)

def test_sliding_contacts_solved_across_their_direction_neither_chatter_nor_move_the_trajectory():
    """With ``sliding_tangent`` a sliding contact is linearised across its sliding direction (the
    consistent tangent of the return to the Coulomb cap). Solved fully explicit in the tangent plane
    (the default), a sideways slip comes out several times too large, is taken for a reversal, and
    many substeps solve twice with many more CG iterations; both schemes follow the small-step
    trajectory over a short window. (Over long runs at sigma* = inf the linearised scheme's eta_r is
    20-40 % higher: docs/benchmarks/time_to_accuracy.md.)"""
    from simulator.integrators.overdamped.stepper import W_ITERATIONS, W_RESTICKS, W_SUBSTEPS

    config = SimulationConfig(phi=0.56, N=60, f_r=2.0, mu_p=1.0, seed=3, sample_every=0.002, stokes_number=0.0,
                              integrator="overdamped")
    strain = 0.02
    runs = {}
    for label, integrator in (("reference", OverdampedImplicit(max_displacement=5e-5, tolerance=1e-8)),
                              ("linearised", OverdampedImplicit(sliding_tangent=True)),
                              ("explicit sliding", OverdampedImplicit())):
        eta, _ = _eta_series(integrator, config, strain)
        w = integrator.work
        runs[label] = eta, w[W_RESTICKS] / w[W_SUBSTEPS], w[W_ITERATIONS] / w[W_SUBSTEPS]
    reference = runs["reference"][0]
    assert reference.mean() > 20     # frictional contacts that stick and slide
    for label in ("linearised", "explicit sliding"):
        eta = runs[label][0]
        assert np.all(np.abs(eta - reference) < 0.03 * reference), label
        assert abs(eta.mean() - reference.mean()) < 0.01 * reference.mean(), label
    _, resolves, iterations = runs["linearised"]
    _, resolves_old, iterations_old = runs["explicit sliding"]
    assert resolves_old > 0.3                    # the chatter of the old scheme on this scene
    assert resolves < 0.5 * resolves_old
    assert iterations < 0.5 * iterations_old
