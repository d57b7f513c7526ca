"""The inertial integrator, :class:`InertialVerlet`: the paper's scheme (as LAMMPS ``fix nve/sphere``).

Velocity Verlet for Newton's equations with m_i = (4/3)πρ a_i³ and I_i = (2/5) m_i a_i² at Stokes
number St = ρ shear_rate a²/η_f. Velocity-dependent forces (drag, lubrication, the Cundall–Strack
increment) use the half-step velocities. Everything is explicit, so the time step must resolve the
lubrication relaxation at the clamped gap, m/(6π η_f â²/h_clamp) (see
:attr:`SimulationConfig.time_step`). The forces are the pair forces of :mod:`simulator.forces` and
the body forces of :mod:`simulator.body_forces`.

Its stepping kernel (``_verlet_steps``) runs whole chunks of steps in compiled code. Every
per-particle loop (kicks, drift, wrap; the body forces) is a ``prange`` whose iterations write
only their own particle; the pair forces are summed either serially (``scatter``) or race-free
with threads (``gather``: per-pair terms in fixed chunks of the list, then each particle gathers
its own in list order, from an incidence list rebuilt with the neighbour list;
:mod:`simulator.integrators.pair_sums`). The kernel is compiled twice
(:func:`simulator.threads.serial_and_threaded`): one thread runs the serial compilation with
``scatter``, more threads the threaded one with ``gather``. Both sum the same terms in the same
order, so a run is the same bit for bit with any number of threads (``threads`` is a run-time
option, not part of the configuration), and has the forces of the plain pair loop
(:func:`simulator.forces.pair_forces`, used by :meth:`InertialVerlet.prepare`), except for the stress
sums, which differ at round-off.
Costs: docs/benchmarks/parallel.md.

Instability: an explicit step above the stability limit of the lubrication damping (about twice
the default dt at phi = 0.58, three times at phi = 0.5) does not blow up at once; its
period-two oscillation saturates and biases the stresses. The kernel watches for it (each
particle's net force reversing on :data:`REVERSAL_STEPS` consecutive steps) and stops with
status ``UNSTABLE``, which the driver reports as a :class:`~simulator.run.SimulationError`.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit, prange

from simulator import body_forces as bf
from simulator import forces as fk
from simulator.integrators.base import (OK, OVERFLOW, OVERLAP, UNSTABLE, Integrator, list_arrays, particles_of,
                                        rebuild_list, run_arrays, start_list)
from simulator.integrators.pair_sums import (PAIR_CHUNK, PairSumBuffers, allocate_buffers, build_incidence,
                                             gathered_pair_terms, merge_chunks, pair_chunk, scatter_forces)
from simulator.neighbours import needs_rebuild
from simulator.state import (C_STEP, C_STEP_AT_BUILD, C_STRESS_STEPS, System, in_box, le_shift_at, osp_at, osp_strain,
                             wrap_counting_images)
from simulator.threads import check_threads, numba_threads, serial_and_threaded

REVERSAL_STEPS = 16
"""The explicit scheme is unstable when a particle's net force reverses its direction on this many
consecutive steps: forward stepping of the lubrication damping oscillates with period two steps once
dt exceeds 2 / (its fastest relaxation rate), and grows. Stable runs at the default dt show at most
one or two reversals in a row; unstable ones (2x the default dt at phi = 0.58, 3x at phi = 0.45-0.5)
show hundreds within 10-60 steps (docs/benchmarks/integrators.md, the instability section)."""

REVERSAL_COSINE = -0.5
"""A reversal: cos(F_i(step), F_i(step - 1)) below this."""

REVERSAL_FLOOR_OVERLAP = 1e-5
"""Forces below k_n times this overlap (in a) are not counted as reversals: round-off of a force
that is nearly zero may flip its sign on any step."""

# How the inertial kernel sums the pair forces (simulator.integrators.pair_sums).
PAIR_SCATTER = 0
PAIR_GATHER = 1
PAIR_SUMS = {"scatter": PAIR_SCATTER, "gather": PAIR_GATHER}
"""``pair_sum`` of :class:`InertialVerlet`: ``scatter`` (serial) and ``gather`` (race-free with
threads) give the same result bit for bit (:mod:`simulator.integrators.pair_sums`), and the same
forces, torques and histories as the plain pair loop :func:`simulator.forces.pair_forces` (the
oracle of ``tests/test_sim_parallel.py``); their stress, summed by chunks, differs from its
pair-by-pair sum at round-off. Runs use ``scatter`` on one thread, ``gather`` on more."""


@njit(cache=True)
def evaluate_forces(pos, vel, omega, radius, orientation, force, torque, pair_i, pair_j, n_pairs, xi,
                    sliding, params, flags, stress, stats):
    """Total force and torque of the current state (pairs, then body forces), overwriting ``force``/``torque``."""
    force[:, :] = 0.0
    torque[:, :] = 0.0
    fk.pair_forces(pos, vel, omega, radius, pair_i, pair_j, n_pairs[0], xi, sliding, params, flags, force, torque, stress, stats)
    bf.add_all_body_forces(pos, vel, omega, radius, orientation, params, flags, force, torque)


@njit(cache=True)
def _kick(i, rate, load, inertia, half):
    """Half a step of velocity Verlet's update of particle ``i``'s velocity (or spin):
    ``rate[i] += load[i] half / inertia[i]`` (force and mass, or torque and moment; ``half`` = dt/2).

    One of the two updates per call, so three arrays: numba passes each array as nine values, and
    LLVM did not inline a helper with the six arrays of both, whose call then cost 70 ns per
    particle and step (docs/benchmarks/simulator.md, "Helpers that take many arrays").
    """
    inv = half / inertia[i]
    for c in range(3):
        rate[i, c] += load[i, c] * inv


@njit(cache=True)
def _count_reversal(i, force, previous_force, reversals, floor):
    """Count the consecutive steps on which particle ``i``'s net force reversed (see REVERSAL_STEPS)."""
    dot = 0.0
    now = 0.0
    before = 0.0
    for c in range(3):
        dot += force[i, c] * previous_force[i, c]
        now += force[i, c] * force[i, c]
        before += previous_force[i, c] * previous_force[i, c]
    now = math.sqrt(now)
    before = math.sqrt(before)
    if min(now, before) > floor and dot < REVERSAL_COSINE * now * before:
        reversals[i] += 1
    else:
        reversals[i] = 0


class StabilityMonitor(NamedTuple):
    """What the kernel keeps to detect its own instability (see REVERSAL_STEPS); not physical state."""

    previous_force: np.ndarray
    reversals: np.ndarray
    floor: float


def _verlet_steps(particles, lists, run, buffers, monitor, n_steps, overlap_abort, pair_sum):
    # Compiled twice (serial_and_threaded): every prange writes only its own particle or chunk.
    pos, vel, omega, radius, mass, inertia, orientation, disp, force, torque, image = particles
    pair_i, pair_j, xi, sliding, n_pairs = lists.pair_i, lists.pair_j, lists.xi, lists.sliding, lists.n_pairs
    params, flags, counters, stress, stats, seed, tumble_steps, max_range, body_stress = run
    incidence_start, incidence, incidence_fill, pair_active, pair_terms, chunk_stress, chunk_stats = buffers
    previous_force, reversals, reversal_floor = monitor
    skin = lists.skin
    n = pos.shape[0]
    dt = params[0].dt
    shear_rate = params[0].shear_rate
    box_length = params[0].box_length
    half = 0.5 * dt
    use_activity = flags[0].activity
    use_osp = flags[0].osp
    osp_amplitude = params[0].osp_amplitude
    osp_omega = params[0].osp_omega
    osp_rate_max = abs(osp_amplitude * osp_omega)
    shift_z = 0.0
    rate_z_new = 0.0
    gather = pair_sum == PAIR_GATHER
    use_rotation = flags[0].lubrication and flags[0].rotation
    if gather:
        # the list may have been rebuilt or grown since the last call
        build_incidence(pair_i, pair_j, n_pairs[0], incidence_start, incidence, incidence_fill)
    for s in range(n_steps):
        step = counters[C_STEP]
        since = (step - counters[C_STEP_AT_BUILD]) * dt
        rate_z = params[0].rate_z
        if needs_rebuild(pos, vel, disp, shear_rate, since, dt, max_range, skin, rate_z, osp_rate_max):
            if not rebuild_list(particles, lists, run):
                return OVERFLOW, s
            if gather:
                build_incidence(pair_i, pair_j, n_pairs[0], incidence_start, incidence, incidence_fill)
        step += 1
        shift = le_shift_at(step, dt, shear_rate, box_length)
        if use_osp:
            shift_z, rate_z_new = osp_at(step, dt, osp_amplitude, osp_omega, box_length)
        strain = shear_rate * (step * dt)
        strain_z = osp_strain(params, strain) if use_osp else 0.0
        for i in prange(n):
            for c in range(3):
                previous_force[i, c] = force[i, c]
            _kick(i, vel, force, mass, half)
            _kick(i, omega, torque, inertia, half)
            disp[i, 0] += dt * (vel[i, 0] - shear_rate * pos[i, 1])
            disp[i, 1] += dt * vel[i, 1]
            disp[i, 2] += dt * (vel[i, 2] - rate_z * pos[i, 1])
            for c in range(3):
                pos[i, c] += dt * vel[i, c]
            if not in_box(pos[i, 0], pos[i, 1], pos[i, 2], box_length):
                wrap_counting_images(pos, vel, image, i, box_length, shift, shear_rate, strain, shift_z, rate_z_new,
                                     strain_z)
        counters[C_STEP] = step
        params[0].shift = shift
        if use_osp:
            params[0].shift_z = shift_z
            params[0].rate_z = rate_z_new
        if use_activity:
            bf.update_orientations(seed, step, tumble_steps, params, orientation)
        # at the positions and velocities of this evaluation, which the pair sums do not change
        bf.one_body_stress(pos, vel, False, radius, orientation, image, strain, params, flags, 1.0, body_stress)
        n_pair = n_pairs[0]
        n_chunks = (n_pair + PAIR_CHUNK - 1) // PAIR_CHUNK
        mean_x, mean_y, mean_z = bf.driving_means(orientation, flags)
        if gather:
            for c in prange(n_chunks):
                pair_chunk(c, pos, vel, omega, radius, pair_i, pair_j, n_pair, xi, sliding, params, flags, stats,
                           pair_active, pair_terms, chunk_stress, chunk_stats)
            # the second kick in the same loop: one parallel region fewer per step
            for i in prange(n):
                fx, fy, fz, tx, ty, tz = gathered_pair_terms(i, radius[i], use_rotation, incidence_start, incidence,
                                                             pair_active, pair_terms)
                force[i, 0] = fx
                force[i, 1] = fy
                force[i, 2] = fz
                torque[i, 0] = tx
                torque[i, 1] = ty
                torque[i, 2] = tz
                bf.add_body_forces(i, pos, vel, omega, radius, orientation, mean_x, mean_y, mean_z, params, flags,
                                   force, torque)
                _kick(i, vel, force, mass, half)
                _kick(i, omega, torque, inertia, half)
                _count_reversal(i, force, previous_force, reversals, reversal_floor)
        else:
            scatter_forces(n_chunks, pos, vel, omega, radius, orientation, mean_x, mean_y, mean_z, pair_i, pair_j,
                           n_pair, xi, sliding, params, flags, force, torque, stats, pair_active, pair_terms,
                           chunk_stress, chunk_stats)
            for i in prange(n):
                _kick(i, vel, force, mass, half)
                _kick(i, omega, torque, inertia, half)
                _count_reversal(i, force, previous_force, reversals, reversal_floor)
        merge_chunks(n_chunks, chunk_stress, chunk_stats, stress, stats)
        counters[C_STRESS_STEPS] += 1
        worst = stats[fk.STAT_MAX_REL_OVERLAP]
        if worst > overlap_abort or not math.isfinite(worst):
            return OVERLAP, s + 1
        for i in range(n):
            if reversals[i] >= REVERSAL_STEPS:
                return UNSTABLE, s + 1
    return OK, n_steps


_advance_verlet, _advance_verlet_threaded = serial_and_threaded(_verlet_steps)


class InertialVerlet(Integrator):
    """Explicit velocity Verlet at finite Stokes number (the paper's DEM; LAMMPS ``nve/sphere``).

    Parameters
    ----------
    threads : int
        Numba threads of the stepping kernel (default 1: its serial compilation, which starts no
        threads). The result does not depend on it, bit for bit.
    pair_sum : {None, "scatter", "gather"}
        How the pair forces are summed (:data:`PAIR_SUMS`). None: ``scatter`` on one thread,
        ``gather`` on more. Only ``gather`` can use more than one thread.
    """

    name = "inertial"

    def __init__(self, threads: int = 1, pair_sum: str | None = None):
        if pair_sum is not None and pair_sum not in PAIR_SUMS:
            raise ValueError(f"pair_sum = {pair_sum!r}: expected None or one of {sorted(PAIR_SUMS)}")
        self.threads = check_threads(threads)
        self.pair_sum = pair_sum
        self._buffers: PairSumBuffers | None = None
        self.reversals = np.zeros(0, np.int64)
        """Per particle, the steps in a row on which its net force reversed (see REVERSAL_STEPS)."""
        self._previous_force = np.zeros((0, 3))

    def prepare(self, system: System) -> None:
        nl = start_list(system)
        # forces.pair_forces: per particle the same sums as the kernel's, so the same forces bit for bit
        evaluate_forces(system.pos, system.vel, system.omega, system.radius, system.orientation, system.force,
                        system.torque, nl.pair_i, nl.pair_j, nl.n_pairs, nl.xi, nl.sliding, system.params,
                        system.flags, np.zeros((3, 6)), np.zeros(fk.N_STATS))

    @property
    def pair_sum_used(self) -> str:
        """The pair sum that :meth:`run_kernel` runs with the current ``threads``."""
        if self.pair_sum is None:
            return "gather" if self.threads > 1 else "scatter"
        if self.pair_sum != "gather" and self.threads > 1:
            raise ValueError(f"pair_sum = {self.pair_sum!r} is serial: it cannot use threads = {self.threads}; "
                             "use pair_sum = 'gather' (or None)")
        return self.pair_sum

    def buffers(self, system: System) -> PairSumBuffers:
        """The pair-sum buffers for this system's size and list capacity (allocated again only when they change)."""
        b = self._buffers
        if b is None or b.n_particles != system.n or b.capacity != system.nlist.capacity:
            b = self._buffers = allocate_buffers(system.n, system.nlist.capacity)
        return b

    def kernel_args(self, system: System, n_steps: int, overlap_abort: float) -> tuple:
        """The arguments of one call of the stepping kernel, in its order."""
        if self.reversals.shape[0] != system.n:
            self.reversals = np.zeros(system.n, np.int64)
            self._previous_force = np.zeros((system.n, 3))
        reversal_floor = float(system.params[0].k_n) * REVERSAL_FLOOR_OVERLAP * float(system.radius.min())
        monitor = StabilityMonitor(self._previous_force, self.reversals, reversal_floor)
        return (particles_of(system), list_arrays(system.nlist), run_arrays(system), self.buffers(system), monitor,
                n_steps, overlap_abort, PAIR_SUMS[self.pair_sum_used])

    def run_kernel(self, system: System, n_steps: int, overlap_abort: float) -> tuple[int, int]:
        kernel = _advance_verlet_threaded if self.threads > 1 else _advance_verlet
        with numba_threads(self.threads):
            return kernel(*self.kernel_args(system, n_steps, overlap_abort))
