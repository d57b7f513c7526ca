"""Make the synthetic flow-curve set shipped with scalingrheo (``flow_curves_synthetic.nc``).

SYNTHETIC: the data are made by :func:`scalingrheo.synthetic.make_flow_curves` from the paper's
fitted functions (:func:`scalingrheo.synthetic.paper_truth`), with phi0, x_c, F0, A and w assumed,
not by the simulator. The demo's default data are simulator output (``flow_curves_default.nc``,
:mod:`scalingrheo.data.make_default_data`); this set is the one with known generating parameters,
for checking a fit (``scalingrheo demo --synthetic``) and for the tests.

Run from the repository root::

    python -m scalingrheo.data.make_synthetic_data

(``-o PATH`` writes elsewhere.) The output is deterministic apart from its ``created`` attribute.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import xarray as xr

from data_schema import FLOW_CURVES, write_dataset
from scalingrheo.synthetic import make_flow_curves, paper_truth, ragged_stress_grid

#: Volume fractions of the set (the paper's range, 0.50-0.565).
PHIS = (0.50, 0.52, 0.54, 0.55, 0.56, 0.565)
#: Stress sigma* of the activity scans (the paper's Fig. 1b).
ACTIVE_SIGMA_STAR = 7.29
#: Active stresses sigma_a* of the scans at ACTIVE_SIGMA_STAR (0 is the passive point).
SIGMA_A_STAR = (0.0, 10.0, 25.0, 50.0, 75.0, 100.0, 125.0, 150.0, 175.0, 200.0)
#: Finite stresses per phi before trimming (log-spaced 0.01-100, shifted per phi), plus inf.
N_STRESSES = 13
#: Relative noise of eta_r (log-normal), of the order of a simulation point's error bar.
NOISE = 0.04
#: No rise of eta_r past its minimum along the activity scans (``active_rise`` of make_flow_curves):
#: the paper's fitted functions have none, and an assumed one biases the fitted g (see README.md).
ACTIVE_RISE = None
SEED = 20261212
FILENAME = "flow_curves_synthetic.nc"
COMMAND = "python -m scalingrheo.data.make_synthetic_data"


def make_synthetic_flow_curves(seed: int = SEED) -> xr.Dataset:
    """The default flow-curve set (synthetic, from the paper's fitted functions).

    Parameters
    ----------
    seed : int
        Random seed of the stress grids and the noise.

    Returns
    -------
    xarray.Dataset
        A valid ``flow_curves`` dataset: ``phi``, ``sigma_star`` (0.01 ... 100 and inf, ragged
        per phi, with sigma* = 7.29 on every curve), ``sigma_a_star`` (0, and 10 ... 200 at
        sigma* = 7.29), ``eta_r`` with 4 % log-normal noise and ``eta_r_err``. No ``n_fc``:
        the scaling model does not predict contact numbers.
    """
    model, params = paper_truth("per_phi", phis=PHIS)
    grids = ragged_stress_grid(PHIS, N_STRESSES, 1e-2, 1e2, seed=seed, include_inf=True)
    # every flow curve passes through the scan stress, so each scan starts from its passive point
    grids = [np.unique(np.append(g, ACTIVE_SIGMA_STAR)) for g in grids]
    flow = make_flow_curves(params, model, phis=PHIS, sigma_star=grids, sigma_a_star=SIGMA_A_STAR,
                            active_sigma_star=ACTIVE_SIGMA_STAR, noise=NOISE, seed=seed, active_rise=ACTIVE_RISE)
    provenance = json.loads(flow.attrs["provenance"])
    provenance.update({
        "synthetic": True,
        "command": COMMAND,
        "what": "SYNTHETIC flow curves from the paper's fitted functions (Bhowmik & Ness: sigma0 = 0.25, beta = 1, "
                "sigma_a0 = 125, alpha = 3.2, C = 7.51 phi - 2.85, delta = 1.48) with ASSUMED phi0 = 0.64, "
                "x_c (phi_mu = 0.58), F0 = 0.5, A = 0.25, w = 1, and 4 % log-normal noise; no rise of eta_r past "
                "its minimum along the activity scans; no contact numbers. Not simulator output.",
        "phis": list(PHIS), "active_sigma_star": ACTIVE_SIGMA_STAR, "sigma_a_star": list(SIGMA_A_STAR),
        "n_stresses": N_STRESSES,
    })
    attrs = dict(flow.attrs)
    attrs["origin"] = "scalingrheo.synthetic (SYNTHETIC: paper's fitted functions, assumed phi0/x_c/F0/A/w)"
    attrs["provenance"] = json.dumps(provenance)
    attrs.pop("schema", None)
    attrs.pop("schema_version", None)
    data = {name: flow[name].values for name in flow.data_vars}
    data["source"] = np.array([f"synthetic (paper_truth, seed {seed})"] * flow.sizes["point"])
    return FLOW_CURVES.build(data, attrs)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m scalingrheo.data.make_synthetic_data", description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--output", default=str(Path(__file__).with_name(FILENAME)),
                        help=f"where to write (default scalingrheo/data/{FILENAME})")
    parser.add_argument("--seed", type=int, default=SEED, help=f"random seed (default {SEED})")
    args = parser.parse_args(argv)
    flow = make_synthetic_flow_curves(args.seed)
    path = write_dataset(flow, args.output)
    print(f"wrote {path}: {flow.sizes['point']} points, {path.stat().st_size / 1e3:.0f} kB (SYNTHETIC)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
