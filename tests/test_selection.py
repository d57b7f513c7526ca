"""Selection: validity, jammed flags, user rules, the monotone branch in the perturbation."""

import numpy as np
import pytest

from data_schema import FLOW_CURVES
from scalingrheo.selection import REASONS, Selection, scan_labels


def _scan(eta, sigma_a=None, phi=0.55, sigma=7.29, extra=None):
    n = len(eta)
    data = {
        "phi": np.full(n, phi), "sigma_star": np.full(n, sigma),
        "sigma_a_star": np.arange(n, dtype=float) * 10 if sigma_a is None else np.asarray(sigma_a, dtype=float),
        "eta_r": np.asarray(eta, dtype=float), "valid": np.ones(n, bool), "flag": [""] * n, "source": ["t"] * n,
    }
    data.update(extra or {})
    return FLOW_CURVES.build(data, {"origin": "tests", "created": "now"})


def test_fixture_invalid_and_jammed(flow_curves):
    mask, reasons = Selection(monotone_branch=False).apply(flow_curves)
    assert mask.tolist() == [True, True, True, True, False]
    assert reasons[4] == "invalid"
    # using invalid points still drops the jammed one, and a negative viscosity is never usable
    mask, reasons = Selection(use_invalid=True, monotone_branch=False).apply(flow_curves)
    assert reasons[4] == "shear jammed"
    mask, reasons = Selection(use_invalid=True, drop_shear_jammed=False, monotone_branch=False).apply(flow_curves)
    assert reasons[4] == "not finite"
    mask, reasons = Selection(use_invalid=True, drop_shear_jammed=False, monotone_branch=False).apply(flow_curves)
    assert not mask[4]


def test_monotone_branch_keeps_points_up_to_the_minimum():
    eta = [100, 100.5, 80, 50, 40, 41, 60, 45, 90]
    mask, reasons = Selection(tolerance=0.05).apply(_scan(eta))
    # 41 is within 5 % of the minimum 40 and kept; 60 rises beyond it: it and all after are dropped
    assert mask.tolist() == [True] * 6 + [False] * 3
    assert set(reasons[~mask]) == {"rising branch"}
    strict = Selection(tolerance=0.0).apply(_scan(eta))[0]
    assert strict.tolist() == [True] * 5 + [False] * 4


def test_monotone_branch_with_duplicated_and_unsorted_levels():
    sa = [30, 0, 10, 20, 20, 10, 30, 40]
    eta = [50, 100, 80, 60, 62, 82, 52, 90]   # level means: 0:100, 10:81, 20:61, 30:51, 40:90
    mask, _ = Selection().apply(_scan(eta, sigma_a=sa))
    assert mask.tolist() == [True] * 7 + [False]


def test_separate_scans_do_not_mix():
    eta = np.array([100, 50, 80, 100, 90, 70])
    ds = _scan(eta, sigma_a=[0, 10, 20, 0, 10, 20], extra={"phi": np.array([0.5] * 3 + [0.55] * 3)})
    mask, _ = Selection().apply(ds)
    assert mask.tolist() == [True, True, False, True, True, True]


def test_rate_controlled_scans_are_grouped_by_gamma_dot_star_not_by_the_measured_stress():
    # a simulator scan at fixed f_r: sigma* (measured) moves with the activity, gamma_dot* does not
    eta = [100.0, 80.0, 60.0, 90.0, 120.0]
    sigma = [7.29, 5.8, 4.4, 6.6, 8.8]                      # = eta gamma_dot* / 6 pi, an output
    flow = _scan(eta, sigma=np.asarray(sigma), extra={"gamma_dot_star": np.full(5, 0.6)})
    assert scan_labels(flow).tolist() == [0] * 5
    mask, reasons = Selection().apply(flow)
    assert mask.tolist() == [True, True, True, False, False] and set(reasons[3:]) == {"rising branch"}
    # without the control parameter each measured stress would be a scan of one point: nothing removed
    plain = _scan(eta, sigma=np.asarray(sigma))
    assert sorted(scan_labels(plain).tolist()) == [0, 1, 2, 3, 4]
    assert Selection().apply(plain)[0].all()
    # two phi, two rates: four scans, numbered in order of first appearance
    both = _scan([1.0] * 4, sigma_a=[0, 10, 0, 10], phi=np.array([0.5, 0.5, 0.56, 0.56]),
                 sigma=np.array([7.0, 6.0, 7.5, 8.0]), extra={"gamma_dot_star": np.array([3.0, 3.0, 0.28, 0.28])})
    assert scan_labels(both).tolist() == [0, 0, 1, 1]


def test_user_rules():
    ds = _scan([10, 20, 30, 40], sigma_a=[0, 0, 0, 0], extra={"sigma_star": np.array([0.01, 0.02, 1.0, np.inf]),
                                                              "phi": np.array([0.5, 0.5, 0.55, 0.55])})
    assert Selection(exclude=[{"phi": 0.5}]).apply(ds)[0].tolist() == [False, False, True, True]
    assert Selection(exclude=[{"sigma_star_max": 0.02}]).apply(ds)[0].tolist() == [False, False, True, True]
    assert Selection(exclude=[{"sigma_star": np.inf}]).apply(ds)[0].tolist() == [True, True, True, False]
    both = Selection(exclude=[{"phi": 0.55, "sigma_star_min": 2.0}, {"index": [0]}]).apply(ds)
    assert both[0].tolist() == [False, True, True, False]
    assert set(both[1][~both[0]]) == {"excluded by rule"}
    with pytest.raises(ValueError, match="unknown key 'sigmastar'"):
        Selection(exclude=[{"sigmastar": 1}]).apply(ds)
    with pytest.raises(ValueError, match="index"):
        Selection(exclude=[{"index": [9]}]).apply(ds)


def test_min_points_per_curve_and_json_round_trip():
    ds = _scan([10, 20, 30], sigma_a=[0, 0, 0], extra={"phi": np.array([0.5, 0.55, 0.55]),
                                                       "sigma_star": np.array([1.0, 1.0, 2.0])})
    sel = Selection(min_points_per_curve=2, exclude=[{"phi_max": 0.4}])
    mask, reasons = sel.apply(ds)
    assert mask.tolist() == [False, True, True] and reasons[0] == "too few points"
    assert Selection.from_json(sel.to_json()) == sel
    assert all(r in REASONS or r == "" for r in reasons)
