"""The sheared periodic box: Lees–Edwards minimum images and wrapping, in code units (lengths in a).

Simple shear U∞ = shear_rate · y x̂ in a cubic box of side L. The periodic images across y are
displaced in x by ``shift = (strain mod 1) · L`` and move with the extra velocity shear_rate · L x̂
(Lees–Edwards). Velocities are stored in the lab frame, so a particle that leaves through the top
re-enters at the bottom with x reduced by ``shift`` and u_x reduced by shear_rate · L.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


def le_shift(strain: float, box_length: float) -> float:
    """Lees–Edwards x offset of the image above the box, ``(strain mod 1) L`` (in a)."""
    return (strain % 1.0) * box_length


@njit(cache=True)
def minimum_image(dx, dy, dz, box_length, shift):
    """Nearest Lees–Edwards image of a separation r_j − r_i.

    Parameters
    ----------
    dx, dy, dz : float
        Raw separation r_j − r_i (a).
    box_length : float
        L (a).
    shift : float
        Lees–Edwards x offset of the image above the box (a).

    Returns
    -------
    dx, dy, dz : float
        Separation to the nearest image of j (a).
    k : float
        Which y image of j was taken: the image position is r_j − k (shift, L, 0), and its
        velocity u_j − k shear_rate L x̂ (k in {−1, 0, 1}).
    """
    k = math.floor(dy / box_length + 0.5)
    dy -= k * box_length
    dx -= k * shift
    dx -= box_length * math.floor(dx / box_length + 0.5)
    dz -= box_length * math.floor(dz / box_length + 0.5)
    return dx, dy, dz, k


@njit(cache=True)
def wrap_particle(pos, vel, i, box_length, shift, shear_rate):
    """Put particle ``i`` back into [0, L)³, moving it to its Lees–Edwards image if it crossed y.

    Crossing the top (y >= L) maps (x, y, u_x) to (x − shift, y − L, u_x − shear_rate L); the bottom
    the reverse. Positions and velocities are changed in place.
    """
    y = pos[i, 1]
    if y >= box_length:
        pos[i, 1] = y - box_length
        pos[i, 0] -= shift
        vel[i, 0] -= shear_rate * box_length
    elif y < 0.0:
        pos[i, 1] = y + box_length
        pos[i, 0] += shift
        vel[i, 0] += shear_rate * box_length
    for c in (0, 2):
        x = pos[i, c]
        if x >= box_length or x < 0.0:
            x -= box_length * math.floor(x / box_length)
            # floor can round a tiny negative x up to exactly L
            if x >= box_length:
                x -= box_length
            pos[i, c] = x
    # y can also land on L after y + L for a tiny negative y
    if pos[i, 1] >= box_length:
        pos[i, 1] -= box_length


def minimum_image_array(dr: np.ndarray, box_length: float, shift: float) -> tuple[np.ndarray, np.ndarray]:
    """Vectorised :func:`minimum_image` for an (n, 3) array of separations (for tests and analysis).

    Returns the nearest-image separations (n, 3) and the y image index k (n,).
    """
    dr = np.array(dr, dtype=np.float64, copy=True)
    k = np.floor(dr[:, 1] / box_length + 0.5)
    dr[:, 1] -= k * box_length
    dr[:, 0] -= k * shift
    dr[:, 0] -= box_length * np.floor(dr[:, 0] / box_length + 0.5)
    dr[:, 2] -= box_length * np.floor(dr[:, 2] / box_length + 0.5)
    return dr, k
