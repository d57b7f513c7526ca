"""How the inertial integrator sums pair forces onto particles: serially, or race-free with threads.

Both ways evaluate the list in chunks of :data:`PAIR_CHUNK` consecutive pairs (a constant, not
the number of threads). Each chunk has its own stress (3, 6) and overlap statistics, which
:func:`merge_chunks` adds (and merges) in chunk order after the pairs.

* **Scatter** (one thread, :func:`scatter_forces`): the chunks in turn, each pair's force added
  to its two particles at once (:func:`simulator.forces.pair_block`), as ``forces.pair_forces``
  does.
* **Gather** (any number of threads), two passes in which every write goes to something the
  writer owns: (1) the chunks at once, each pair's force on i, n × F^t and pump couple stored in
  its row of a per-pair buffer (:func:`pair_chunk`; a pair's own history ξ_p is per pair anyway);
  (2) the particles at once, each summing its pairs' terms in ascending pair order from the
  incidence list (CSR: for each particle, the pairs it belongs to and which end it is,
  :func:`build_incidence`; :func:`gathered_pair_terms`), then its drag and active force.

What is summed, and in which order, is fixed by the neighbour list alone. Per particle both ways
add the same terms in the same order (zero, then its pairs in list order, then drag, then
activity), and the chunk stresses are the same sums merged in the same order: scatter and gather,
with any number of threads, give the same forces, torques, histories, stresses and statistics bit
for bit. Against ``forces.pair_forces``, which adds every pair's virial to the stress in turn, only
the stress differs, at round-off.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from simulator import body_forces as bf
from simulator import forces as fk

PAIR_CHUNK = 256
"""List pairs per chunk. Fixed, so that the stress sums do not depend on the number of threads;
small enough that N = 1000 (about 5000 list pairs) gives two threads ten chunks each."""


def chunks_for(capacity: int) -> int:
    """Number of chunks that ``capacity`` list pairs fill (at least one)."""
    return max(1, -(-capacity // PAIR_CHUNK))


class PairSumBuffers(NamedTuple):
    """Work arrays of the pair sums for N particles and a neighbour list of a given capacity (one
    argument of the stepping kernel).

    Nothing here is state: the incidence list is rebuilt from the neighbour list whenever that
    changes, and the per-pair and per-chunk buffers are overwritten by every evaluation.

    Attributes
    ----------
    incidence_start : int64 array (N + 1,)
        Particle i's entries are ``incidence[incidence_start[i]:incidence_start[i + 1]]``.
    incidence : int64 array (2 capacity,)
        Entries ``2 p + end``: list pair p, with end 0 if the particle is ``pair_i[p]`` and 1 if it
        is ``pair_j[p]``; ascending in p for each particle.
    incidence_fill : int64 array (N,)
        Scratch of :func:`build_incidence`.
    pair_active : int8 array (capacity,)
        1 for a pair within interaction range at the last gather (its ``pair_terms`` are valid).
    pair_terms : float array (capacity, 9)
        F_i, n × F_i^t and the pump couple of each interacting pair (:func:`simulator.forces.pair_block`).
    chunk_stress : float array (chunks, 3, 6)
    chunk_stats : float array (chunks, forces.N_STATS)
    """

    incidence_start: np.ndarray
    incidence: np.ndarray
    incidence_fill: np.ndarray
    pair_active: np.ndarray
    pair_terms: np.ndarray
    chunk_stress: np.ndarray
    chunk_stats: np.ndarray

    @property
    def capacity(self) -> int:
        return self.pair_active.shape[0]

    @property
    def n_particles(self) -> int:
        return self.incidence_fill.shape[0]


def allocate_buffers(n_particles: int, capacity: int) -> PairSumBuffers:
    """Buffers for ``n_particles`` and a neighbour list with room for ``capacity`` pairs."""
    chunks = chunks_for(capacity)
    return PairSumBuffers(
        incidence_start=np.zeros(n_particles + 1, np.int64),
        incidence=np.zeros(2 * capacity, np.int64),
        incidence_fill=np.zeros(n_particles, np.int64),
        pair_active=np.zeros(capacity, np.int8),
        pair_terms=np.zeros((capacity, 9)),
        chunk_stress=np.zeros((chunks, 3, 6)),
        chunk_stats=np.zeros((chunks, fk.N_STATS)),
    )


@njit(cache=True)
def build_incidence(pair_i, pair_j, n_pairs, incidence_start, incidence, incidence_fill):
    """Fill the incidence list of the first ``n_pairs`` list pairs, in O(N + n_pairs).

    Counting sort by particle: count each particle's pairs, take the running sum as the start of
    its entries, then place the pairs in ascending order, so that each particle's entries come out
    in list order without sorting.
    """
    n = incidence_fill.shape[0]
    for i in range(n + 1):
        incidence_start[i] = 0
    for p in range(n_pairs):
        incidence_start[pair_i[p] + 1] += 1
        incidence_start[pair_j[p] + 1] += 1
    for i in range(n):
        incidence_start[i + 1] += incidence_start[i]
        incidence_fill[i] = incidence_start[i]
    for p in range(n_pairs):
        i = pair_i[p]
        incidence[incidence_fill[i]] = 2 * p
        incidence_fill[i] += 1
        j = pair_j[p]
        incidence[incidence_fill[j]] = 2 * p + 1
        incidence_fill[j] += 1


@njit(cache=True)
def chunk_accumulators(c, n_pairs, stats, chunk_stress, chunk_stats):
    """The pairs of chunk ``c`` (first, last + 1) and its stress and maxima, reset for an evaluation.

    The maxima start from ``stats`` (the running maxima before this evaluation, only read), and
    ``STAT_WORST_I`` is −1 until a pair of the chunk beats them.
    """
    stress = chunk_stress[c]
    local = chunk_stats[c]
    for row in range(3):
        for k in range(6):
            stress[row, k] = 0.0
    for k in range(fk.N_STATS):
        local[k] = stats[k]
    local[fk.STAT_WORST_I] = -1.0
    return c * PAIR_CHUNK, min((c + 1) * PAIR_CHUNK, n_pairs), stress, local


@njit(cache=True)
def pair_chunk(c, pos, vel, omega, radius, pair_i, pair_j, n_pairs, xi, sliding, params, flags, stats,
               pair_active, pair_terms, chunk_stress, chunk_stats):
    """Gather pass 1 for chunk ``c``: its pairs' terms into ``pair_terms``, its stress and maxima
    into its rows of ``chunk_stress`` / ``chunk_stats``. Writes nothing else but the chunk's own
    pairs' history (see :func:`simulator.forces.pair_block`)."""
    first, last, stress, local = chunk_accumulators(c, n_pairs, stats, chunk_stress, chunk_stats)
    # not scattering: the force and torque arguments are not touched (any (., 3) arrays will do)
    fk.pair_block(first, last, pos, vel, omega, radius, pair_i, pair_j, xi, sliding, params, flags, stress, local,
                  False, pair_terms, pair_terms, pair_active, pair_terms)


@njit(cache=True)
def scatter_forces(n_chunks, pos, vel, omega, radius, orientation, mean_x, mean_y, mean_z, pair_i, pair_j, n_pairs,
                   xi, sliding, params, flags, force, torque, stats, pair_active, pair_terms, chunk_stress, chunk_stats):
    """Overwrite ``force``/``torque`` with the pair and body forces, serially, chunk by chunk.

    The chunk stresses and maxima are left for :func:`merge_chunks`.
    """
    n = pos.shape[0]
    for i in range(n):
        for c in range(3):
            force[i, c] = 0.0
            torque[i, c] = 0.0
    for c in range(n_chunks):
        first, last, stress, local = chunk_accumulators(c, n_pairs, stats, chunk_stress, chunk_stats)
        fk.pair_block(first, last, pos, vel, omega, radius, pair_i, pair_j, xi, sliding, params, flags, stress, local,
                      True, force, torque, pair_active, pair_terms)
    for i in range(n):
        bf.add_body_forces(i, pos, vel, omega, radius, orientation, mean_x, mean_y, mean_z, params, flags, force, torque)


@njit(cache=True, inline="always")
def gathered_pair_terms(i, a, use_rotation, incidence_start, incidence, pair_active, pair_terms):
    """Gather pass for particle ``i`` (radius ``a``): the sum of its pairs' terms in list order,
    returned as its force and torque (fx, fy, fz, tx, ty, tz); the caller stores them and adds the
    body forces (:func:`simulator.body_forces.add_body_forces`).

    It returns numbers rather than writing the particle's rows, and numba inlines it
    (``inline="always"``): LLVM does not inline a helper that takes many arrays (numba passes each
    as nine values), and such a call for every particle and step cost more than the sums
    themselves, and on threads updated the arrays' shared reference counts
    (docs/benchmarks/simulator.md, "Helpers that take many arrays").
    """
    fx = 0.0
    fy = 0.0
    fz = 0.0
    tx = 0.0
    ty = 0.0
    tz = 0.0
    for e in range(incidence_start[i], incidence_start[i + 1]):
        entry = incidence[e]
        p = entry >> 1
        if pair_active[p] == 0:
            continue
        first = (entry & 1) == 0
        # F_i to the pair's first particle, −F_i to its second; n × F^t with the particle's own radius
        if first:
            fx += pair_terms[p, 0]
            fy += pair_terms[p, 1]
            fz += pair_terms[p, 2]
        else:
            fx -= pair_terms[p, 0]
            fy -= pair_terms[p, 1]
            fz -= pair_terms[p, 2]
        tx += a * pair_terms[p, 3]
        ty += a * pair_terms[p, 4]
        tz += a * pair_terms[p, 5]
        if use_rotation:
            if first:
                tx -= pair_terms[p, 6]
                ty -= pair_terms[p, 7]
                tz -= pair_terms[p, 8]
            else:
                tx += pair_terms[p, 6]
                ty += pair_terms[p, 7]
                tz += pair_terms[p, 8]
    return fx, fy, fz, tx, ty, tz


@njit(cache=True)
def merge_chunks(n_chunks, chunk_stress, chunk_stats, stress, stats):
    """Add the chunk stresses to ``stress`` and merge the chunk maxima into ``stats``, in chunk order.

    The worst pair is that of the first chunk with the largest −h/a' (a NaN gap always wins, as in
    the serial loop), so ties are broken by list order whatever the threads did.
    """
    for c in range(n_chunks):
        for row in range(3):
            for k in range(6):
                stress[row, k] += chunk_stress[c, row, k]
        if chunk_stats[c, fk.STAT_MAX_OVERLAP] > stats[fk.STAT_MAX_OVERLAP]:
            stats[fk.STAT_MAX_OVERLAP] = chunk_stats[c, fk.STAT_MAX_OVERLAP]
        if chunk_stats[c, fk.STAT_WORST_I] >= 0.0:
            relative = chunk_stats[c, fk.STAT_MAX_REL_OVERLAP]
            if relative > stats[fk.STAT_MAX_REL_OVERLAP] or relative != relative:
                stats[fk.STAT_MAX_REL_OVERLAP] = relative
                stats[fk.STAT_WORST_I] = chunk_stats[c, fk.STAT_WORST_I]
                stats[fk.STAT_WORST_J] = chunk_stats[c, fk.STAT_WORST_J]
