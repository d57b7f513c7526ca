"""Execute every notebook in notebooks/ (quick mode) and check the numbers each one prints.

Each notebook's last cell prints ``NOTEBOOK_RESULT {json}``; the checks below compare those numbers
with what the physics or the construction of the inputs says they must be. The notebooks run with
``SCALINGRHEO_NOTEBOOK_QUICK=1`` (toy sizes) in a fresh temporary working directory, with the
``python3`` kernel that ipykernel provides for the running interpreter.
"""

from __future__ import annotations

import importlib.util
import json
import re
import math
import os
import sys
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOK_DIR = Path(__file__).resolve().parents[1] / "notebooks"
NOTEBOOKS = sorted(NOTEBOOK_DIR.glob("*.ipynb"))
# Seconds per cell: a guard against a hung kernel, not a speed test. The first cell that runs the
# simulator compiles its kernels when the Numba cache is cold (we measured 83 s of CPU on a fresh
# cache, 2026-12-17), and a loaded CI machine takes longer than that in wall time.
CELL_TIMEOUT = 900
MARKER = "NOTEBOOK_RESULT "


def _kernel_env(monkeypatch) -> None:
    # The kernel inherits the environment: quick mode, and the running interpreter's directory
    # first on PATH so that the "python3" kernel spec of this environment (a venv's own) is used.
    monkeypatch.setenv("SCALINGRHEO_NOTEBOOK_QUICK", "1")
    # No MPLBACKEND=Agg: the kernel must keep its inline backend so that figures become outputs.
    monkeypatch.delenv("MPLBACKEND", raising=False)
    monkeypatch.setenv("PATH", str(Path(sys.executable).parent) + os.pathsep + os.environ.get("PATH", ""))


def run_notebook(path: Path, cwd: Path) -> tuple[nbformat.NotebookNode, dict]:
    """Execute ``path`` in ``cwd``; return the executed notebook and its NOTEBOOK_RESULT payload."""
    nb = nbformat.read(path, as_version=4)
    client = NotebookClient(nb, kernel_name="python3", timeout=CELL_TIMEOUT, allow_errors=False,
                            resources={"metadata": {"path": str(cwd)}})
    client.execute()
    payloads = [o["text"] for cell in nb.cells if cell.cell_type == "code" for o in cell.get("outputs", [])
                if o.get("output_type") == "stream" and MARKER in o.get("text", "")]
    assert len(payloads) == 1, f"{path.name}: expected one {MARKER.strip()} line, found {len(payloads)}"
    line = next(ln for ln in payloads[0].splitlines() if ln.startswith(MARKER))
    return nb, json.loads(line[len(MARKER):])


def _errors(nb) -> list[str]:
    return [o.get("ename", "") for cell in nb.cells if cell.cell_type == "code"
            for o in cell.get("outputs", []) if o.get("output_type") == "error"]


def _figures(nb) -> int:
    return sum("image/png" in o.get("data", {}) for cell in nb.cells if cell.cell_type == "code"
               for o in cell.get("outputs", []))


def check_simulate_and_collapse(result: dict) -> None:
    # four quick-mode runs (three passive f_r plus one active), each one steady-state point
    assert result["n_runs"] == result["sim_points"] == 4
    eta_r, n_fc = result["sim_eta_r"], result["sim_n_fc"]
    assert all(math.isfinite(v) and v > 1.0 for v in eta_r), eta_r   # a dense suspension is more viscous than its solvent
    assert all(v >= 0.0 for v in n_fc), n_fc
    # shear thickening: sigma* = inf (f_r = 0, first run) is more viscous and more frictional
    # than the smallest stress (f_r = 1000, third run)
    assert eta_r[0] > eta_r[2] and n_fc[0] > n_fc[2]
    # the shipped simulator set: phi0 is its frictionless jamming point (0.664 +- 0.005 with the
    # bootstrap; the literature gives 0.64-0.66); its orthogonal-superposition points dethicken,
    # so they lie on falling branches and the fit uses them
    assert 0.63 < result["phi0"] < 0.70
    assert result["sigma0"] > 0 and result["n_perturbed"] >= 2
    assert result["n_perturbed_fitted"] >= max(2, result["n_perturbed"] // 2)


def check_fit_rheometer_csv(result: dict) -> None:
    truth = result["truth"]
    assert result["eta_units"] == "Pa s" and result["perturbation_units"] == "1/s"
    assert "line 11" in result["broken_error"] and "Viskositaet [mPa s]" in result["broken_error"]
    # parameters of the synthetic export come back (4 % noise, ~100 points)
    assert abs(result["phi0"] - truth["phi0"]) < 0.01
    for name, tolerance in (("sigma0", 0.3), ("sigma_a0", 0.15), ("beta", 0.25), ("alpha", 0.25)):
        assert abs(result[name] / truth[name] - 1) < tolerance, (name, result[name], truth[name])
    # far from x_c the Cardy plot has slope -2 (isotropic jamming exponent)
    assert abs(result["cardy_far_slope"] + 2.0) < 0.2


def check_phase_diagrams(result: dict) -> None:
    # paper_model's x_c is chosen so that phi_mu = 0.58 exactly, with phi0 = 0.64
    assert abs(result["paper_phi_mu"] - 0.58) < 1e-9 and result["paper_phi0"] == 0.64
    # activity only lowers g, so phi_J(inf, sigma_a) rises with sigma_a and stays below phi0
    values = result["phi_mu_paper"]
    assert all(b >= a - 1e-12 for a, b in zip(values, values[1:])), values
    assert values[-1] > values[0] and values[-1] < 0.645
    # the shipped simulator data: orthogonal superposition dethickens, the fit has a g(Gamma_dot) <= 1,
    # so phi_J(inf, Gamma_dot) starts at the fit's own phi_mu and rises with Gamma_dot
    fit_values = result["phi_mu_fit"]
    assert result["fit_has_g"] is True
    # phi_mu lies beyond the data and below phi0; where exactly rests on the fitted form beyond the data (the
    # report gives its band: docs/validation.md 6.2 compares it with the direct divergence of eta_r(phi))
    assert fit_values[0] == pytest.approx(result["fit_phi_mu"], abs=1e-9)
    assert result["largest_phi"] < fit_values[0] < result["fit_phi0"], (fit_values[0], result["fit_phi0"])
    assert all(b >= a - 1e-12 for a, b in zip(fit_values, fit_values[1:])) and fit_values[-1] > fit_values[0], fit_values
    area = result["dst_area_vs_sigma_a"]
    assert area[0] > 0 and area[-1] < area[0]
    # phi_mu targets 0.57 ... 0.60 set x_c; delta leaves phi_J alone but moves the DST edge down
    assert result["phi_J_inf_vs_x_c"] == pytest.approx([0.57, 0.58, 0.59, 0.60], abs=1e-9)
    assert result["phi_J_inf_vs_delta"] == pytest.approx([0.58] * 4, abs=1e-9)
    dst_from = result["dst_from_vs_delta"]
    assert all(b < a for a, b in zip(dst_from, dst_from[1:])), dst_from


def check_fit_rheocompass_export(result: dict) -> None:
    # the export: 25 intervals (5 pre-shears + 5 phi x 4 voltages), the 20 ramps of 16 points read
    assert result["tables_in_file"] == 25 and result["n_intervals"] == 20 and result["n_points"] == 320
    assert result["voltages"] == [0.0, 10.0, 20.0, 30.0]
    assert result["eta_units"] == "Pa s" and result["eta_reported_units"] == "mPa s" and result["perturbation_units"] == "V"
    # the data were made with sigma0 -> sigma0 + s_a V^2: that form has the lowest BIC; the
    # multiplicative g cannot move the onset with V and loses by far (measured: 538); the free
    # onset per level nests the additive one with two more parameters, so with noise alone it
    # gains too little chi-square to pay 2 ln n ~ 11.5 (measured: 11.1)
    delta_bic = result["delta_bic"]
    assert result["best"].endswith("/additive_voltage") and delta_bic["additive_voltage"] == 0.0
    assert delta_bic["stretched_exp"] > 50 and delta_bic["onset_per_level"] > 0
    # generating values within three standard errors of the fit (and 10 %) -- 3.5 % noise, 320 points
    fit, err, truth = result["fit"], result["stderr"], result["truth"]
    for name in ("sigma0", "s_a"):
        assert abs(fit[name] - truth[name]) < 3 * err[name] and abs(fit[name] / truth[name] - 1) < 0.1, (name, fit[name], err[name])
    assert abs(fit["phi0"] - truth["phi0"]) < 0.005 and abs(fit["delta"] - truth["delta"]) < 0.1
    assert abs(fit["beta"] - truth["beta"]) < 0.1
    # the free onsets over V^2 agree with s_a (the 10 V shift is only ~2 Pa against sigma0 = 5 Pa:
    # 20 % there; measured within 10 %)
    assert all(abs(v / truth["s_a"] - 1) < 0.2 for v in result["per_level_over_v2"]), result["per_level_over_v2"]
    assert abs(result["cardy_far_slope"] + 2.0) < 0.2
    # the voltage delays thickening: at 20 Pa jamming needs a larger phi at 30 V than at 0 V
    # (truth: 0.591 and 0.617), each close to the truth; at infinite stress the additive shift
    # no longer matters, so phi_mu is one value at both voltages (truth 0.580)
    phi_j, phi_j_truth = result["phi_J_ref"], result["phi_J_ref_truth"]
    assert phi_j["30"] > phi_j["0"] + 0.01
    assert all(abs(phi_j[v] - phi_j_truth[v]) < 0.005 for v in ("0", "30")), (phi_j, phi_j_truth)
    assert result["phi_mu"]["30"] == pytest.approx(result["phi_mu"]["0"], abs=1e-12)
    assert abs(result["phi_mu"]["0"] - result["phi_mu_truth"]) < 0.005


CHECKS = {
    "01_simulate_and_collapse.ipynb": check_simulate_and_collapse,
    "02_fit_rheometer_csv.ipynb": check_fit_rheometer_csv,
    "03_phase_diagrams_what_ifs.ipynb": check_phase_diagrams,
    "04_fit_rheocompass_export.ipynb": check_fit_rheocompass_export,
}


def test_every_notebook_has_a_check():
    assert NOTEBOOKS and {p.name for p in NOTEBOOKS} == set(CHECKS)


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_runs_and_gives_the_expected_numbers(path, tmp_path, monkeypatch):
    _kernel_env(monkeypatch)
    nb, result = run_notebook(path, tmp_path)
    assert _errors(nb) == []
    assert _figures(nb) >= 1, f"{path.name} drew no figure"
    CHECKS[path.name](result)


def test_notebooks_are_committed_without_outputs():
    for path in NOTEBOOKS:
        nb = nbformat.read(path, as_version=4)
        nbformat.validate(nb)
        for cell in nb.cells:
            if cell.cell_type == "code":
                assert cell.outputs == [] and cell.execution_count is None, f"{path.name}: cell {cell.get('id')} has outputs"


def _same_json(a, b):
    """Equal JSON trees, numbers to 1e-12 relative (they are computed, not typed)."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys()
        for key in a:
            _same_json(a[key], b[key])
    elif isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b)
        for x, y in zip(a, b):
            _same_json(x, y)
    elif isinstance(a, float) or isinstance(b, float):
        assert a == pytest.approx(b, rel=1e-12, abs=1e-15)
    else:
        assert a == b


def test_the_committed_export_is_what_its_generator_writes(tmp_path, monkeypatch):
    # notebooks/data/make_acoustic_export.py is deterministic (one seed): rerun into tmp_path and
    # compare bytes, so the shipped export and truth cannot drift from the script that documents them
    spec = importlib.util.spec_from_file_location("make_acoustic_export", NOTEBOOK_DIR / "data" / "make_acoustic_export.py")
    generator = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(generator)
    monkeypatch.setattr(generator, "EXPORT", tmp_path / "export.txt")
    monkeypatch.setattr(generator, "TRUTH", tmp_path / "truth.json")
    generator.main()
    committed = NOTEBOOK_DIR / "data"
    made, shipped = (tmp_path / "export.txt").read_bytes(), (committed / "acoustic_rheocompass.txt").read_bytes()
    # The same layout cell by cell; numbers agree to the 6 significant digits the file carries (a newer numpy
    # may round exp/log differently in the last bit, which can flip the last printed digit of a few cells).
    made_cells, shipped_cells = (re.split(r"[\t\r\n]", b.decode("utf-16")) for b in (made, shipped))
    assert len(made_cells) == len(shipped_cells)
    for a, b in zip(made_cells, shipped_cells):
        try:
            x, y = float(a.replace(",", ".")), float(b.replace(",", "."))
        except ValueError:
            assert a == b
        else:
            assert x == pytest.approx(y, rel=2e-5, abs=1e-12)
    _same_json(json.loads((tmp_path / "truth.json").read_text(encoding="utf-8")),
               json.loads((committed / "acoustic_truth.json").read_text(encoding="utf-8")))
    assert (committed / "acoustic_rheocompass.txt").read_bytes()[:2] == b"\xff\xfe"  # UTF-16 LE byte-order mark
