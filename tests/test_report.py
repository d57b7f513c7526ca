"""``scalingrheo demo`` and scalingrheo.report: shipped data -> figures, result files and report.md."""

from __future__ import annotations

import json
import re
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from data_schema import FLOW_CURVES, RUN, read_dataset, write_dataset
from scalingrheo import plotting
from scalingrheo.cli import main
from scalingrheo.data.make_synthetic_data import COMMAND, make_synthetic_flow_curves
from scalingrheo.data import SYNTHETIC_DATA, load_flow_curves
from scalingrheo.report import Report, make_report
from scalingrheo.synthetic import make_flow_curves, paper_truth, ragged_stress_grid

SYNTHETIC_FIGURES = ("flow_curves", "activity_scans", "force_chains", "collapse", "cardy", "anisotropy", "onset_f",
                     "perturbation_g", "phase_diagrams")
# the simulator-made default set carries contact numbers and orthogonal-superposition scans that
# dethicken, so its fit has a g (docs/validation.md section 6) and a g figure
SHIPPED_FIGURES = SYNTHETIC_FIGURES + ("contacts_sigma", "contacts_sigma_a")
# the simulator-made activity set: its activity thickens, so its fit has no g (docs/validation.md
# 4.3) and there is no g figure
ACTIVITY_FIGURES = tuple(f for f in SHIPPED_FIGURES if f != "perturbation_g")
RESULT_FILES = ("FIT.nc", "FIT.csv", "FIT.json", "cardy.json", "cardy_delta_vs_x_c.csv", "cardy_local_slopes.csv",
                "phase_diagram.nc", "phase_diagram_lines.csv", "phase_diagram.json")


@pytest.fixture(scope="module")
def shipped_demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo_shipped")
    assert main(["demo", "-o", str(out), "--quick", "--quiet", "--bootstrap", "3"]) == 0
    return out


@pytest.fixture(scope="module")
def activity_demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo_activity")
    assert main(["demo", "--activity", "-o", str(out), "--quick", "--quiet", "--bootstrap", "0"]) == 0
    return out


@pytest.fixture(scope="module")
def synthetic_demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo_synthetic")
    assert main(["demo", "--synthetic", "-o", str(out), "--quick", "--quiet", "--bootstrap", "3"]) == 0
    return out


def _table_rows(text: str, header_start: str) -> dict[str, list[str]]:
    """Rows of the Markdown table whose header begins with ``header_start``, by first cell."""
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(header_start))
    rows = {}
    for line in lines[start + 2:]:
        if not line.startswith("|"):
            break
        cells = [c.strip() for c in line.strip("|").split("|")]
        rows[cells[0]] = cells[1:]
    return rows


# --------------------------------------------------------------------------------------------
# the demo on the shipped data
# --------------------------------------------------------------------------------------------
def test_demo_on_shipped_data_writes_every_figure_file_and_the_report(shipped_demo):
    for name in SHIPPED_FIGURES:
        png = shipped_demo / "figures" / f"{name}.png"
        assert png.stat().st_size > 5000, name
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    for name in RESULT_FILES:
        assert (shipped_demo / name).stat().st_size > 0, name
    text = (shipped_demo / "report.md").read_text()
    linked = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text)
    assert sorted(Path(p).stem for p in linked) == sorted(SHIPPED_FIGURES)
    for rel in linked:                       # relative paths that resolve from the report's directory
        assert not Path(rel).is_absolute() and (shipped_demo / rel).exists()
    assert "SYNTHETIC" not in text and "scalingrheo simulator" in text
    assert "make_default_data build-osp" in text              # the commands that made the data
    assert "orthogonal superposition (OSP)" in text and "activity thickens" in text   # which perturbation, and why
    assert "g(osp_rate)" in text and "| osp_rate |" in text
    assert "g = exp[-(osp_rate/sigma_a0)^alpha]" in text     # the assumed g is the fitted form, in the data's name
    # the shipped data stop near x = 0.5: the phase section says its phi_mu is an extrapolation
    assert "extrapolations of the fitted form beyond the data" in text.split("## Phase diagrams")[1]
    # sigma_a* only in the set's own note, which is quoted (it says why the perturbation is not activity)
    notes = text.index("\n## Notes\n")
    assert "sigma_a*" not in text[:notes] and "sigma_a*" not in text[text.index("\n## Files\n"):]
    result = read_dataset(shipped_demo / "FIT.nc", "collapse_result")
    assert "stderr_bootstrap" in result
    assert json.loads(result.attrs["model"])["perturbation"] is not None
    phase = json.loads((shipped_demo / "phase_diagram.json").read_text())
    assert len(phase["phi_J_at_largest_stress"]) == 2      # the phase diagram at two perturbation levels
    low, high = (phase["phi_J_at_largest_stress"][k] for k in sorted(phase["phi_J_at_largest_stress"], key=float))
    assert high > low                                        # g < 1 moves the jamming line to larger phi


def test_demo_on_the_activity_set_says_why_it_has_no_g(activity_demo):
    names = sorted(p.stem for p in (activity_demo / "figures").glob("*.png"))
    assert names == sorted(ACTIVITY_FIGURES)
    text = (activity_demo / "report.md").read_text()
    assert "make_default_data build" in text and "lie on rising branches" in text   # why there is no g
    assert "| sigma_a* |" in text


def test_demo_on_the_synthetic_set_says_so_and_draws_no_contacts(synthetic_demo):
    names = sorted(p.stem for p in (synthetic_demo / "figures").glob("*.png"))
    assert names == sorted(SYNTHETIC_FIGURES)
    text = (synthetic_demo / "report.md").read_text()
    assert "SYNTHETIC" in text and COMMAND in text and "no contact-number figures" in text


@pytest.mark.parametrize("which", ["shipped", "synthetic"])
def test_report_numbers_are_those_of_the_fit_cardy_and_phase_files(which, request):
    demo = request.getfixturevalue(f"{which}_demo")
    text = (demo / "report.md").read_text()
    fit = json.loads((demo / "FIT.json").read_text())
    rows = _table_rows(text, "| parameter |")
    assert set(rows) == set(fit["parameters"])
    for name, cells in rows.items():
        par = fit["parameters"][name]
        assert float(cells[0]) == pytest.approx(par["value"], rel=1e-5), name
        assert float(cells[1]) == pytest.approx(par["stderr"], rel=1e-5), name
        if par["stderr_bootstrap"] is None:
            assert cells[2] == "—"
        else:
            assert float(cells[2]) == pytest.approx(par["stderr_bootstrap"], rel=1e-5), name
    if which == "synthetic":               # the generating values, from the file's provenance
        truth = json.loads(load_flow_curves(synthetic=True)[0].attrs["provenance"])["params"]
        for name, cells in rows.items():
            assert float(cells[-1]) == pytest.approx(truth[name], rel=1e-5), name
    stats = fit["statistics"]
    assert re.search(rf"Points fitted: {stats['n_data']}; free parameters: {stats['n_varys']}", text)
    redchi = float(re.search(r"reduced chi-square ([0-9.eE+-]+)", text).group(1))
    assert redchi == pytest.approx(stats["redchi"], rel=1e-3)
    S = float(re.search(r"Houdayer-Hartmann S = ([0-9.eE+-]+)", text).group(1))
    assert S == pytest.approx(fit["quality"]["houdayer_hartmann"], rel=1e-3)

    cardy = json.loads((demo / "cardy.json").read_text())
    near = _table_rows(text, "| power law |")["near x_c (delta)"]
    if cardy["delta"] is None:            # not determined (no point within x_c/2): the report says so
        assert near[0] == "—" and "delta is not determined" in text
    else:
        assert float(near[0]) == pytest.approx(cardy["delta"], rel=1e-3)
    assert int(near[3]) == cardy["near"]["n_points"]

    phase = json.loads((demo / "phase_diagram.json").read_text())
    phi0 = float(re.search(r"phi0 = ([0-9.]+), phi_mu", text).group(1))
    assert phi0 == pytest.approx(phase["phi0"], rel=1e-3) and phi0 == pytest.approx(fit["parameters"]["phi0"]["value"], rel=1e-3)
    levels = _table_rows(text, "| sigma_a* |" if which == "synthetic" else "| osp_rate |")
    assert len(levels) == 2 and min(float(k) for k in levels) == 0.0
    if which == "synthetic":
        assert sorted(float(k) for k in levels) == [0.0, 150.0]
    for level, cells in levels.items():
        assert float(cells[0]) == pytest.approx(phase["phi_J_at_largest_stress"][str(float(level))], rel=1e-3)
        # with the spread of the fit's ensemble beside it: a phase line is never a bare number
        if cells[1] != "not determined":       # fewer than 95 % of the ensemble reach x_c: said in words
            lo, hi = (float(v) for v in cells[1].split("-"))
            assert 0 < lo < hi < 1
    assert "95 % of the fit's ensemble" in text.split("## Phase diagrams")[1].split("\n\n")[1]


@pytest.fixture(scope="module")
def activity_and_osp_reports(tmp_path_factory):
    """report.md of the shipped activity set, and of the same numbers relabelled as OSP scans."""
    flow, label = load_flow_curves(shipped="activity")
    osp = flow.rename({"sigma_a_star": "perturbation"})
    osp.attrs["perturbation_name"] = "osp_rate"
    osp["perturbation"].attrs["units"] = "1"
    texts = []
    for ds in (flow, osp):
        out = tmp_path_factory.mktemp("report")
        texts.append(make_report(ds, out, bootstrap=0, progress=False, grid=30, data_label=label).report_path.read_text())
    return texts


def test_the_report_names_the_perturbation_as_the_set_does(activity_and_osp_reports):
    activity, osp = (text.splitlines() for text in activity_and_osp_reports)
    # activity: sigma_a* in the fit formula, the phase table, the captions, the assumptions and the
    # note that says why only sigma_a* = 0 is drawn (the activity thickens: no g)
    for words in ("g(sigma_a*)/(phi0 - phi)", "phi_J(sigma* -> inf, sigma_a* = 0)", "| sigma_a* | phi_J at",
                  "### Flow curves eta_r(sigma*) at sigma_a* = 0", "### eta_r against sigma_a* at fixed sigma*",
                  "along each activity scan", "only the sigma_a* = 0 phase diagram is drawn",
                  "no perturbation fitted (g = 1)"):
        assert any(words in line for line in activity), words
    # the assumptions are the fit's own forms: this fit has no g, so no line gives one
    assert not any("g = exp" in line for line in activity)
    # OSP: the same fit of the same numbers, so every line is the activity line with the name
    # swapped, written so from the start (also the notes the report adds), apart from the time it
    # was made and the data section's variable name; no line says sigma_a*
    assert not any("sigma_a*" in line for line in osp)
    assert len(osp) == len(activity)
    differ = [(a, o) for a, o in zip(activity, osp) if not a.startswith("Made ")
              and a.replace("sigma_a*", "osp_rate").replace("activity scan", "perturbation scan") != o]
    assert len(differ) == 1, differ
    assert differ[0][0].endswith("; sigma_a_star from 0 to 200") and differ[0][1].endswith("; perturbation from 0 to 200")


def test_make_report_on_a_subset_of_the_synthetic_set(tmp_path):
    # the file's provenance lists six phis, the fit has three: no comparison column, no error
    flow, label = load_flow_curves(synthetic=True)
    phis = np.unique(flow["phi"].values)
    subset = flow.isel(point=np.flatnonzero(np.isin(flow["phi"].values, phis[::2])))
    report = make_report(subset, tmp_path, bootstrap=0, progress=False, grid=30, data_label=label)
    text = report.report_path.read_text()
    assert len(report.fit.model.phis) == 3 and "| parameter |" in text and "used to make the data" not in text


def test_make_report_returns_read_only_results(tmp_path):
    flow, label = load_flow_curves(synthetic=True)
    report = make_report(flow, tmp_path, bootstrap=0, progress=False, grid=40, data_label=label)
    assert isinstance(report, Report)
    assert report.report_path == tmp_path / "report.md" and report.report_path.exists()
    assert report.fit.params["phi0"] == pytest.approx(report.phase_diagram.phi0)
    assert list(report.phase_diagram.sigma_a_star) == [0.0, 150.0]
    assert all(Path(p).exists() for p in report.figures + report.files)
    with pytest.raises(AttributeError):
        report.fit = None
    # no run given to make_report itself: no force-chain picture, and a note says so
    assert not (tmp_path / "figures" / "force_chains.png").exists()
    assert any("force-chain" in n for n in report.notes)


# --------------------------------------------------------------------------------------------
# the shipped data
# --------------------------------------------------------------------------------------------
def test_shipped_synthetic_set_is_valid_small_and_remade_by_its_command():
    path = resources.files("scalingrheo.data").joinpath(SYNTHETIC_DATA)
    with resources.as_file(path) as real:
        assert real.stat().st_size < 5e6
        flow = read_dataset(real, "flow_curves")
    FLOW_CURVES.validate(flow)
    prov = json.loads(flow.attrs["provenance"])
    assert prov["synthetic"] is True and prov["command"] == COMMAND
    assert "SYNTHETIC" in flow.attrs["origin"]
    phi, s, sa = (np.asarray(flow[n].values, dtype=float) for n in ("phi", "sigma_star", "sigma_a_star"))
    assert phi.min() == pytest.approx(0.50) and phi.max() == pytest.approx(0.565)
    assert np.isinf(s).sum() == np.unique(phi).size                     # sigma* = inf on every curve
    assert s[np.isfinite(s)].min() < 0.02 and s[np.isfinite(s)].max() > 50
    assert sa.max() == pytest.approx(200) and np.all(s[sa > 0] == pytest.approx(7.29))
    # the command remakes the file (apart from the creation time), to rtol 1e-10: the stress grid
    # (geomspace) and the viscosities (exp and powers) are computed, and their last bit differs
    # between numpy builds (sigma* = 0.09635831700629084 against ...083 on numpy 2.4.6), while a
    # changed grid, model, seed or noise level moves values by the 1-3 % noise or more
    again = make_synthetic_flow_curves()
    for name in ("phi", "sigma_star", "sigma_a_star", "eta_r", "eta_r_err"):
        np.testing.assert_allclose(again[name].values, flow[name].values, rtol=1e-10, atol=0, err_msg=name)
    readme = (Path(str(resources.files("scalingrheo.data"))) / "README.md").read_text()
    assert COMMAND in readme and "SYNTHETIC" in readme


def test_readme_main_job_installs_the_package_alone():
    # a new user's first command: the package without the test extras, then the demo
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    main_job = [line for line in readme.splitlines() if "scalingrheo demo -o demo" in line]
    assert len(main_job) == 1 and "pip install -e . &&" in main_job[0] and "[" not in main_job[0]
    assert "from scalingrheo.data import load_flow_curves" in readme


# --------------------------------------------------------------------------------------------
# a user's file without a perturbation axis, with contact numbers
# --------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def passive_file(tmp_path_factory):
    phis = (0.50, 0.53, 0.56)
    model, params = paper_truth("per_phi", phis=phis, perturbation=None)
    flow = make_flow_curves(params, model, phis=phis, sigma_star=ragged_stress_grid(phis, 12, 1e-2, 1e2, seed=4),
                            sigma_a_star=None, noise=0.03, seed=5)
    sigma = np.asarray(flow["sigma_star"].values, dtype=float)
    data = {n: flow[n].values for n in flow.data_vars}
    data["n_fc"] = 4.0 * np.exp(-0.25 / sigma)          # any smooth rise with the stress, for the figure
    attrs = {k: v for k, v in flow.attrs.items() if k not in ("schema", "schema_version")}
    path = tmp_path_factory.mktemp("user") / "my flow curves.nc"
    return write_dataset(FLOW_CURVES.build(data, attrs), path)


def test_demo_on_a_user_file_without_perturbation(passive_file, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["demo", str(passive_file), "-o", str(out), "--quick", "--sigma-a", "0", "150"]) == 0
    printed = capsys.readouterr().out
    assert str(passive_file) in printed and "houdayer" in printed.lower()
    figures = {p.stem for p in (out / "figures").glob("*.png")}
    assert {"flow_curves", "contacts_sigma", "collapse", "cardy", "anisotropy", "onset_f", "phase_diagrams"} <= figures
    assert not figures & {"perturbation_g", "activity_scans", "contacts_sigma_a", "force_chains"}
    phase = json.loads((out / "phase_diagram.json").read_text())
    assert list(phase["region_fractions"]) == ["0.0"]
    text = (out / "report.md").read_text()
    assert str(passive_file) in text and "only the sigma_a* = 0 phase diagram" in text
    assert sorted(float(k) for k in _table_rows(text, "| sigma_a* |")) == [0.0]
    assert "sigma_a0" not in _table_rows(text, "| parameter |")


def test_demo_on_a_missing_file_fails_with_the_path(tmp_path, capsys):
    assert main(["demo", str(tmp_path / "nope.nc"), "-o", str(tmp_path / "o"), "--quick"]) == 2
    assert "nope.nc" in capsys.readouterr().err


# --------------------------------------------------------------------------------------------
# contact numbers and force chains
# --------------------------------------------------------------------------------------------
def test_plot_contacts_draws_one_curve_per_phi_and_one_per_scan(flow_curves):
    ax = plotting.plot_contacts(flow_curves, against="stress")
    # sigma_a* = 0 points with finite stress: phi 0.50 (one) and 0.55 (two) -> two curves
    assert len(ax.containers) == 2
    drawn = sorted(np.concatenate([c.lines[0].get_ydata() for c in ax.containers]).tolist())
    assert drawn == [0.2, 0.5, 2.0]
    with pytest.raises(ValueError, match="3 or more perturbation levels"):
        plotting.plot_contacts(flow_curves, against="perturbation")
    no_nfc = flow_curves.drop_vars("n_fc")
    with pytest.raises(ValueError, match="no n_fc"):
        plotting.plot_contacts(no_nfc)


def _snapshot_run(run_dataset, position, radius, bond_i, bond_j, force, box_length):
    data = {str(n): v.values for n, v in run_dataset.variables.items() if v.dims == ("time",)}
    data.update(position=position, radius=radius, bond_i=bond_i, bond_j=bond_j, bond_force=force)
    attrs = {k: v for k, v in run_dataset.attrs.items() if k not in ("schema", "schema_version")}
    attrs.update(N=len(radius), box_length=box_length)
    return RUN.build(data, attrs)


def _drawn_segments(ax):
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    collections = [c for c in ax.collections if isinstance(c, Line3DCollection)]
    assert len(collections) == 1
    return collections[0]


def test_plot_force_chains_leaves_out_bonds_across_the_boundaries(run_dataset):
    L = 10.0
    position = np.array([
        [2.0, 2.0, 2.0], [4.2, 2.0, 2.0],      # 0-1 direct
        [0.4, 5.0, 5.0], [9.3, 5.0, 5.0],      # 2-3 across the x face
        [6.0, 0.3, 5.0], [3.5, 9.4, 5.0],      # 4-5 across the Lees-Edwards y faces (x shifted by the offset)
        [5.0, 5.0, 8.0], [5.0, 5.0, 9.9],      # 6-7 direct, close to the z face
        [5.0, 7.0, 0.2], [5.0, 7.0, 9.5],      # 8-9 across the z face
    ])
    radius = np.array([1.0, 1.4] * 5)
    run = _snapshot_run(run_dataset, position, radius, [0, 2, 4, 6, 8], [1, 3, 5, 7, 9], [1.0, 2.0, 3.0, 4.0, 5.0], L)
    ax = plotting.plot_force_chains(run)
    lines = _drawn_segments(ax)
    assert len(lines.get_array()) == 2
    np.testing.assert_array_equal(lines.get_array(), [1.0, 4.0])           # coloured by the direct bonds' forces
    segments, force, n_wrapped = plotting.force_chain_segments(run)
    np.testing.assert_array_equal(segments, [[position[0], position[1]], [position[6], position[7]]])
    assert n_wrapped == 3 and "3 across the boundary not drawn" in ax.get_title()
    assert len(ax.figure.axes) == 2                                         # the 3D axes and the colour bar


def test_force_chain_segments_match_brute_force_minimum_image(run_dataset):
    rng = np.random.default_rng(11)
    L, n = 12.0, 120
    position = rng.uniform(0, L, size=(n, 3))
    radius = np.where(np.arange(n) % 2, 1.4, 1.0)
    bonds, direct = [], []
    for i in range(n):                               # O(N^2): every pair within contact range of an image
        for j in range(i + 1, n):
            d = position[j] - position[i]
            image = d - L * np.round(d / L)
            if np.linalg.norm(image) < radius[i] + radius[j]:
                bonds.append((i, j))
                direct.append(np.allclose(image, d))
    bonds = np.array(bonds)
    run = _snapshot_run(run_dataset, position, radius, bonds[:, 0], bonds[:, 1], rng.uniform(0, 5, len(bonds)), L)
    segments, force, n_wrapped = plotting.force_chain_segments(run)
    assert len(segments) == sum(direct) and n_wrapped == len(direct) - sum(direct)
    assert 0 < sum(direct) < len(direct)             # the random case has both kinds
    ax = plotting.plot_force_chains(run)
    assert len(_drawn_segments(ax).get_array()) == sum(direct)


def test_plot_force_chains_needs_a_snapshot(run_dataset):
    bare = run_dataset.drop_vars(["position", "radius", "bond_i", "bond_j", "bond_force"])
    with pytest.raises(ValueError, match="no configuration snapshot"):
        plotting.plot_force_chains(bare)
