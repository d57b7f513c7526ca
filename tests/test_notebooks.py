"""Execute every notebook in notebooks/ (quick mode) and check the numbers each one prints.

Each notebook's last cell prints ``NOTEBOOK_RESULT {json}``; the checks below compare those numbers
with what the physics or the construction of the inputs says they must be. The notebooks run with
``SCALINGRHEO_NOTEBOOK_QUICK=1`` (toy sizes) in a fresh temporary working directory, with the
``python3`` kernel that ipykernel provides for the running interpreter.
"""

from __future__ import annotations

import json
import math
import os
import sys
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOK_DIR = Path(__file__).resolve().parents[1] / "notebooks"
NOTEBOOKS = sorted(NOTEBOOK_DIR.glob("*.ipynb"))
CELL_TIMEOUT = 120  # seconds per cell; the slowest quick-mode cell takes a few seconds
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
    # bootstrap, PHYSICS.md's literature 0.64-0.66); its 12 active points lie on rising branches
    # and are left out, the 37 passive ones are fitted
    assert 0.63 < result["phi0"] < 0.70
    assert result["sigma0"] > 0 and result["n_fit_points"] == 37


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
    # the shipped simulator data: activity thickens, the fit has no g, so phi_mu is known at
    # sigma_a* = 0 only (NaN, written as null, elsewhere); it is the fit's own phi_mu
    fit_values = result["phi_mu_fit"]
    assert fit_values[0] == pytest.approx(result["fit_phi_mu"], abs=1e-9) and 0.55 < fit_values[0] < 0.59
    assert all(v is None or math.isnan(v) for v in fit_values[1:]), fit_values
    area = result["dst_area_vs_sigma_a"]
    assert area[0] > 0 and area[-1] < area[0]
    # phi_mu targets 0.57 ... 0.60 set x_c; delta leaves phi_J alone but moves the DST edge down
    assert result["phi_J_inf_vs_x_c"] == pytest.approx([0.57, 0.58, 0.59, 0.60], abs=1e-9)
    assert result["phi_J_inf_vs_delta"] == pytest.approx([0.58] * 4, abs=1e-9)
    dst_from = result["dst_from_vs_delta"]
    assert all(b < a for a, b in zip(dst_from, dst_from[1:])), dst_from


CHECKS = {
    "01_simulate_and_collapse.ipynb": check_simulate_and_collapse,
    "02_fit_rheometer_csv.ipynb": check_fit_rheometer_csv,
    "03_phase_diagrams_what_ifs.ipynb": check_phase_diagrams,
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
