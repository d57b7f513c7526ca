"""Write the example notebooks of ``notebooks/`` from the cell sources below (without outputs).

Run from anywhere: ``python notebooks/make_notebooks.py``. The ``.ipynb`` files are generated, so
review and edit the cells here; ``tests/test_notebooks.py`` executes the written notebooks.

Each notebook ends with a cell that prints one line ``NOTEBOOK_RESULT {json}``: the numbers the
test checks (fitted parameters, jamming points, counts), so a notebook that runs but computes
nonsense fails too.
"""

from __future__ import annotations

from pathlib import Path

import nbformat
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

HERE = Path(__file__).resolve().parent

KERNELSPEC = {"display_name": "Python 3", "language": "python", "name": "python3"}

# ------------------------------------------------------------------------------------------------
# 01: simulate a few tiny state points, steady-state them, then fit the shipped flow-curve set
# ------------------------------------------------------------------------------------------------
NB01 = [
    ("md", """\
# 1. Simulate and collapse

This notebook walks through the two halves of the project:

1. **Simulate** a few state points of the active, frictional, non-Brownian suspension with the
   project's own DEM (`simulator.simulate`), and turn each run into one steady-state flow-curve
   point with `scalingrheo.importers.collect.collect_runs`: the relative viscosity
   $\\eta_r = \\sigma_{xy}/(\\eta_f\\dot\\gamma)$, the dimensionless stress $\\sigma^* = \\eta_r\\,
   \\dot\\gamma^*/(6\\pi)$ with $\\dot\\gamma^* = 6\\pi\\eta_f a^2\\dot\\gamma/f_r$, and the number of frictional
   contacts per particle $n_{fc}$.
2. **Collapse** a full flow-curve set with the scaling framework (docs/model.md section 4):
   $x = f(\\sigma^*)\\,C(\\phi)\\,g(\\sigma_a^*)/(\\phi_0-\\phi)$ with $f = \\exp[-(\\sigma_0/\\sigma^*)^\\beta]$ and
   $g = \\exp[-(\\sigma_a^*/\\sigma_{a0})^\\alpha]$; all curves should fall on one
   $\\mathcal F(x) = \\eta_r(\\phi_0-\\phi)^2$, flat ($F_0$) at small $x$ and diverging as
   $(x_c-x)^{-\\delta}$ at frictional jamming.

**What is toy-sized here, and why.** The simulations below use N = 40–60 particles and a total strain
of 0.15–0.3, so that the notebook runs in CI in seconds. That is far too short and too small for
physics: the start-up transient is not over, the steady-state error bars are underestimated (the
steady-state estimator warns about it), and a box of a few particle diameters has strong finite-size
effects. Real flow curves need N ~ 1000 and strains of 10 or more (minutes of CPU per state point,
see the package `simulator/sweep/` and docs/sweeps.md). These tiny runs therefore **cannot make a
collapse**; for part 2 we load the flow-curve set shipped with the package instead.

Set the environment variable `SCALINGRHEO_NOTEBOOK_QUICK=1` (the test does) to shrink the
simulations further."""),
    ("code", """\
import json
import os
import tempfile
import warnings
from pathlib import Path

import matplotlib
import matplotlib.pyplot as plt
import numpy as np

from data_schema import write_dataset
from simulator import SimulationConfig, simulate
from scalingrheo import plotting
from scalingrheo.collapse import fit_collapse
from scalingrheo.importers.collect import collect_runs
from scalingrheo.data import load_flow_curves
from scalingrheo.steady import ShortRunWarning

QUICK = os.environ.get("SCALINGRHEO_NOTEBOOK_QUICK", "") not in ("", "0")
print("quick mode" if QUICK else "full mode (a couple of minutes)")"""),
    ("md", """\
## Tiny state points

One volume fraction, phi = 0.55, and a few repulsion amplitudes $f_r$ (code units, $\\eta_f = a =
\\dot\\gamma = 1$): a larger $f_r$ means a smaller $\\sigma^*$ (the repulsion keeps particles out of
frictional contact), and $f_r = 0$ means $\\sigma^* = \\infty$ (fully frictional). One extra run at the
middle $f_r$ adds activity: an active force $f_a$, i.e. $\\sigma_a^* = f_a/(6\\pi\\eta_f\\dot\\gamma a^2)$.
Each run is written as a `run` dataset into a temporary directory, exactly as a sweep would."""),
    ("code", """\
phi = 0.55
N = 40 if QUICK else 60
strain = 0.15 if QUICK else 0.3
f_r_values = (0.0, 100.0, 1000.0) if QUICK else (0.0, 10.0, 100.0, 1000.0)
sigma_a_star_active = 30.0
f_a_active = 6 * np.pi * sigma_a_star_active      # f_a = 6 pi eta_f gamma_dot a^2 sigma_a*, code units
state_points = [(f_r, 0.0) for f_r in f_r_values] + [(100.0, f_a_active)]

run_dir = Path(tempfile.mkdtemp(prefix="scalingrheo_runs_"))
run_paths = []
for f_r, f_a in state_points:
    config = SimulationConfig(phi=phi, N=N, f_r=f_r, f_a=f_a, strain=strain, seed=1, checkpoint_every=10.0)
    run = simulate(config, progress=False)
    path = run_dir / f"run_fr{f_r:g}_fa{f_a:.0f}.nc"
    write_dataset(run, path)
    run_paths.append(path)
    print(f"f_r = {f_r:7g}  f_a = {f_a:6.1f}: {run.sizes} -> {path.name}")"""),
    ("md", """\
## Steady state

`collect_runs` cuts the start-up transient (MSER-5) and averages the rest with a blocking error
estimate. On runs this short it warns that the plateau is shorter than a few correlation times: the
error bars are too small. That warning is expected here and is shown, not hidden."""),
    ("code", """\
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always", ShortRunWarning)
    sim_flow = collect_runs(run_paths)
for w in caught:
    print("warning:", str(w.message)[:200])
table = sim_flow[["sigma_star", "sigma_a_star", "eta_r", "eta_r_err", "n_fc", "n_fc_err", "valid"]].to_dataframe()
table"""),
    ("code", """\
passive = sim_flow["sigma_a_star"].values == 0
finite = np.isfinite(sim_flow["sigma_star"].values)
s, eta, eta_err = (sim_flow[k].values for k in ("sigma_star", "eta_r", "eta_r_err"))
n_fc, n_fc_err = sim_flow["n_fc"].values, sim_flow["n_fc_err"].values

fig, axes = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
for ax, y, dy, label in ((axes[0], eta, eta_err, r"$\\eta_r$"), (axes[1], n_fc, n_fc_err, r"$n_{fc}$")):
    sel = passive & finite
    ax.errorbar(s[sel], y[sel], yerr=dy[sel], fmt="o-", label=rf"passive, $\\phi$ = {phi}")
    for value in y[passive & ~finite]:
        ax.axhline(value, ls="--", color="C0", lw=1, label=r"passive, $\\sigma^* = \\infty$ ($f_r = 0$)")
    act = ~passive
    ax.errorbar(s[act], y[act], yerr=dy[act], fmt="s", color="C3", ms=8,
                label=rf"active, $\\sigma_a^*$ = {sigma_a_star_active:g}")
    ax.set_xscale("log")
    # toy runs span under two decades: label 1, 3 x 10^k as plain numbers, no minor labels
    ax.xaxis.set_major_locator(matplotlib.ticker.LogLocator(subs=(1.0, 3.0)))
    ax.xaxis.set_major_formatter(matplotlib.ticker.FormatStrFormatter("%g"))
    ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax.set_xlabel(r"$\\sigma^*$ (dimensionless stress)")
    ax.set_ylabel(label)
    ax.legend(fontsize=8, loc="lower right")
axes[0].set_title(f"toy runs: N = {N}, strain = {strain}")
axes[1].set_title("frictional contacts per particle")
plt.show()"""),
    ("md", """\
## The collapse of the shipped flow-curve set

`scalingrheo.data.load_flow_curves()` reads the default set shipped with the package (through
`importlib.resources`, so it also works from an installed wheel). Its `provenance` attribute says how
it was made; read `scalingrheo/data/README.md` before drawing physical conclusions from it. The fit
uses one free $C_i$ per volume fraction and the Ramaswamy crossover form; the bootstrap resamples
whole $\\phi$ curves."""),
    ("code", """\
flow, label = load_flow_curves()
print(label, "-", flow.sizes["point"], "points at phi =", np.unique(flow["phi"].values))
print("provenance:", flow.attrs.get("provenance", "")[:300])
fit = fit_collapse(flow, crossover="ramaswamy", anisotropy="per_phi", bootstrap=0 if QUICK else 20, seed=0)
result = fit.to_dataset()
print(f"reduced chi-square = {fit.redchi:.3g}" if hasattr(fit, "redchi") else "")
fit.table()[["value", "stderr", "bootstrap"]]"""),
    ("code", """\
fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), constrained_layout=True)
plotting.plot_flow_curves(result, ax=axes[0], sigma_a_star=0.0)
axes[0].set_title(r"flow curves at $\\sigma_a^* = 0$ with the fitted model")
plotting.plot_collapse(result, ax=axes[1])
axes[1].set_title("scaling collapse")
plt.show()"""),
    ("code", """\
values = fit.table()["value"]
summary = {
    "n_runs": len(run_paths),
    "sim_points": int(sim_flow.sizes["point"]),
    "sim_eta_r": [float(v) for v in sim_flow["eta_r"].values],
    "sim_n_fc": [float(v) for v in sim_flow["n_fc"].values],
    "phi0": float(values["phi0"]),
    "sigma0": float(values["sigma0"]),
    "n_fit_points": int(result["selected"].sum()),
    "n_perturbed_fitted": int((result["selected"].values & (flow["perturbation"].values > 0)).sum()),
    "n_perturbed": int((flow["perturbation"].values > 0).sum()),
}
print("NOTEBOOK_RESULT " + json.dumps(summary))"""),
]

# ------------------------------------------------------------------------------------------------
# 02: a rheometer export as a CSV, imported with read_table, fitted in eta_r
# ------------------------------------------------------------------------------------------------
NB02 = [
    ("md", """\
# 2. Fit experimental data from a rheometer CSV

A rheometer export is a table of shear stress (Pa) and viscosity (Pa s, often mPa s) per sample
(volume fraction $\\phi$), sometimes at several levels of a perturbation: here an orthogonal
superimposed oscillation (OSP) measured by its rate $\\dot\\Gamma = \\gamma_{OSP}\\,\\omega_{OSP}$ in 1/s,
which fills the slot of the active stress in the scaling framework (docs/model.md section 4:
$g(\\dot\\Gamma) = \\exp[-(\\dot\\Gamma/\\dot\\Gamma_0)^\\alpha]$).

We have no measured file to ship, so the notebook first **writes a realistic export**: flow curves
made from the paper's fitted functions (`scalingrheo.synthetic`) in physical units (a stress scale
of 2 Pa per unit $\\sigma^*$ and a solvent of 0.05 Pa s), with 4 % noise, written the way a
German-language instrument does it: a preamble, semicolons, decimal commas, viscosity in mPa·s. Then
it imports the file with `read_table`, fits the collapse in $\\eta_r = \\eta/\\eta_s$ with
`fit_collapse(..., eta_solvent=...)` and draws the collapse and the Cardy plot. Because the truth is
known, the fitted parameters can be compared with it."""),
    ("code", """\
import json
import os
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from data_schema.errors import DataFileError
from scalingrheo import plotting
from scalingrheo.cardy import cardy_analysis
from scalingrheo.collapse import fit_collapse
from scalingrheo.importers import read_table
from scalingrheo.synthetic import make_flow_curves, paper_truth

QUICK = os.environ.get("SCALINGRHEO_NOTEBOOK_QUICK", "") not in ("", "0")
work = Path(tempfile.mkdtemp(prefix="scalingrheo_csv_"))"""),
    ("md", """\
## Write the export

`STRESS_SCALE` (Pa per unit $\\sigma^*$) and `ETA_SOLVENT` (Pa s) turn the dimensionless model into
Pa and Pa s. The OSP rate is a stand-in for $\\sigma_a^*$: `OSP_PER_SIGMA_A` (1/s) per unit
$\\sigma_a^*$, so the true $\\dot\\Gamma_0 = 125 \\times 0.2 = 25$ 1/s."""),
    ("code", """\
STRESS_SCALE = 2.0       # Pa per unit sigma*
ETA_SOLVENT = 0.05       # Pa s
OSP_PER_SIGMA_A = 0.2    # 1/s of OSP rate per unit sigma_a*
phis = (0.50, 0.52, 0.54, 0.55, 0.56, 0.565)
model_true, truth = paper_truth("per_phi", phis=phis)
sigma_star = np.logspace(-2, 2, 10 if QUICK else 16)
synthetic = make_flow_curves(truth, model_true, phis=phis, sigma_star=sigma_star,
                             sigma_a_star=(0, 25, 50, 75, 100, 125, 150), active_sigma_star=(7.29,),
                             noise=0.04, seed=7, stress_scale=STRESS_SCALE, eta_solvent=ETA_SOLVENT)
print(list(synthetic.data_vars))

def comma(value, digits=6):
    return f"{value:.{digits}g}".replace(".", ",")

lines = [
    "Anton Paar RheoCompass;Export",
    "Probe:;Maisstaerke in Glycerin/Wasser",
    "Messsystem:;CC27",
    "Datum:;12.12.2026",
    "",
    "phi;Schubspannung [Pa];Viskositaet [mPa s];OSP rate [1/s];Viscosity error [mPa s]",
]
for i in range(synthetic.sizes["point"]):
    p = synthetic.isel(point=i)
    eta_mPas = 1e3 * float(p["eta"])
    lines.append(";".join([comma(float(p["phi"]), 4), comma(float(p["sigma"])), comma(eta_mPas),
                           comma(OSP_PER_SIGMA_A * float(p["sigma_a_star"]), 4), comma(1e3 * float(p["eta_err"]))]))
csv_path = work / "maisstaerke_osp.csv"
csv_path.write_text("\\n".join(lines) + "\\n", encoding="utf-8")
print("".join(csv_path.read_text(encoding="utf-8").splitlines(keepends=True)[:9]))"""),
    ("md", """\
## Import

`read_table` finds the header below the preamble, sniffs the semicolons and the decimal comma,
matches the German column names, converts mPa·s to Pa s, and stores the named perturbation
unconverted with its units. Everything it decided is in the `provenance` attribute."""),
    ("code", """\
flow = read_table(csv_path, perturbation_name="osp_rate")
print("origin:", flow.attrs.get("origin"))
print("provenance:", flow.attrs["provenance"][:400])
for name in ("sigma", "eta", "eta_err", "perturbation"):
    print(f"{name:13s} units = {flow[name].attrs.get('units')!s:6s} first = {float(flow[name][0]):.5g}")
print("perturbation name:", flow.attrs["perturbation_name"])
# mPa s -> Pa s: the first viscosity equals the synthetic one in Pa s
assert np.isclose(float(flow["eta"][0]), float(synthetic["eta"][0]), rtol=1e-5)"""),
    ("md", """\
### A broken column

A typical accident: one viscosity cell is negative (a wrong column exported, or a sign from the
instrument's torque offset). By default (`invalid="error"`) `read_table` refuses the file and the
message names the file, line and column and says what to do."""),
    ("code", """\
broken_lines = list(lines)
cells = broken_lines[10].split(";")
cells[2] = "-" + cells[2]
broken_lines[10] = ";".join(cells)
broken_path = work / "broken.csv"
broken_path.write_text("\\n".join(broken_lines) + "\\n", encoding="utf-8")
try:
    read_table(broken_path, perturbation_name="osp_rate")
    broken_error = ""
except DataFileError as err:
    broken_error = str(err)
print(broken_error)"""),
    ("md", """\
## Fit

`eta_solvent` makes the fit work in $\\eta_r = \\eta/\\eta_s$, so $F_0$ and $A$ are dimensionless;
$\\sigma_0$ comes out in Pa (the stress units of the data) and $\\dot\\Gamma_0$ (`sigma_a0`) in 1/s.
Errors: the covariance of the least-squares fit (`stderr`) and a bootstrap over whole $\\phi$ curves
(`bootstrap`).

The sharpness `w` of the Ramaswamy crossover is held at 1 (`fixed={"w": 1.0}`): these samples stay
well below frictional jamming (x <= 0.74 x_c), where `w`, `delta` and `A` trade off against each other
and against $\\sigma_0$; left free, `w` wanders and drags $\\sigma_0$ and $\\dot\\Gamma_0$ away from the
truth. Measurements closer to $\\phi_J$ would constrain it. (`delta` here is the exponent of the
crossover form; the Cardy plot below is the model-free check of the near-jamming slope.)"""),
    ("code", """\
n_boot = 8 if QUICK else 40
fit = fit_collapse(flow, crossover="ramaswamy", anisotropy="per_phi", eta_solvent=ETA_SOLVENT,
                   fixed={"w": 1.0}, bootstrap=n_boot, seed=1)
result = fit.to_dataset()
expected = {"sigma0": truth["sigma0"] * STRESS_SCALE, "beta": truth["beta"],
            "sigma_a0": truth["sigma_a0"] * OSP_PER_SIGMA_A, "alpha": truth["alpha"], "phi0": truth["phi0"]}
table = fit.table()[["value", "stderr", "bootstrap"]].copy()
table["truth"] = [expected.get(name, np.nan) for name in table.index]
table"""),
    ("code", """\
cardy = cardy_analysis(result)
print(cardy)
fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), constrained_layout=True)
plotting.plot_collapse(result, ax=axes[0])
axes[0].set_title(r"collapse of the CSV data ($\\eta_r = \\eta/\\eta_s$)")
plotting.plot_cardy(cardy, ax=axes[1])
axes[1].set_title("Cardy plot")
plt.show()"""),
    ("code", """\
values = fit.table()["value"]
summary = {name: float(values[name]) for name in ("sigma0", "beta", "sigma_a0", "alpha", "phi0")}
summary.update(truth=expected, n_points=int(flow.sizes["point"]), eta_units=flow["eta"].attrs.get("units"),
               perturbation_units=flow["perturbation"].attrs.get("units"), broken_error=broken_error,
               cardy_far_slope=float(cardy.far.slope))
print("NOTEBOOK_RESULT " + json.dumps(summary))"""),
]

# ------------------------------------------------------------------------------------------------
# 03: phase diagrams from the paper's functions and from a fit, and what-ifs
# ------------------------------------------------------------------------------------------------
NB03 = [
    ("md", """\
# 3. Phase diagrams and what-ifs

In the $\\sigma^*$–$\\phi$ plane the scaling framework (docs/model.md section 4) draws four regions:

* **isotropic jamming** for $\\phi > \\phi_0$;
* **shear jamming** for $\\phi_J(\\sigma^*, \\sigma_a^*) < \\phi < \\phi_0$, where $\\phi_J$ solves
  $x_c = f(\\sigma^*)C(\\phi_J)g(\\sigma_a^*)/(\\phi_0-\\phi_J)$; for the linear $C = c_1\\phi + c_0$,
  $\\phi_J = (x_c\\phi_0 - c_0 f g)/(x_c + c_1 f g)$;
* **discontinuous shear thickening (DST)** below $\\phi_J$ where
  $d\\ln\\eta/d\\ln\\sigma = (x\\mathcal F'/\\mathcal F)\\,\\beta(\\sigma_0/\\sigma)^\\beta > 1$; with the
  asymptote $\\mathcal F \\propto (x_c-x)^{-\\delta}$ this reads $\\delta x/(x_c-x)\\cdot\\beta(\\sigma_0/\\sigma)^\\beta > 1$;
* continuous shear thickening elsewhere.

Activity enters only through $g(\\sigma_a^*) \\le 1$: it lowers $x$, so jamming needs a larger $\\phi$ —
activity moves $\\phi_J$ up towards $\\phi_0$ and shrinks the DST region. The frictional jamming point
$\\phi_\\mu = \\phi_J(\\sigma^*\\to\\infty, \\sigma_a^* = 0)$.

`paper_model()` builds the paper's fitted functions. The paper prints neither $\\phi_0$ nor $x_c$; the
defaults assume $\\phi_0 = 0.64$ and choose $x_c$ so that $\\phi_\\mu = 0.58$. Those assumptions are
written on the figures."""),
    ("code", """\
import json
import os

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from scalingrheo import plotting
from scalingrheo.collapse import fit_collapse
from scalingrheo.phase import phase_diagram, paper_model, phi_J, dst_boundary
from scalingrheo.data import load_flow_curves
from scalingrheo.report import default_levels

QUICK = os.environ.get("SCALINGRHEO_NOTEBOOK_QUICK", "") not in ("", "0")
GRID = 120 if QUICK else 400"""),
    ("md", "## The paper's functions at $\\sigma_a^* = 0$ and $150$"),
    ("code", """\
model, params, x_c_paper = paper_model()
paper = phase_diagram((model, params), [0.0, 150.0], grid=GRID, x_c=x_c_paper,
                      assumed=f"phi0 = 0.64 and x_c = {x_c_paper:.3g} assumed (phi_mu = 0.58)")
print(paper)
plotting.plot_phase_diagrams(paper, suptitle="paper's functions (Bhowmik & Ness)")
plt.show()"""),
    ("md", """\
## From a fit

The same diagrams from a collapse fitted to the flow-curve set shipped with the package (our
simulator's output): here $\\phi_0$, $x_c$ (the gauge $x_c = 1$), $C(\\phi)$ (one value per fitted
$\\phi$, interpolated) and the crossover are all fitted, nothing assumed. The perturbation of these
data is orthogonal superposition, the rate $\\dot\\Gamma$ of an oscillating flow across the shear
(in our simulations activity *raises* the viscosity, docs/validation.md 4.5, while orthogonal
superposition lowers it, section 6), so $g(\\dot\\Gamma)$ is fitted and the diagrams are drawn at
$\\dot\\Gamma = 0$ and at the largest rate the fit used (`scalingrheo.report.default_levels`)."""),
    ("code", """\
flow, label = load_flow_curves()
fit = fit_collapse(flow, crossover="ramaswamy", anisotropy="per_phi")
levels = default_levels(flow, fit)   # 0 and the largest OSP rate the fit used (only 0 without a g)
fitted = phase_diagram(fit.to_dataset(), levels, grid=GRID)
print(label)
print(fitted)
plotting.plot_phase_diagrams(fitted, suptitle="fitted to the shipped flow curves")
plt.show()"""),
    ("md", """\
The fitted $\\phi_\\mu$ need not agree with the paper's 0.58: it is where $x$ reaches $x_c$ at infinite
stress, which lies beyond the largest fitted $\\phi$ (0.565), so it rests on extrapolating $C(\\phi)$ and
on the fitted crossover. The shipped curves stay well below $x_c$, so $\\delta$ (printed above the
figure) and the crossover sharpness are weakly constrained, and with them the DST boundary. Treat
these lines as what the data imply *if* the fitted form holds up to jamming."""),
    ("md", """\
## What-ifs

On one fixed grid (so region areas compare), for the paper's functions:

* **activity** $\\sigma_a^*$: $\\phi_J(\\sigma^*\\to\\infty, \\sigma_a^*)$ and the DST region;
* **$x_c$**: at fixed $C(\\phi)$ a larger $x_c$ means jamming needs a larger $x$, i.e. a larger $\\phi$;
* **$\\delta$**: changes only the DST boundary (a stronger divergence makes DST start further from
  $\\phi_J$), not $\\phi_J$.

"DST from" is the smallest $\\phi$ at which DST occurs at any stress; "DST area" is the fraction of the
$\\log\\sigma^*$–$\\phi$ grid in the DST region."""),
    ("code", """\
sigma_axis = np.logspace(-3, 3, GRID)
phi_axis = np.linspace(0.45, 0.66, GRID)

def summarise(model, params, sigma_a):
    diagram = phase_diagram((model, params), [sigma_a], sigma_star=sigma_axis, phi=phi_axis)
    lines = diagram.lines
    phi_dst = lines["phi_dst"].values[0]
    phi_j = lines["phi_J"].values[0]
    in_dst = np.isfinite(phi_dst) & (phi_dst < phi_j)
    return {
        "phi_J(inf)": float(phi_J(model, params, np.inf, sigma_a)),
        "DST from": float(np.min(phi_dst[in_dst])) if in_dst.any() else np.nan,
        "DST area": float(diagram.fractions().iloc[0]["DST"]) if "DST" in diagram.fractions().columns
                    else float((diagram.regions.values == 1).mean()),
    }, diagram

print(paper.fractions().columns.tolist())"""),
    ("code", """\
rows, lines_by_activity = [], {}
for sigma_a in (0.0, 50.0, 100.0, 125.0, 150.0, 200.0):
    row, diagram = summarise(model, params, sigma_a)
    rows.append({"sigma_a*": sigma_a, **row})
    lines_by_activity[sigma_a] = diagram.lines
activity = pd.DataFrame(rows).set_index("sigma_a*")
activity"""),
    ("code", """\
rows = []
for phi_mu_target in (0.57, 0.58, 0.59, 0.60):
    m, p, x_c = paper_model(phi_mu=phi_mu_target)
    for sigma_a in (0.0, 150.0):
        row, _ = summarise(m, p, sigma_a)
        rows.append({"x_c (paper normalization)": round(x_c, 2), "sigma_a*": sigma_a, **row})
x_c_table = pd.DataFrame(rows).set_index(["x_c (paper normalization)", "sigma_a*"])

rows = []
for delta in (1.2, 1.48, 2.0, 2.5):
    m, p, _ = paper_model(delta=delta)
    for sigma_a in (0.0, 150.0):
        row, _ = summarise(m, p, sigma_a)
        rows.append({"delta": delta, "sigma_a*": sigma_a, **row})
delta_table = pd.DataFrame(rows).set_index(["delta", "sigma_a*"])
display(x_c_table)
display(delta_table)"""),
    ("code", """\
fig, axes = plt.subplots(1, 2, figsize=(11, 4.3), constrained_layout=True)
for i, (sigma_a, lines) in enumerate(lines_by_activity.items()):
    colour = plt.cm.viridis(i / (len(lines_by_activity) - 1))
    axes[0].plot(lines["phi_J"].values[0], sigma_axis, color=colour, label=rf"$\\phi_J$, $\\sigma_a^*$ = {sigma_a:g}")
    axes[0].plot(lines["phi_dst"].values[0], sigma_axis, color=colour, ls="--")
axes[0].set_title(r"activity: $\\phi_J$ (solid) and DST boundary (dashed)")
for i, delta in enumerate((1.2, 1.48, 2.0, 2.5)):
    m, p, _ = paper_model(delta=delta)
    axes[1].plot(dst_boundary(m, p, sigma_axis, 0.0), sigma_axis, color=f"C{i}", ls="--", label=rf"DST boundary, $\\delta$ = {delta:g}")
axes[1].plot(phi_J(model, params, sigma_axis, 0.0), sigma_axis, color="k", label=r"$\\phi_J$ (any $\\delta$)")
axes[1].set_title(r"$\\delta$: only the DST boundary moves ($\\sigma_a^* = 0$)")
for ax in axes:
    ax.set_yscale("log")
    ax.set_xlim(0.54, 0.645)
    ax.set_xlabel(r"volume fraction $\\phi$")
    ax.set_ylabel(r"$\\sigma^*$ (dimensionless stress)")
    ax.legend(fontsize=7, loc="upper left")
plt.show()"""),
    ("md", """\
### $\\phi_\\mu$ against the perturbation

The frictional jamming point at infinite stress, $\\phi_J(\\sigma^*\\to\\infty, \\sigma_a^*)$, from the paper's
functions against activity, and $\\phi_J(\\sigma^*\\to\\infty, \\dot\\Gamma)$ from the fit to the shipped data
against the orthogonal-superposition rate (NaN beyond $\\dot\\Gamma = 0$ if the fit had no $g$: the data
would not say how the perturbation moves it)."""),
    ("code", """\
sigma_a_values = np.array([0.0, 25.0, 50.0, 75.0, 100.0, 125.0, 150.0, 200.0])
phi_mu_paper = pd.DataFrame({"sigma_a*": sigma_a_values,
                             "phi_mu, paper": phi_J(model, params, np.inf, sigma_a_values)}).set_index("sigma_a*")
osp_values = np.array([0.0, 1.0, 3.0, 10.0])
fit_model, fit_params = fit.model, dict(fit.table()["value"])
phi_mu_fit = pd.DataFrame({
    "osp_rate": osp_values,
    "phi_mu, fit": (phi_J(fit_model, fit_params, np.inf, osp_values) if fit_model.perturbation is not None else
                    np.where(osp_values == 0, phi_J(fit_model, fit_params, np.inf, 0.0), np.nan)),
}).set_index("osp_rate")
print(phi_mu_paper.round(4))
phi_mu_fit.round(4)"""),
    ("code", """\
summary = {
    "paper_phi_mu": float(paper.phi_mu),
    "paper_phi0": float(paper.phi0),
    "fit_phi_mu": float(fitted.phi_mu),
    "fit_phi0": float(fitted.phi0),
    "largest_phi": float(np.max(flow["phi"].values)),
    "phi_mu_paper": [float(v) for v in phi_mu_paper["phi_mu, paper"]],
    "phi_mu_fit": [float(v) for v in phi_mu_fit["phi_mu, fit"]],
    "fit_has_g": fit_model.perturbation is not None,
    "dst_area_vs_sigma_a": [float(v) for v in activity["DST area"]],
    "phi_J_inf_vs_x_c": [float(v) for v in x_c_table.xs(0.0, level="sigma_a*")["phi_J(inf)"]],
    "phi_J_inf_vs_delta": [float(v) for v in delta_table.xs(0.0, level="sigma_a*")["phi_J(inf)"]],
    "dst_from_vs_delta": [float(v) for v in delta_table.xs(0.0, level="sigma_a*")["DST from"]],
}
print("NOTEBOOK_RESULT " + json.dumps(summary))"""),
]

# ------------------------------------------------------------------------------------------------
# 04: a RheoCompass multi-interval export under acoustic perturbation, end to end
# ------------------------------------------------------------------------------------------------
NB04 = [
    ("md", """\
# 4. Fit your rheometer data: a RheoCompass export under acoustic perturbation

From the file the rheometer wrote to the phase diagram, with nothing edited by hand:

1. **read** a multi-interval Anton Paar RheoCompass export: choose the measuring intervals that
   are flow curves, and declare for each its volume fraction $\\phi$ and the drive voltage $V$ of
   the acoustic transducer; the importer reads the units ($[Pa]$, $[mPa\\cdot s]$) from the file;
2. **look** at the flow curves;
3. **fit** the collapse with the additive onset: the perturbation adds a stress to the onset of
   shear thickening, $\\sigma_0 \\to \\sigma_0 + s_a V^2$ (the acoustic energy density grows as the
   voltage squared; docs/model.md section 4 gives the scaling form);
4. **compare** that form with the multiplicative $g(V)$ and with a free onset per voltage;
5. draw the **collapse**, the **Cardy plot**, and the **phase diagram** at 0 V and at the top voltage.

The export `notebooks/data/acoustic_rheocompass.txt` is **synthetic**: it was written by
`notebooks/data/make_acoustic_export.py` from known parameters (stored beside it in
`acoustic_truth.json`) with 3.5 % noise, in the layout RheoCompass uses (UTF-16 with byte-order
mark, tabs, a preamble, per interval a header starting with the label `Interval data:`, a line of
tabs only and a units row). Because the truth is known, the fitted numbers are compared with it.
With your own export, change the path and the lab-book table below."""),
    ("code", """\
import json
import os
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import scalingrheo
from data_schema.errors import DataFileError
from scalingrheo import plotting
from scalingrheo.cardy import cardy_analysis
from scalingrheo.comparison import compare_forms
from scalingrheo.importers import axis_label, read_table
from scalingrheo.models import ScalingModel
from scalingrheo.phase import phase_diagram, phi_J

QUICK = os.environ.get("SCALINGRHEO_NOTEBOOK_QUICK", "") not in ("", "0")
GRID = 100 if QUICK else 300

# the export ships in notebooks/data/ of the repository (found from here or from the package)
candidates = [Path("data"), Path("notebooks/data"), Path(scalingrheo.__file__).resolve().parents[1] / "notebooks" / "data"]
DATA = next(d for d in candidates if (d / "acoustic_rheocompass.txt").exists())
EXPORT = DATA / "acoustic_rheocompass.txt"
truth = json.loads((DATA / "acoustic_truth.json").read_text(encoding="utf-8"))
print(EXPORT, f"{EXPORT.stat().st_size} bytes")
print(EXPORT.read_bytes()[:2], "<- the UTF-16 byte-order mark")
print("".join(EXPORT.read_text(encoding="utf-16").splitlines(keepends=True)[:14]))"""),
    ("md", """\
## Read the export

The file holds 25 measuring intervals. Read without a choice, `read_table` refuses it and lists
the tables it found (header line and number of rows), so that you can match them with your lab
book:"""),
    ("code", """\
try:
    read_table(EXPORT)
except DataFileError as err:
    listing = str(err)
print(listing[:600], "...")"""),
    ("md", """\
The lab book says: five samples, each first pre-sheared at constant rate (one interval), then one
stress ramp per drive voltage, in the order 0, 10, 20, 30 V. The pre-shear intervals are not
flow curves and are left out; every ramp gets its $\\phi$ and its voltage. The voltage is a
*named perturbation* with its own units (`perturbation_name`, `perturbation_units`); it is
stored as given, in volts, and the model decides what it does (here through $V^2$)."""),
    ("code", """\
PHIS = (0.52, 0.54, 0.55, 0.56, 0.57)      # one sample each
VOLTAGES = (0.0, 10.0, 20.0, 30.0)         # the ramps after each pre-shear, in this order
ETA_SOLVENT = 0.05                         # Pa s, the suspending liquid (measured apart)

intervals, phi_of, volts_of = [], [], []
for i, phi in enumerate(PHIS):
    preshear = 1 + i * (1 + len(VOLTAGES))
    for j, volts in enumerate(VOLTAGES):
        intervals.append(preshear + 1 + j)
        phi_of.append(phi)
        volts_of.append(volts)
print("intervals read:", intervals)

flow = read_table(EXPORT, interval=intervals, phi=phi_of, perturbation=volts_of,
                  perturbation_name="acoustic_voltage", perturbation_units="V")
print(flow.sizes["point"], "points;", "origin:", flow.attrs.get("origin"))
for name in ("sigma", "eta", "perturbation"):
    print(f"{name:13s} units = {flow[name].attrs.get('units')!s:5s} "
          f"(the file said {flow[name].attrs.get('reported_units', flow[name].attrs.get('units'))})")
provenance = json.loads(flow.attrs["provenance"])
print("columns:", provenance["columns"])
print("first tables:", provenance["tables"][:2])"""),
    ("md", """\
`Viscosity` and `Complex Viscosity` are both in mPa·s: columns are chosen by name, never by unit,
so the second is not taken. Every point keeps its `source` (file and line).

## The flow curves

Viscosity against stress, one panel per voltage. The voltage delays shear thickening to larger
stresses: the onset moves right, more at 30 V than at 10 V."""),
    ("code", """\
phi_values = flow["phi"].values
volts_values = flow["perturbation"].values

def draw_flow_curves(voltages, predict=None, title="{volts:g} V"):
    # eta (mPa s) against sigma (Pa), one panel per voltage; predict(phi, sigma, V) adds model lines
    fig, axes = plt.subplots(1, len(voltages), figsize=(0.6 + 3.6 * len(voltages), 3.8), sharey=True,
                             constrained_layout=True)
    sigma_line = np.logspace(np.log10(0.4), np.log10(600), 200)
    for ax, volts in zip(axes, voltages):
        for k, phi in enumerate(PHIS):
            colour = plt.cm.viridis(k / (len(PHIS) - 1))
            sel = (phi_values == phi) & (volts_values == volts)
            ax.loglog(flow["sigma"].values[sel], 1e3 * flow["eta"].values[sel], "o" if predict else "o-", ms=4,
                      color=colour, label=rf"$\\phi$ = {phi}")
            if predict is not None:
                ax.loglog(sigma_line, 1e3 * predict(phi, sigma_line, volts), "-", color=colour)
        ax.set_title(title.format(volts=volts))
        ax.set_xlabel(axis_label(flow, "sigma"))
    axes[0].set_ylabel("η [mPa s]")
    axes[0].legend(fontsize=8)
    plt.show()

draw_flow_curves(VOLTAGES)"""),
    ("md", """\
## Fit and compare the perturbation forms

`compare_forms` fits each form to the same points and tabulates chi-square, AIC, BIC and the
model-free collapse quality. The three forms differ only in how the voltage enters:

* `stretched_exp`: a multiplicative $g(V) = \\exp[-(V/V_0)^\\alpha]$ on $x$;
* `additive_voltage`: $\\sigma_0 \\to \\sigma_0 + s_a V^2$, one parameter $s_a$ (Pa/V²);
* `onset_per_level`: a free shift $\\sigma_{a,i}$ at each non-zero voltage (three parameters), which
  reads the onset off the data without assuming $V^2$.

All share the Ramaswamy crossover and one $C_i$ per $\\phi$. `eta_solvent` makes the fit work in
$\\eta_r = \\eta/\\eta_s$, so stresses ($\\sigma_0$, $s_a V^2$) come out in Pa. The sharpness `w` of
the crossover is held at 1: these samples reach $x \\approx 0.8\\,x_c$ at most, where `w`, `delta`
and `A` trade off against each other; measurements closer to jamming would fix it."""),
    ("code", """\
FORMS = ("stretched_exp", "additive_voltage", "onset_per_level")
comparison = compare_forms(flow, FORMS, eta_solvent=ETA_SOLVENT, fixed={"w": 1.0})
print("lowest BIC:", comparison.best)
comparison.table[["n_parameters", "n_data", "chisqr", "bic", "delta_bic", "houdayer_hartmann", "success"]]"""),
    ("code", """\
label_of = {form: next(label for label in comparison.table.index if label.endswith("/" + form)) for form in FORMS}
fit = comparison.fits[label_of["additive_voltage"]]
result = fit.to_dataset()
table = fit.table()[["value", "stderr"]].copy()
generating = truth["params"]
table["truth"] = [generating.get(name, np.nan) for name in table.index]
table"""),
    ("md", """\
The free onset per voltage, divided by $V^2$, should be one constant if the additive form in
$V^2$ is right, and that constant is $s_a$:"""),
    ("code", """\
per_level = comparison.fits[label_of["onset_per_level"]]
levels = np.array(per_level.model.levels)
sigma_a_levels = np.array([per_level.params[f"sigma_a_{i}"] for i in range(1, len(levels) + 1)])
for v, s in zip(levels, sigma_a_levels):
    print(f"V = {v:4g} V: sigma_a = {s:7.3f} Pa, sigma_a / V^2 = {s / v**2:.4f} Pa/V^2")
print(f"additive fit: s_a = {fit.params['s_a']:.4f} +- {fit.stderr['s_a']:.4f} Pa/V^2; truth {generating['s_a']}")"""),
    ("md", """\
## The fit on the flow curves, the collapse and the Cardy plot

The additive-onset fit drawn over the measured curves at 0 V and at the top voltage; then, with
the fitted $\\phi_0$, $C_i$ and onset, every curve at every voltage falls on one
$\\mathcal F(x) = \\eta_r(\\phi_0-\\phi)^2$. The Cardy plot is the model-free check: far from $x_c$ the
slope is $-2$, near it $-\\delta$."""),
    ("code", """\
# the data and the fitted model (fit.predict gives eta in Pa s, the units of the data)
draw_flow_curves((0.0, VOLTAGES[-1]), predict=fit.predict, title="{volts:g} V: data (points) and the additive-onset fit (lines)")"""),
    ("code", """\
cardy = cardy_analysis(result)
print(cardy)
fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), constrained_layout=True)
plotting.plot_collapse(result, ax=axes[0])
axes[0].set_title("scaling collapse, all voltages")
plotting.plot_cardy(cardy, ax=axes[1])
axes[1].set_title("Cardy plot")
plt.show()"""),
    ("md", """\
## Phase diagrams at 0 V and at the top voltage

The diagrams are in the data's own units (stress in Pa). Bands: 68 % and 95 % of 200 parameter
sets drawn from the fit's covariance; DST is coded only where it is determined. With the additive
onset the voltage moves the shear-thickening onset to larger stresses, so at a given stress jamming
needs a larger $\\phi$; at infinite stress the onset no longer matters and $\\phi_\\mu$ is the same at
every voltage. Beyond the largest measured $\\phi$ (0.57) the lines rest on $C(\\phi)$ extrapolated
linearly (the note above the figure says so)."""),
    ("code", """\
top = VOLTAGES[-1]
diagram = phase_diagram(result, [0.0, top], grid=GRID, sigma_star_range=(0.1, 1e4))
print(diagram)
plotting.plot_phase_diagrams(diagram, suptitle="fitted to the RheoCompass export (additive onset in V^2)")
plt.show()"""),
    ("code", """\
SIGMA_REF = 20.0    # Pa, inside the measured range
true_model = ScalingModel.from_json(json.dumps(truth["model"]))
rows = []
for volts in (0.0, top):
    rows.append({
        "V": volts,
        "phi_J(20 Pa), fit": float(phi_J(fit.model, fit.params, SIGMA_REF, volts)),
        "phi_J(20 Pa), truth": float(phi_J(true_model, generating, SIGMA_REF, volts)),
        "phi_mu, fit": float(phi_J(fit.model, fit.params, np.inf, volts)),
        "phi_mu, truth": float(phi_J(true_model, generating, np.inf, volts)),
    })
jamming = {row["V"]: row for row in rows}
rows"""),
    ("code", """\
bic = comparison.table["delta_bic"]
values = fit.table()["value"]
summary = {
    "n_points": int(flow.sizes["point"]),
    "n_intervals": len(intervals),
    "voltages": sorted(set(float(v) for v in volts_values)),
    "eta_units": flow["eta"].attrs.get("units"),
    "eta_reported_units": flow["eta"].attrs.get("reported_units"),
    "perturbation_units": flow["perturbation"].attrs.get("units"),
    "tables_in_file": listing.count("header at line"),
    "best": comparison.best,
    "delta_bic": {form: float(bic[label_of[form]]) for form in FORMS},
    "fit": {name: float(values[name]) for name in ("sigma0", "s_a", "beta", "phi0", "delta")},
    "stderr": {name: float(fit.stderr[name]) for name in ("sigma0", "s_a")},
    "truth": {name: float(generating[name]) for name in ("sigma0", "s_a", "beta", "phi0", "delta")},
    "per_level_over_v2": [float(s / v**2) for s, v in zip(sigma_a_levels, levels)],
    "cardy_far_slope": float(cardy.far.slope),
    "phi_J_ref": {f"{v:g}": jamming[v]["phi_J(20 Pa), fit"] for v in jamming},
    "phi_J_ref_truth": {f"{v:g}": jamming[v]["phi_J(20 Pa), truth"] for v in jamming},
    "phi_mu": {f"{v:g}": jamming[v]["phi_mu, fit"] for v in jamming},
    "phi_mu_truth": float(jamming[0.0]["phi_mu, truth"]),
}
print("NOTEBOOK_RESULT " + json.dumps(summary))"""),
]

NOTEBOOKS = {
    "01_simulate_and_collapse.ipynb": NB01,
    "02_fit_rheometer_csv.ipynb": NB02,
    "03_phase_diagrams_what_ifs.ipynb": NB03,
    "04_fit_rheocompass_export.ipynb": NB04,
}


def build(cells) -> nbformat.NotebookNode:
    """A notebook (nbformat 4, no outputs) from ("md" | "code", source) pairs."""
    nb = new_notebook(cells=[new_markdown_cell(src) if kind == "md" else new_code_cell(src) for kind, src in cells])
    nb.metadata["kernelspec"] = KERNELSPEC
    nb.metadata["language_info"] = {"name": "python"}
    return nb


def main() -> list[Path]:
    """Write every notebook next to this script; return the paths."""
    paths = []
    for name, cells in NOTEBOOKS.items():
        nb = build(cells)
        # Stable cell ids keep regenerated notebooks diff-free.
        for i, cell in enumerate(nb.cells):
            cell["id"] = f"{Path(name).stem[:2]}-{i:02d}"
        nbformat.validate(nb)
        path = HERE / name
        nbformat.write(nb, path)
        paths.append(path)
    return paths


if __name__ == "__main__":
    for path in main():
        print("wrote", path)
