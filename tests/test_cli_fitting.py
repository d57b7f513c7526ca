"""End to end: ``scalingrheo fit``, ``cardy`` and ``phase-diagram`` on a small synthetic flow-curve set."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
import xarray as xr

from data_schema import read_dataset, write_dataset
from scalingrheo.cli import main
from scalingrheo.synthetic import PAPER_X_C, make_flow_curves, paper_truth, ragged_stress_grid

PHIS = (0.50, 0.53, 0.56)


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    return tmp_path_factory.mktemp("cli_fitting")


@pytest.fixture(scope="module")
def flow_path(workdir):
    model, params = paper_truth("per_phi", phis=PHIS)
    flow = make_flow_curves(params, model, phis=PHIS, sigma_star=ragged_stress_grid(PHIS, 12, 1e-2, 1e2, seed=2),
                            sigma_a_star=[0.0, 50.0, 100.0, 150.0], noise=0.02, seed=3)
    return write_dataset(flow, workdir / "flow.nc")


@pytest.fixture(scope="module")
def fit_path(workdir, flow_path):
    out = workdir / "fit" / "FIT.nc"
    rc = main(["fit", str(flow_path), "-o", str(out), "--fix", "w=1", "--bound", "delta=1:3", "--x-c", str(PAPER_X_C),
               "--figures", str(workdir / "figs"), "--bootstrap", "3"])
    assert rc == 0
    return out


def test_fit_writes_result_table_json_and_figures(fit_path, workdir, capsys):
    result = read_dataset(fit_path, "collapse_result")
    assert result.attrs["x_c"] == pytest.approx(PAPER_X_C)
    table = pd.read_csv(fit_path.with_suffix(".csv"), index_col=0)
    assert set(table.index) >= {"sigma0", "beta", "sigma_a0", "alpha", "phi0", "C_0", "C_2", "delta", "w"}
    assert table.loc["w", "value"] == 1.0 and not table.loc["w", "vary"]
    assert 1.0 <= table.loc["delta", "value"] <= 3.0
    payload = json.loads(fit_path.with_suffix(".json").read_text())
    assert payload["parameters"]["w"]["stderr"] is None          # fixed: no error, null not NaN
    assert payload["parameters"]["sigma0"]["upper"] == "inf"
    # (with 3 curves few replicates converge; only the bookkeeping is checked here)
    assert "bootstrap over whole phi curves" in payload["uncertainty"] and "bootstrap" in table.columns
    assert "stderr_bootstrap" in result
    assert np.isfinite(payload["quality"]["houdayer_hartmann"])
    assert payload["parameters_in_gauge"]["C_0"] == pytest.approx(payload["parameters"]["C_0"]["value"] * PAPER_X_C)
    # the truth is recovered roughly from 2 % noise
    assert table.loc["phi0", "value"] == pytest.approx(0.64, abs=0.01)
    assert table.loc["sigma_a0", "value"] == pytest.approx(125, rel=0.15)
    for name in ("collapse", "anisotropy", "onset_f", "perturbation_g", "flow_curves", "perturbation_scans"):
        assert (workdir / "figs" / f"{name}.png").stat().st_size > 5000


def test_fit_prints_table_and_quality(flow_path, workdir, capsys):
    out = workdir / "fit2" / "FIT.nc"
    rc = main(["fit", str(flow_path), "-o", str(out), "--anisotropy", "linear", "--crossover", "asymptote", "--no-figures",
               "--fix", "sigma0=0.25", "beta=1"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "asymptote crossover, linear C" in text
    assert "95 % interval" in text and "c1" in text and "houdayer_hartmann" in text
    assert not (workdir / "fit2" / "FIT_figures").exists()
    table = pd.read_csv(out.with_suffix(".csv"), index_col=0)
    assert table.loc["sigma0", "value"] == 0.25 and table.loc["beta", "value"] == 1.0     # both --fix values taken
    assert not table.loc["sigma0", "vary"] and not table.loc["beta", "vary"]


def test_cardy_command(fit_path, workdir, capsys):
    out = workdir / "cardy"
    rc = main(["cardy", str(fit_path), "-o", str(out), "--xc-range", "24", "26", "--n-xc", "11"])
    assert rc == 0
    summary = json.loads((out / "cardy.json").read_text())
    assert summary["x_c"] == pytest.approx(PAPER_X_C)
    # these data stop at x ~ 0.36 x_c: the "near" power law would only measure the far branch (slope ~ -2),
    # so delta is reported as not determined (null), with the reason
    assert summary["delta"] is None and not summary["delta_determined"] and "x_c" in summary["delta_note"]
    assert summary["near"]["xi_low"] * summary["x_c"] > 1.0
    assert summary["far"]["slope"] == pytest.approx(-2.0, abs=0.05)
    table = pd.read_csv(out / "cardy_delta_vs_x_c.csv")
    assert len(table) == 12                                      # 11 values plus the fitted x_c
    assert np.isclose(table["x_c"], PAPER_X_C).sum() == 1
    assert (out / "cardy.png").stat().st_size > 5000
    assert "delta not determined" in capsys.readouterr().out


def test_phase_diagram_from_fit(fit_path, workdir):
    out = workdir / "phase"
    rc = main(["phase-diagram", str(fit_path), "--sigma-a", "0", "150", "-o", str(out), "--grid", "40"])
    assert rc == 0
    ds = xr.load_dataset(out / "phase_diagram.nc", engine="h5netcdf")
    assert ds["regions"].shape == (2, 40, 40)
    assert set(np.unique(ds["regions"].values)) <= {0, 1, 2, 3, 4}      # 4: DST possible (not determined)
    lines = pd.read_csv(out / "phase_diagram_lines.csv")
    assert len(lines) == 80 and {"phi_J", "phi_dst", "phi_dst_asymptote"} <= set(lines.columns)
    assert np.all(lines["phi_J"] <= ds.attrs["phi0"] + 1e-12)
    assert (out / "phase_diagram.png").stat().st_size > 5000


def test_phase_diagram_from_the_paper(workdir):
    out = workdir / "paper"
    rc = main(["phase-diagram", "--paper", "--sigma-a", "0", "150", "-o", str(out), "--grid", "60"])
    assert rc == 0
    info = json.loads((out / "phase_diagram.json").read_text())
    assert info["phi0"] == 0.64 and info["phi_mu"] == pytest.approx(0.58, abs=1e-12)
    assert info["x_c"] == pytest.approx(25.0967, abs=1e-3)
    assert "assumed" in info["assumed"]
    f0, f150 = info["region_fractions"]["0.0"], info["region_fractions"]["150.0"]
    assert 0 < f150["shear jamming"] < f0["shear jamming"]
    for name in ("phase_diagram", "phase_diagram_sigma_a_0", "phase_diagram_sigma_a_150"):
        assert (out / f"{name}.png").stat().st_size > 5000
    # x_c given directly instead of phi_mu
    rc = main(["phase-diagram", "--paper", "--x-c", "30", "-o", str(out), "--grid", "30", "--name", "xc30"])
    assert rc == 0
    info = json.loads((out / "xc30.json").read_text())
    assert info["x_c"] == 30 and info["phi_mu"] == pytest.approx((30 * 0.64 + 2.85) / (30 + 7.51))


def test_errors_are_reported_not_raised(flow_path, workdir, capsys):
    assert main(["fit", str(flow_path), "-o", str(workdir / "bad.nc"), "--fix", "delta"]) == 2
    assert "--fix expects NAME=VALUE" in capsys.readouterr().err
    assert main(["fit", str(flow_path), "-o", str(workdir / "bad.nc"), "--bound", "delta=3:1"]) == 2
    assert "LO < HI" in capsys.readouterr().err
    assert main(["phase-diagram", "-o", str(workdir)]) == 2
    assert "--paper" in capsys.readouterr().err
    assert main(["cardy", str(workdir / "missing.nc")]) == 2
    assert "no such file" in capsys.readouterr().err


def test_no_perturbation_axis_refuses_sigma_a(workdir, capsys):
    model, params = paper_truth("per_phi", phis=PHIS, perturbation=None)
    flow = make_flow_curves(params, model, phis=PHIS, sigma_star=ragged_stress_grid(PHIS, 12, 1e-2, 1e2), noise=0.02, seed=4)
    data = write_dataset(flow, workdir / "passive.nc")
    fit = workdir / "passive_fit.nc"
    assert main(["fit", str(data), "-o", str(fit), "--fix", "w=1", "--no-figures"]) == 0
    capsys.readouterr()
    assert main(["phase-diagram", str(fit), "--sigma-a", "0", "150", "-o", str(workdir / "p")]) == 2
    assert "no perturbation axis" in capsys.readouterr().err
    assert main(["phase-diagram", str(fit), "--sigma-a", "0", "-o", str(workdir / "p"), "--grid", "20"]) == 0
