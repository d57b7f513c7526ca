"""A Numba DEM of active, frictional, non-Brownian suspensions under shear (Bhowmik & Ness)."""

from simulator.config import ConfigError, SimulationConfig

__all__ = ["ConfigError", "SimulationConfig"]
