"""A Numba DEM of active, frictional, non-Brownian suspensions under shear (Bhowmik & Ness).

Public API: :func:`simulate` (config → RUN dataset, with checkpoints and restart),
:class:`SimulationConfig`, :class:`SimulationError`, :func:`make_packing`.
"""

from simulator import kernel_cache  # noqa: F401  (first: the kernel cache must be keyed on all the source)
from simulator.config import ConfigError, SimulationConfig
from simulator.packing import Packing, PackingError, make_packing
from simulator.run import CODE_VERSION, SimulationError, simulate

__version__ = "0.1.0"

__all__ = [
    "CODE_VERSION", "ConfigError", "Packing", "PackingError", "SimulationConfig", "SimulationError",
    "make_packing", "simulate",
]
