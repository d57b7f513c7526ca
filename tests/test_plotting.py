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
