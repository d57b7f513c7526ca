"""Joint fits of several materials with a shared crossover."""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr

from scalingrheo.collapse import CollapseFitError
from scalingrheo.joint import fit_joint
from scalingrheo.models import ScalingModel
from scalingrheo.synthetic import make_flow_curves, ragged_stress_grid

MODEL = ScalingModel("ramaswamy", "linear", None)
SHARED = {"A": 0.25, "delta": 1.48, "w": 1.0}
TRUTHS = {"corn starch": dict(sigma0=0.25, beta=1.0, phi0=0.64, c1=0.30, c0=-0.115, F0=0.5, **SHARED),
          "silica": dict(sigma0=2.0, beta=0.8, phi0=0.60, c1=0.45, c0=-0.19, F0=0.8, **SHARED)}
PHIS = {"corn starch": (0.50, 0.52, 0.54, 0.55, 0.56), "silica": (0.46, 0.48, 0.50, 0.51, 0.52)}


def _two_materials() -> xr.Dataset:
    """Noise-free flow curves of two materials with one crossover shape (x up to 0.66 and 0.55)."""
    sets = []
    for i, (label, truth) in enumerate(TRUTHS.items()):
        grids = ragged_stress_grid(PHIS[label], 16, 0.01 * truth["sigma0"], 400 * truth["sigma0"], seed=i)
        flow = make_flow_curves(truth, MODEL, phis=PHIS[label], sigma_star=grids, noise=0.0, seed=i)
        flow["material"] = ("point", np.full(flow.sizes["point"], label))
        sets.append(flow)
    out = xr.concat(sets, dim="point")
    out.attrs = sets[0].attrs
    return out


def test_joint_fit_recovers_shared_and_per_material_parameters():
    flow = _two_materials()
    rng = np.random.default_rng(5)
    initial = {label: {k: v * (1 + 0.05 * rng.standard_normal()) for k, v in t.items() if k != "w"} for label, t in TRUTHS.items()}
    joint = fit_joint(flow, MODEL, fixed={"w": 1.0}, initial=initial)
    assert joint.shared == ("A", "delta", "w") and joint.materials == ("corn starch", "silica")
    # noise-free data of this very model: the optimum is the truth up to the optimizer's
    # tolerances (1e-8), so 1e-5 relative is loose
    assert joint.params["delta"] == pytest.approx(1.48, rel=1e-5)
    assert joint.params["A"] == pytest.approx(0.25, rel=1e-5)
    for label, truth in TRUTHS.items():
        own = joint.material_params(label)
        for n in ("phi0", "sigma0", "beta", "F0", "c1", "c0"):
            assert own[n] == pytest.approx(truth[n], rel=1e-5), (label, n)
    assert "phi0__corn_starch" in joint.params and "phi0__silica" in joint.params
    assert joint.n_varys == 2 + 2 * 6
    cmp = joint.comparison()
    assert cmp["n_varys_separate"] - cmp["n_varys_joint"] == 2     # A and delta once instead of twice


def test_joint_fit_says_what_is_missing():
    flow = _two_materials()
    with pytest.raises(CollapseFitError, match="no per-point variable 'batch'"):
        fit_joint(flow, MODEL, material="batch")
    one = flow.isel(point=np.flatnonzero(flow["material"].values == "silica"))
    with pytest.raises(CollapseFitError, match="at least two materials"):
        fit_joint(one, MODEL)
    with pytest.raises(CollapseFitError, match=r"cannot share \['alpha'\]"):
        fit_joint(flow, MODEL, shared=("delta", "alpha"), fixed={"w": 1.0})


def test_joint_jacobian_is_the_derivative_of_the_joint_residual():
    from scalingrheo.joint import _design_of, _JointEvaluator
    from scalingrheo.collapse import _Evaluator

    flow = _two_materials()
    joint = fit_joint(flow, MODEL, fixed={"w": 1.0}, initial={lb: {k: v for k, v in t.items() if k != "w"} for lb, t in TRUTHS.items()})
    names = list(joint.params)
    columns = [np.array([names.index(n if n in joint.shared else f"{n}__{lb.replace(' ', '_')}")
                         for n in joint.models[lb].parameter_names]) for lb in joint.materials]
    ev = _JointEvaluator([_Evaluator(joint.models[lb], joint.models[lb].parameter_names) for lb in joint.materials], columns, names)
    designs = [_design_of(joint.separate[lb]) for lb in joint.materials]
    theta = np.array([joint.params[n] for n in names]) * 1.03          # off the optimum: residuals not ~0
    J = ev.residual_jacobian(theta, designs)
    for j, n in enumerate(names):
        h = 1e-6 * abs(theta[j])
        up, down = theta.copy(), theta.copy()
        up[j] += h
        down[j] -= h
        numeric = (ev.residual(up, designs) - ev.residual(down, designs)) / (2 * h)
        # central differences: truncation ~h^2, rounding ~1e-16/h relative; 1e-4 is far above both
        np.testing.assert_allclose(J[:, j], numeric, rtol=1e-4, atol=1e-6 * max(1.0, np.abs(numeric).max()), err_msg=n)
