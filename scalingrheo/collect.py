"""Where :mod:`scalingrheo.importers.collect` used to be; its names, for code that imports them from here."""

from scalingrheo.importers.collect import (  # noqa: F401
    ETA_R_MAX, CollectedRun, IncompleteSweepWarning, SweepPoints, collect_run, collect_runs, find_runs,
    merge_replica_points, sweep_points,
)
from scalingrheo.importers.collect import __all__  # noqa: F401
