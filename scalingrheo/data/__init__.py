"""Data shipped with scalingrheo, and their loaders.

The default flow-curve set of ``scalingrheo demo`` (simulator output: passive flow curves and
orthogonal-superposition scans), the passive flow curves at N = 1000 that it holds, the activity
set (passive curves at N = 200 and activity scans, which thicken in our simulations), a synthetic
set made from the paper's fitted functions and one run with a configuration snapshot. The files
are read with :mod:`importlib.resources` (:func:`default_data_path`), so they work from an
installed package as well as from a source checkout. What they are and the commands that made them are in
``scalingrheo/data/README.md``.

Examples
--------
``flow, label = scalingrheo.data.load_flow_curves()`` reads the default set;
``load_flow_curves(shipped="activity")`` the activity set, ``load_flow_curves(synthetic=True)`` the
synthetic one; ``load_flow_curves("mine.nc")`` a file.
"""

from __future__ import annotations

import os
from importlib import resources
from typing import TYPE_CHECKING

from data_schema import read_dataset

if TYPE_CHECKING:
    import xarray as xr

__all__ = ["ACTIVITY_DATA", "DEFAULT_DATA", "DEFAULT_RUN", "PASSIVE_N1000_DATA", "SHIPPED", "SYNTHETIC_DATA",
           "default_data_path", "load_flow_curves", "load_run"]

#: Name of the flow-curve set shipped in ``scalingrheo/data``: simulator output (see its README).
DEFAULT_DATA = "flow_curves_default.nc"
#: The shipped activity set: the passive flow curves and activity scans (simulator output).
ACTIVITY_DATA = "flow_curves_activity.nc"
#: The shipped passive flow curves at N = 1000 (simulator output; the passive points of the default set).
PASSIVE_N1000_DATA = "flow_curves_passive_N1000.nc"
#: The shipped SYNTHETIC set, made from the paper's fitted functions (known generating values).
SYNTHETIC_DATA = "flow_curves_synthetic.nc"
#: The shipped flow-curve sets by name.
SHIPPED = {"default": DEFAULT_DATA, "activity": ACTIVITY_DATA, "passive_N1000": PASSIVE_N1000_DATA,
           "synthetic": SYNTHETIC_DATA}
#: Name of the shipped run with a configuration snapshot (for the force-chain picture).
DEFAULT_RUN = "run_snapshot_default.nc"


def default_data_path(synthetic: bool = False, shipped: str = "default"):
    """A shipped flow-curve set, as an :mod:`importlib.resources` Traversable.

    ``shipped`` is one of :data:`SHIPPED` (``"default"``, ``"activity"``, ``"passive_N1000"``, ``"synthetic"``);
    ``synthetic=True`` is the same as ``shipped="synthetic"``. Use it with
    ``importlib.resources.as_file`` (or :func:`load_flow_curves`) to get a path; it works from an
    installed package as well as from a source checkout.
    """
    return resources.files("scalingrheo.data").joinpath(_shipped_name(synthetic, shipped))


def _shipped_name(synthetic: bool, shipped: str) -> str:
    if synthetic:
        shipped = "synthetic"
    if shipped not in SHIPPED:
        raise ValueError(f"no shipped flow-curve set {shipped!r}; the shipped sets are {', '.join(SHIPPED)}")
    return SHIPPED[shipped]


def load_run(path: str | os.PathLike | None = None) -> tuple[xr.Dataset, str]:
    """Read and validate a run dataset: ``path``, or the shipped snapshot run when None.

    Returns
    -------
    (xarray.Dataset, str)
        The dataset and a label for the report.
    """
    if path is not None:
        return read_dataset(path, "run"), str(path)
    with resources.as_file(resources.files("scalingrheo.data").joinpath(DEFAULT_RUN)) as real:
        run = read_dataset(real, "run")
    return run, f"scalingrheo/data/{DEFAULT_RUN} (shipped with the package)"


def load_flow_curves(path: str | os.PathLike | None = None, *, synthetic: bool = False,
                     shipped: str = "default") -> tuple[xr.Dataset, str]:
    """Read and validate a flow-curve set: ``path``, or a shipped one when None.

    Parameters
    ----------
    path : path-like, optional
        A flow_curves dataset (.nc).
    synthetic : bool
        Without ``path``: the shipped synthetic set (``flow_curves_synthetic.nc``); the same as
        ``shipped="synthetic"``.
    shipped : str
        Without ``path``: which shipped set, one of :data:`SHIPPED`: ``"default"`` (simulator
        output with orthogonal-superposition scans, ``flow_curves_default.nc``), ``"activity"``
        (simulator output with activity scans, ``flow_curves_activity.nc``), ``"passive_N1000"`` (the
        passive flow curves at N = 1000, ``flow_curves_passive_N1000.nc``) or ``"synthetic"``.

    Returns
    -------
    (xarray.Dataset, str)
        The dataset and a label for the report (the path, or the package resource).
    """
    if path is not None:
        return read_dataset(path, "flow_curves"), str(path)
    name = _shipped_name(synthetic, shipped)
    with resources.as_file(resources.files("scalingrheo.data").joinpath(name)) as real:
        flow = read_dataset(real, "flow_curves")
    return flow, f"scalingrheo/data/{name} (shipped with the package)"
