"""Random bidisperse packings: exact phi, small overlaps, reproducible."""

from __future__ import annotations

import numpy as np
import pytest

from simulator.box import minimum_image_array
from simulator.packing import PackingError, make_packing, relax_overlaps


def _worst_overlap(p):
    i, j = np.triu_indices(len(p.radius), 1)
    dr, _ = minimum_image_array(p.position[j] - p.position[i], p.box_length, 0.0)
    h = np.linalg.norm(dr, axis=1) - p.radius[i] - p.radius[j]
    return max(0.0, (-h / np.minimum(p.radius[i], p.radius[j])).max())


@pytest.mark.parametrize("phi", [0.3, 0.56, 0.62])
def test_packing_has_the_volume_fraction_and_no_overlaps_beyond_tolerance(phi):
    p = make_packing(200, phi, seed=3)
    assert p.phi == pytest.approx(phi, rel=1e-12)
    assert 4 / 3 * np.pi * np.sum(p.radius**3) / p.box_length**3 == pytest.approx(phi, rel=1e-12)
    assert np.sum(p.radius == 1.0) == np.sum(p.radius == 1.4) == 100
    assert _worst_overlap(p) < 1e-4
    assert p.max_overlap == pytest.approx(_worst_overlap(p), rel=1e-6, abs=1e-12)
    assert (p.position >= 0).all() and (p.position < p.box_length).all()


def test_packing_is_reproducible_from_the_seed():
    a = make_packing(100, 0.5, seed=7)
    b = make_packing(100, 0.5, seed=7)
    c = make_packing(100, 0.5, seed=8)
    assert np.array_equal(a.position, b.position)
    assert not np.allclose(a.position, c.position)


def test_impossible_packing_raises_a_clear_error():
    p = make_packing(60, 0.5, seed=0)
    # squeeze the same spheres into a box at phi = 0.9: no overlap-free state exists
    L = p.box_length * (0.5 / 0.9) ** (1 / 3)
    with pytest.raises(PackingError, match="phi = 0.9"):
        relax_overlaps(p.position * (L / p.box_length), p.radius, L, max_iter=2000)
