"""The pieces of the scaling form (scalingrheo.model_pieces): how their formulas are written."""

from __future__ import annotations


def test_a_perturbation_formula_is_written_with_the_data_s_own_name():
    from scalingrheo.models import ScalingModel

    g = ScalingModel("ramaswamy", "per_phi", "stretched_exp", phis=(0.5,)).pieces["perturbation"]
    assert g.formula_for("osp_rate") == "g = exp[-(osp_rate/sigma_a0)^alpha]"     # sigma_a0 is a parameter: kept
    # a mathtext symbol (backslashes) goes in as it is
    assert g.formula_for(r"$\sigma_a^*$") == r"g = exp[-($\sigma_a^*$/sigma_a0)^alpha]"
    power = ScalingModel("ramaswamy", "per_phi", "additive_power", phis=(0.5,)).pieces["perturbation"]
    assert power.formula_for("V") == "sigma0 -> sigma0 + s_a V^p_a"              # P replaced, s_a and p_a kept
