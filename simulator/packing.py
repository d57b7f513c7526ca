"""Random bidisperse packings at a given volume fraction, reproducible from a seed.

Equal numbers of spheres of radii a and radius_ratio · a are placed uniformly at random in a cubic
box whose side fixes phi exactly. The radii then grow in stages from a size where the random
placement is dilute to their final values; after each stage FIRE minimisation of the harmonic
overlap energy E = Σ ½ (a_i + a_j − r_ij)² (for overlapping pairs) pushes the spheres apart until
the largest overlap is below ``tolerance`` · a'. Below random close packing of this mixture
(phi ≈ 0.64–0.65) this finds an overlap-free state; phi up to 0.62 is supported.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from simulator.box import minimum_image
from simulator.neighbours import build_pairs

TOLERANCE = 1e-4
"""Default largest overlap of a finished packing, in units of the smaller radius of the pair."""


class PackingError(RuntimeError, ValueError):
    """A packing could not be relaxed below its overlap tolerance.

    Also a ``ValueError``: the cause is the requested state point (phi, N), which the message
    names, so the command line reports it in one line.
    """


@dataclass(frozen=True)
class Packing:
    """A packing in a periodic cube (lengths in a).

    Attributes
    ----------
    position : (N, 3) array in [0, L)³
    radius : (N,) array: the first N − N//2 are a, the rest radius_ratio · a
    box_length : float
    phi : float
        Σ (4/3) π a_i³ / L³ (exactly the requested value, up to round-off).
    max_overlap : float
        Largest overlap −h / a' left after relaxation.
    """

    position: np.ndarray
    radius: np.ndarray
    box_length: float
    phi: float
    max_overlap: float


def bidisperse_radii(N: int, radius_ratio: float = 1.4, a: float = 1.0) -> np.ndarray:
    """Radii of N spheres: N − N//2 of radius a, N//2 of radius radius_ratio · a."""
    n_large = N // 2
    return np.concatenate([np.full(N - n_large, a), np.full(n_large, radius_ratio * a)])


def box_length_for(radius: np.ndarray, phi: float) -> float:
    """The cube side L with Σ (4/3) π a_i³ / L³ = phi (a)."""
    return float((4.0 / 3.0 * math.pi * np.sum(radius**3) / phi) ** (1.0 / 3.0))


@njit(cache=True)
def _overlap_forces(pos, radius, box_length, pair_i, pair_j, n_pairs, force):
    """Harmonic overlap forces; returns (energy, largest overlap / a')."""
    force[:, :] = 0.0
    energy = 0.0
    worst = 0.0
    for p in range(n_pairs):
        i = pair_i[p]
        j = pair_j[p]
        dx, dy, dz, k = minimum_image(pos[j, 0] - pos[i, 0], pos[j, 1] - pos[i, 1], pos[j, 2] - pos[i, 2], box_length, 0.0)
        r = math.sqrt(dx * dx + dy * dy + dz * dz)
        overlap = radius[i] + radius[j] - r
        if overlap <= 0.0:
            continue
        rel = overlap / min(radius[i], radius[j])
        if rel > worst:
            worst = rel
        energy += 0.5 * overlap * overlap
        f = overlap / r
        force[i, 0] -= f * dx
        force[i, 1] -= f * dy
        force[i, 2] -= f * dz
        force[j, 0] += f * dx
        force[j, 1] += f * dy
        force[j, 2] += f * dz
    return energy, worst


@njit(cache=True)
def _fire(pos, radius, box_length, tolerance, max_iter, skin, n_cells, cell_head, cell_next, pair_i, pair_j, ref):
    """FIRE (Bitzek et al. 2006) on the overlap energy. Returns (status, iterations, worst overlap).

    status 0: converged; 1: the pair arrays overflowed (grow and call again); 2: not converged.
    """
    n = pos.shape[0]
    vel = np.zeros((n, 3))
    force = np.zeros((n, 3))
    dt = 0.05
    dt_max = 0.5
    alpha = 0.1
    since_negative = 0
    n_pairs = build_pairs(pos, radius, box_length, 0.0, 0.0, skin, n_cells, cell_head, cell_next, pair_i, pair_j)
    if n_pairs > pair_i.shape[0]:
        return 1, 0, 0.0
    ref[:, :] = pos
    energy, worst = _overlap_forces(pos, radius, box_length, pair_i, pair_j, n_pairs, force)
    for it in range(max_iter):
        if worst < tolerance:
            return 0, it, worst
        power = 0.0
        v_norm = 0.0
        f_norm = 0.0
        for i in range(n):
            for c in range(3):
                power += force[i, c] * vel[i, c]
                v_norm += vel[i, c] * vel[i, c]
                f_norm += force[i, c] * force[i, c]
        v_norm = math.sqrt(v_norm)
        f_norm = math.sqrt(f_norm)
        if power > 0.0:
            if f_norm > 0.0:
                for i in range(n):
                    for c in range(3):
                        vel[i, c] = (1.0 - alpha) * vel[i, c] + alpha * v_norm * force[i, c] / f_norm
            since_negative += 1
            if since_negative > 5:
                dt = min(dt * 1.1, dt_max)
                alpha *= 0.99
        else:
            since_negative = 0
            dt *= 0.5
            alpha = 0.1
            vel[:, :] = 0.0
        # semi-implicit Euler with unit masses
        moved = 0.0
        for i in range(n):
            d2 = 0.0
            for c in range(3):
                vel[i, c] += dt * force[i, c]
                pos[i, c] += dt * vel[i, c]
                x = pos[i, c] - box_length * math.floor(pos[i, c] / box_length)
                pos[i, c] = x if x < box_length else x - box_length
                d = pos[i, c] - ref[i, c]
                d -= box_length * math.floor(d / box_length + 0.5)
                d2 += d * d
            if d2 > moved:
                moved = d2
        if 2.0 * math.sqrt(moved) > skin:
            n_pairs = build_pairs(pos, radius, box_length, 0.0, 0.0, skin, n_cells, cell_head, cell_next, pair_i, pair_j)
            if n_pairs > pair_i.shape[0]:
                return 1, it, worst
            ref[:, :] = pos
        energy, worst = _overlap_forces(pos, radius, box_length, pair_i, pair_j, n_pairs, force)
    return (0 if worst < tolerance else 2), max_iter, worst


def relax_overlaps(pos: np.ndarray, radius: np.ndarray, box_length: float, tolerance: float = TOLERANCE,
                   max_iter: int = 200_000) -> float:
    """Move spheres (in place) until the largest overlap is below ``tolerance`` · a'.

    Returns the largest overlap −h/a' left. Raises :class:`PackingError` if FIRE does not get there.
    """
    skin = 0.2 * float(np.min(radius))
    cut = 2.0 * float(np.max(radius)) + skin
    n_cells = int(box_length // cut)
    if n_cells < 3:
        n_cells = 0
    n = pos.shape[0]
    capacity = 8 * n + 16
    ref = np.zeros_like(pos)
    while True:
        pair_i = np.zeros(capacity, np.int64)
        pair_j = np.zeros(capacity, np.int64)
        status, iterations, worst = _fire(pos, radius, box_length, tolerance, max_iter, skin, n_cells,
                                          np.full(max(n_cells, 1) ** 3, -1, np.int64), np.full(n, -1, np.int64),
                                          pair_i, pair_j, ref)
        if status == 1:
            capacity *= 2
            continue
        if status == 2:
            phi = 4.0 / 3.0 * math.pi * np.sum(radius**3) / box_length**3
            raise PackingError(
                f"could not remove the overlaps of a packing at phi = {phi:.4f} (N = {n}): the largest overlap is "
                f"{worst:.3g} a' after {iterations} FIRE iterations, tolerance {tolerance:g} a'. Is phi above random "
                "close packing (about 0.64 for this mixture)? Use a smaller phi or a larger tolerance."
            )
        return worst


def make_packing(N: int, phi: float, radius_ratio: float = 1.4, seed: int = 0, a: float = 1.0,
                 tolerance: float = TOLERANCE, stages: int = 12) -> Packing:
    """A random bidisperse packing of N spheres at volume fraction phi, reproducible from ``seed``.

    Parameters
    ----------
    N : int
        Number of spheres (N − N//2 of radius a, N//2 of radius radius_ratio · a).
    phi : float
        Volume fraction, 0 < phi <= 0.62 (exact, sets the box side).
    radius_ratio : float
        Large / small radius.
    seed : int
        Seed of the random placement.
    a : float
        Small radius (the length unit, 1).
    tolerance : float
        Largest overlap left, in units of the smaller radius of the pair (default 1e-4).
    stages : int
        Growth stages from the dilute start to the final radii.

    Returns
    -------
    Packing
    """
    if not 0 < phi <= 0.62:
        raise ValueError(f"phi = {phi}: make_packing supports 0 < phi <= 0.62")
    radius = bidisperse_radii(N, radius_ratio, a)
    box_length = box_length_for(radius, phi)
    rng = np.random.default_rng(seed)
    pos = rng.uniform(0.0, box_length, size=(N, 3))
    start = min(1.0, (0.25 / phi) ** (1.0 / 3.0))
    worst = 0.0
    for k, scale in enumerate(np.linspace(start, 1.0, stages if start < 1.0 else 1)):
        last = k == stages - 1 or start >= 1.0
        worst = relax_overlaps(pos, radius * scale, box_length, tolerance if last else 10 * tolerance)
    return Packing(position=pos, radius=radius, box_length=box_length,
                   phi=float(4.0 / 3.0 * math.pi * np.sum(radius**3) / box_length**3), max_overlap=float(worst))
