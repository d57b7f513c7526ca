"""scalingrheo: the rheology of dense suspensions, from flow curves to the universal scaling collapse."""

__version__ = "0.1.0"
