"""Figures: each one is drawn from exact data, saved, and checked for labels, lines and points."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pytest

from exact_collapse import cardy_test_model, exact_result, points_at_xi
from scalingrheo import plotting
from scalingrheo.cardy import cardy_analysis
from scalingrheo.models import ScalingModel
from scalingrheo.phase import paper_model, phase_diagram


@pytest.fixture(autouse=True)
def close_figures():
    yield
    plt.close("all")


@pytest.fixture
def active_result():
    """Per-phi collapse with an activity axis: flow curves at sigma_a* = 0 and scans at sigma* = 7.29."""
    phis = (0.50, 0.52, 0.54, 0.56)
    x_c = 25.1
    c1, c0 = 7.51 / x_c, -2.85 / x_c
    model = ScalingModel("ramaswamy", "per_phi", "stretched_exp", phis=phis)
    params = {"sigma0": 0.25, "beta": 1.0, "sigma_a0": 125.0, "alpha": 3.2, "phi0": 0.64,
              **{f"C_{i}": c1 * p + c0 for i, p in enumerate(phis)}, "F0": 0.5, "A": 0.25, "delta": 1.48, "w": 1.0}
    sigma = np.logspace(-2, 2, 9)
    phi = np.concatenate([np.repeat(phis, sigma.size), np.repeat(phis, 3)])
    s = np.concatenate([np.tile(sigma, len(phis)), np.full(3 * len(phis), 7.29)])
    sa = np.concatenate([np.zeros(sigma.size * len(phis)), np.tile([50.0, 100.0, 150.0], len(phis))])
    selected = np.ones(phi.size, bool)
    selected[6] = False          # phi = 0.5, sigma* = 10: on the visible part of the collapse
    return exact_result(model, params, phi, s, sa, x_c=x_c, selected=selected)


def _saved(fig, tmp_path, name):
    path = plotting.save_figure(fig, tmp_path / f"{name}.png")
    assert path.exists() and path.stat().st_size > 5000
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    return path


def test_collapse_plot(active_result, tmp_path):
    ax = plotting.plot_collapse(active_result)
    assert "phi_0" in ax.get_ylabel() and "x =" in ax.get_xlabel()
    assert ax.get_xscale() == "log" and ax.get_yscale() == "log"
    # one scatter per perturbation level plus the left-out point; the model curve and x_c
    assert len(ax.collections) == 4 + 1
    x_c_lines = [l for l in ax.lines if np.allclose(l.get_xdata(), 25.1)]
    assert len(x_c_lines) == 1
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any("sigma_a" in t for t in labels) and any("model" in t for t in labels)
    assert any("left out" in t for t in labels)
    # the model curve goes through the points (exact data)
    model_line = next(l for l in ax.lines if "model" in l.get_label())
    xs, Fs = model_line.get_xdata(), model_line.get_ydata()
    pts = active_result["x"].values * 25.1
    inside = (pts > xs.min()) & (pts < xs.max())
    np.testing.assert_allclose(np.interp(np.log(pts[inside]), np.log(xs), np.log(Fs)),
                               np.log(active_result["F"].values[inside]), atol=2e-3)
    _saved(ax.figure, tmp_path, "collapse")


def test_cardy_plot_labels_both_slopes(tmp_path):
    model, params = cardy_test_model()
    phi, sigma = points_at_xi(model, params, np.logspace(-4, 4, 81))
    cardy = cardy_analysis(exact_result(model, params, phi, sigma))
    ax = cardy.plot()
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any(t.startswith("far: slope -2.00") for t in labels)
    assert any(t.startswith("near: slope -1.48") for t in labels)
    assert len(ax.lines) == 3          # two power laws and the model curve
    assert "xi" in ax.get_xlabel() and "H" in ax.get_ylabel()
    _saved(ax.figure, tmp_path, "cardy")
    ax = plotting.plot_local_slopes(cardy)
    assert {round(l.get_ydata()[0], 3) for l in ax.lines if len(l.get_ydata()) == 2} >= {-2.0, -1.48}
    ax = plotting.plot_delta_vs_x_c(cardy)
    assert ax.get_xlabel() == r"assumed $x_c$"
    _saved(ax.figure, tmp_path, "delta_vs_x_c")


def test_anisotropy_plot_per_phi_and_linear(active_result, tmp_path):
    ax = plotting.plot_anisotropy(active_result)
    container = ax.containers[0]
    np.testing.assert_allclose(container.lines[0].get_ydata(), (7.51 * np.array([0.50, 0.52, 0.54, 0.56]) - 2.85), rtol=1e-12)
    assert len(container.lines[2]) == 1                 # the error bars
    assert any("interpolation" in l.get_label() for l in ax.lines)
    _saved(ax.figure, tmp_path, "anisotropy")
    model, params, x_c = paper_model()
    ax = plotting.plot_anisotropy((model, params), phi_range=(0.5, 0.6))
    line = ax.lines[0]
    np.testing.assert_allclose(line.get_ydata(), 7.51 * line.get_xdata() - 2.85, rtol=1e-12)   # paper gauge
    assert "c1 = 7.51" in line.get_label()


def test_onset_and_perturbation_plots_show_parameters(active_result, tmp_path):
    ax = plotting.plot_onset(active_result)
    label = ax.lines[0].get_label()
    assert "0.25 ± 0.0025" in label and r"$\beta$ = 1 ± 0.01" in label
    assert ax.get_ylabel() == r"$f(\sigma^*)$"
    y = ax.lines[0].get_ydata()
    assert np.all(np.diff(y) >= 0) and y[-1] > 0.99
    _saved(ax.figure, tmp_path, "onset")
    ax = plotting.plot_perturbation(active_result)
    assert "125 ± 1.2" in ax.lines[0].get_label()
    np.testing.assert_allclose(ax.lines[1].get_ydata(), np.exp(-(np.array([0.0, 50, 100, 150]) / 125) ** 3.2))
    _saved(ax.figure, tmp_path, "perturbation")
    # without a perturbation axis g = 1 and the figure says why
    model = ScalingModel("wyart_cates", "linear", None)
    ax = plotting.plot_perturbation((model, {"sigma0": 1.0, "beta": 1.0, "phi0": 0.64, "c1": 0.3, "c0": -0.1, "F0": 1.0}))
    assert np.all(ax.lines[0].get_ydata() == 1.0) and "no perturbation axis" in ax.lines[0].get_label()


def test_flow_curves_with_model(active_result, tmp_path):
    ax = plotting.plot_flow_curves(active_result)
    # one model curve per phi at sigma_a* = 0 (the scans at one stress get none) + the legend proxy
    assert len(ax.lines) == 4 + 1
    assert ax.get_xlabel() == r"$\sigma^*$" and ax.get_ylabel() == r"$\eta_r$"
    n_points = sum(len(c.get_offsets()) for c in ax.collections)
    assert n_points == active_result.sizes["point"]
    _saved(ax.figure, tmp_path, "flow_curves")


def test_perturbation_scans(active_result, tmp_path):
    ax = plotting.plot_perturbation_scans(active_result)
    assert len(ax.lines) == 4                                 # one model scan per phi at sigma* = 7.29
    assert sum(len(c.get_offsets()) for c in ax.collections) == 12
    assert ax.get_xlabel() == r"$\sigma_a^*$"
    # the model line passes through the exact points
    line = ax.lines[0]
    pts = active_result.where((active_result["phi"] == 0.50) & (active_result["sigma_star"] == 7.29), drop=True)
    np.testing.assert_allclose(np.interp(pts["sigma_a_star"].values, line.get_xdata(), line.get_ydata()),
                               pts["eta_r"].values, rtol=2e-3)
    _saved(ax.figure, tmp_path, "scans")
    model, params = cardy_test_model()
    phi, sigma = points_at_xi(model, params, np.logspace(-2, 2, 12))
    with pytest.raises(ValueError, match="no perturbation variable"):
        plotting.plot_perturbation_scans(exact_result(model, params, phi, sigma))


def test_phase_diagram_plots(tmp_path):
    model, params, x_c = paper_model()
    diagram = phase_diagram((model, params), [0.0, 150.0], grid=120, assumed="assumed: phi0 = 0.64")
    ax = diagram.plot(sigma_a_star=150.0)
    assert ax.get_xlabel() == r"$\phi$" and ax.get_yscale() == "log"
    assert ax.get_title() == r"$\sigma_a^*$ = 150"
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert {"shear jamming", "isotropic jamming", "discontinuous shear thickening"} <= set(labels)
    texts = " ".join(t.get_text() for t in ax.texts)
    assert "x_c$ = 25.1" in texts and "assumed" in texts
    np.testing.assert_allclose(ax.lines[0].get_xdata(), diagram.lines["phi_J"].sel(sigma_a_star=150.0).values)
    fig = plotting.plot_phase_diagrams(diagram)
    assert len(fig.axes) == 2
    _saved(fig, tmp_path, "phase")
    with pytest.raises(ValueError, match="sigma_a_star"):
        diagram.plot(sigma_a_star=75.0)


def test_phase_diagram_with_bands_and_an_island(tmp_path):
    """Bands drawn as shaded areas, every root drawn, the island named on the figure."""
    model, params, _ = paper_model()
    rng = np.random.default_rng(5)
    members = [dict(params, phi0=params["phi0"] + 0.004 * z, delta=params["delta"] + 0.1 * z)
               for z in rng.standard_normal(40)]
    diagram = phase_diagram((model, params), [0.0], grid=80, ensemble=members)
    ax = diagram.plot()
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert r"$\phi_J$: 95 % of the ensemble" in labels and "DST boundary: 68 %" in labels
    assert len(ax.collections) >= 5                       # the mesh and four bands
    _saved(ax.figure, tmp_path, "bands")
    fig = plotting.plot_phase_diagrams(diagram)
    assert "95 %" in fig.get_suptitle()
    plt.close(fig)

    island = ScalingModel("asymptote", "quadratic", None)
    p = {"sigma0": 0.25, "beta": 1.0, "phi0": 0.64, "c2": -4.0, "c1": -1.0 + 4.0 * 1.15, "c0": 0.64 - 4.0 * 0.55 * 0.60,
         "A": 1.0, "delta": 1.5}                          # x = 1 at phi = 0.55 and 0.60 for f = 1 (see test_phase)
    with pytest.warns(UserWarning, match="jammed island"):
        d = phase_diagram((island, p), 0.0, sigma_star=np.logspace(0, 3, 40), phi=np.linspace(0.5, 0.66, 80))
    ax = d.plot()
    assert "1 jammed island(s)" in " ".join(t.get_text() for t in ax.texts)
    phi_J_lines = [ln for ln in ax.lines if ln.get_color() == "k" and ln.get_linestyle() == "-"]
    assert len(phi_J_lines) == 2                           # both roots of x = x_c
    _saved(ax.figure, tmp_path, "island")


def test_every_result_draws_itself_and_has_a_png_repr(active_result):
    from scalingrheo.jamming import fit_jamming_divergence
    from scalingrheo.steady import steady_state

    model, params, _ = paper_model()
    results = [phase_diagram((model, params), 0.0, grid=30), cardy_analysis(active_result),
               steady_state(np.random.default_rng(0).standard_normal(4096)),
               fit_jamming_divergence([0.5, 0.52, 0.54, 0.56], [20.0, 30.0, 55.0, 120.0])]
    for result in results:
        ax = result.plot()
        assert ax.has_data()
        open_figures = len(plt.get_fignums())
        png = result._repr_png_()
        assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 5000
        assert len(plt.get_fignums()) == open_figures      # a notebook shows the PNG once: its figure is closed


def test_plot_collapse_fit_draws_the_fit_dataset(active_result):
    class Fit:                                             # what plot_collapse_fit needs of a CollapseFit
        def to_dataset(self):
            return active_result

    ax = plotting.plot_collapse_fit(Fit())
    assert ax.get_xscale() == "log" and "scaling collapse" in ax.get_title()


def test_a_collapse_fit_draws_itself_and_shows_as_png():
    from scalingrheo.collapse import fit_collapse
    from scalingrheo.synthetic import make_flow_curves, paper_truth

    model, p = paper_truth("linear", perturbation=None)
    flow = make_flow_curves(p, model, phis=(0.50, 0.53, 0.56), sigma_star=np.geomspace(1e-2, 1e2, 12), noise=0.0, seed=0)
    fit = fit_collapse(flow, anisotropy="linear", perturbation=None, identify=False)
    ax = fit.plot()
    assert ax.has_data() and "scaling collapse" in ax.get_title()
    open_figures = len(plt.get_fignums())
    png = fit._repr_png_()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 5000
    assert len(plt.get_fignums()) == open_figures


# --------------------------------------------------------------------------------------------
# labels from the data, and the onset figure of the additive forms
# --------------------------------------------------------------------------------------------
VOLT_PHIS = (0.50, 0.52, 0.54, 0.56)
VOLTS = (0.0, 1.0, 2.0, 3.0)


def _volts_params(phis=VOLT_PHIS):
    # C/(phi0 - phi) = 0.8: x <= 0.8 < x_c, so no point is jammed
    return {"sigma0": 2.0, "beta": 1.0, "s_a": 0.5, "phi0": 0.64, **{f"C_{i}": 0.8 * (0.64 - p) for i, p in enumerate(phis)},
            "F0": 0.5, "A": 0.25, "delta": 1.48, "w": 1.0}


def _in_volts(result):
    """A collapse result in Pa with the perturbation in volts (as a fit of an acoustic export stores it)."""
    out = result.rename({"sigma_a_star": "perturbation"})
    out["perturbation"].attrs["units"] = "V"
    return out


@pytest.fixture
def volts_result():
    """Additive onset sigma0 + s_a V^2 in Pa: flow curves at four voltages for each phi."""
    model = ScalingModel("ramaswamy", "per_phi", "additive_voltage", phis=VOLT_PHIS)
    sigma = np.logspace(-1, 3, 7)
    grid = [(p, s, v) for p in VOLT_PHIS for v in VOLTS for s in sigma]
    phi, s, v = (np.array(c) for c in zip(*grid))
    return _in_volts(exact_result(model, _volts_params(), phi, s, v, stress_name="sigma"))


@pytest.fixture
def volts_export(tmp_path, volts_result):
    """The flow-curve set the fit came from, read from an export with a geometry factor declared."""
    from scalingrheo.importers import read_table

    path = tmp_path / "acoustic.csv"
    rows = zip(volts_result["phi"].values, volts_result["sigma"].values, volts_result["eta"].values * 1e3,
               volts_result["perturbation"].values)
    path.write_text("phi,Shear Stress [Pa],Viscosity [mPa s],acoustic_voltage [V]\n"
                    + "".join(f"{p:.2f},{s:.6g},{e:.6g},{v:g}\n" for p, s, e, v in rows))
    return read_table(path, perturbation_name="acoustic_voltage", perturbation_units="V", geometry_factor="(50/19)**3")


def test_labels_speak_the_datas_units_and_perturbation(volts_result, volts_export, tmp_path):
    factor = f"geometry factor {(50 / 19) ** 3:.4g} applied"
    ax = plotting.plot_flow_curves(volts_result, flow=volts_export)
    assert ax.get_xlabel() == rf"$\sigma$ [Pa] ({factor})" and ax.get_ylabel() == rf"$\eta$ [Pa s] ({factor})"
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "acoustic_voltage = 2 V" in legend and not any("sigma_a" in t for t in legend)
    _saved(ax.figure, tmp_path, "flow_curves_volts")
    ax = plotting.plot_perturbation_scans(volts_result, data=volts_export, min_levels=4)
    assert ax.get_xlabel() == "acoustic_voltage [V]" and ax.get_ylabel().startswith(r"$\eta$ [Pa s]")
    assert "Pa" in ax.get_title()
    ax = plotting.plot_onset(volts_result, data=volts_export)
    assert ax.get_xlabel().startswith(r"$\sigma$ [Pa]") and ax.get_ylabel() == r"$f(\sigma)$"
    ax = plotting.plot_collapse(volts_result, data=volts_export)
    assert r"\mathrm{acoustic\_voltage}" in ax.get_xlabel() and r"\sigma_0+\sigma_a" in ax.get_xlabel()
    assert "acoustic_voltage = 3 V" in [t.get_text() for t in ax.get_legend().get_texts()]
    # without the flow-curve set the result's own units still label the axes (the name is generic)
    ax = plotting.plot_perturbation(volts_result)
    assert ax.get_xlabel() == "perturbation [V]" and ax.get_ylabel().endswith("[Pa]")
    assert "Pa" in ax.get_ylabel() and "geometry" not in ax.get_ylabel()


def test_dimensionless_labels_keep_sigma_star(active_result):
    ax = plotting.plot_flow_curves(active_result)
    assert ax.get_xlabel() == r"$\sigma^*$" and ax.get_ylabel() == r"$\eta_r$"
    ax = plotting.plot_perturbation(active_result)
    assert ax.get_xlabel() == r"$\sigma_a^*$" and ax.get_ylabel() == r"$g(\sigma_a^*)$"
    g = ScalingModel("ramaswamy", "per_phi", "stretched_exp", phis=(0.5,)).pieces["perturbation"]
    assert g.formula_for(r"$\sigma_a^*$") in ax.lines[0].get_label()          # the formula in the axis' own symbol
    ax = plotting.plot_collapse(active_result)
    assert ax.get_xlabel() == r"$x = f(\sigma^*)\,C(\phi)\,g(\sigma_a^*)\,/\,(\phi_0-\phi)$"
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert r"$\sigma_a^*$ = 100" in legend


def test_onset_figure_draws_the_additive_curve(volts_result, volts_export, tmp_path):
    ax = plotting.plot_perturbation(volts_result, data=volts_export)
    assert ax.get_xlabel() == "acoustic_voltage [V]"
    assert ax.get_ylabel() == ("onset $\\sigma_{total} = \\sigma_0 + \\sigma_a$ [Pa]\n"
                               f"(geometry factor {(50 / 19) ** 3:.4g} applied)")
    line = ax.lines[0]
    V = line.get_xdata()
    assert V.min() == 0.0 and V.max() == pytest.approx(1.3 * 3.0)
    # the curve is the model's onset sigma0 + s_a V^2 (exact arithmetic up to rounding)
    np.testing.assert_allclose(line.get_ydata(), 2.0 + 0.5 * V**2, rtol=1e-12)
    formula = ScalingModel("ramaswamy", "linear", "additive_voltage").pieces["perturbation"].formula
    assert formula in line.get_label() and "s_a = 0.5" in line.get_label()
    # f is drawn at each voltage, shifted to sigma0 + s_a V^2: f = exp(-1) at the onset stress
    ax_f = plotting.plot_onset(volts_result, data=volts_export)
    curves = [ln for ln in ax_f.lines if ln.get_label().startswith("acoustic_voltage = ")]
    assert [ln.get_label() for ln in curves] == [f"acoustic_voltage = {v:g} V" for v in VOLTS]
    for v, ln in zip(VOLTS, curves):
        onset = 2.0 + 0.5 * v**2
        f_at = np.interp(np.log(onset), np.log(ln.get_xdata()), ln.get_ydata())
        assert f_at == pytest.approx(np.exp(-1.0), abs=5e-3)       # 300 log-spaced points: interpolation error
    _saved(ax.figure, tmp_path, "onset_volts")
    _saved(ax_f.figure, tmp_path, "f_volts")


def test_onset_figure_of_the_free_onsets_per_level(volts_result, volts_export, tmp_path):
    """Per-level onsets as points with error bars, over the fitted curve of the additive form."""
    levels = VOLTS[1:]
    model = ScalingModel("ramaswamy", "per_phi", "onset_per_level", phis=VOLT_PHIS, levels=levels)
    params = {**_volts_params(), **{f"sigma_a_{i + 1}": 0.5 * v**2 for i, v in enumerate(levels)}}
    params.pop("s_a")
    per_level = _in_volts(exact_result(model, params, volts_result["phi"].values, volts_result["sigma"].values,
                                       volts_result["perturbation"].values, stress_name="sigma", stderr_fraction=0.05))
    ax = plotting.plot_perturbation(per_level, data=volts_export)
    bars = ax.containers[0]
    x, y = bars.lines[0].get_data()
    np.testing.assert_allclose(x, VOLTS)
    np.testing.assert_allclose(y, 2.0 + 0.5 * np.array(VOLTS) ** 2, rtol=1e-12)
    # error bar: the standard error of sigma0 + sigma_a_i, uncorrelated here (identity correlation)
    segments = bars.lines[2][0].get_segments()
    half = np.array([(s[1][1] - s[0][1]) / 2 for s in segments])
    se = 0.05 * np.array([2.0] + [0.5 * v**2 for v in levels])
    np.testing.assert_allclose(half, np.r_[se[0], np.sqrt(se[0] ** 2 + se[1:] ** 2)], rtol=1e-9)
    ax = plotting.plot_perturbation(volts_result, data=volts_export, per_level=per_level)
    assert len(ax.containers) == 1 and ax.lines[0].get_label().startswith(r"$\sigma_0$")
    _saved(ax.figure, tmp_path, "onset_both")
    with pytest.raises(ValueError, match="onset_per_level"):
        plotting.plot_perturbation(volts_result, per_level=volts_result)


@pytest.mark.parametrize("form, extra, shift", [
    ("onset_shift", {"k_onset": 0.7}, lambda P: 0.7 * P),
    ("additive_power", {"s_a": 0.5, "p_a": 1.5}, lambda P: 0.5 * P**1.5),
    ("additive_voltage", {"s_a": 0.5}, lambda P: 0.5 * P**2),
])
def test_onset_figure_of_each_additive_form(form, extra, shift):
    model = ScalingModel("wyart_cates", "linear", form)
    params = {"sigma0": 2.0, "beta": 1.0, **extra, "phi0": 0.64, "c1": 0.3, "c0": -0.1, "F0": 1.0}
    ax = plotting.plot_perturbation((model, params), sigma_a_range=(0.0, 4.0))
    P = ax.lines[0].get_xdata()
    np.testing.assert_allclose(ax.lines[0].get_ydata(), 2.0 + shift(P), rtol=1e-12)
    assert model.pieces["perturbation"].formula_for("P") in ax.lines[0].get_label()     # written with the axis' name
    assert ax.get_xlabel() == "P" and ax.get_ylabel().startswith(r"onset $\sigma^*_{total}")   # no data: sigma*, P


def test_free_onset_without_an_error_is_drawn_as_not_determined(volts_result):
    levels = VOLTS[1:]
    model = ScalingModel("ramaswamy", "per_phi", "onset_per_level", phis=VOLT_PHIS, levels=levels)
    params = {**_volts_params(), **{f"sigma_a_{i + 1}": 0.5 * v**2 for i, v in enumerate(levels)}}
    params.pop("s_a")
    per_level = _in_volts(exact_result(model, params, volts_result["phi"].values, volts_result["sigma"].values,
                                       volts_result["perturbation"].values, stress_name="sigma"))
    stderr = per_level["stderr"].values.copy()
    stderr[list(per_level["parameter"].values).index("sigma_a_3")] = np.nan     # the data do not fix the top onset
    per_level["stderr"] = ("parameter", stderr)
    ax = plotting.plot_perturbation(per_level)
    x, _ = ax.containers[0].lines[0].get_data()
    np.testing.assert_allclose(x, VOLTS[:3])                                    # error bars only where determined
    open_ = next(ln for ln in ax.lines if "not determined" in ln.get_label())
    np.testing.assert_allclose(open_.get_xdata(), [3.0])
    assert open_.get_markerfacecolor() == "none"
