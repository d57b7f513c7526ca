"""What scalingrheo's data are: run, flow-curve set and collapse-result schemas and their I/O.

The importers of real files (rheometer tables, LAMMPS logs, LF-DEM output) are in
:mod:`scalingrheo.importers`, which averages simulator runs with :mod:`scalingrheo.steady`.
"""

from data_schema.collapse_result import COLLAPSE_RESULT
from data_schema.errors import DataFileError, Problem, SchemaError
from data_schema.flow_curves import FLOW_CURVES, perturbation_label, perturbation_name, stress_name, viscosity_name
from data_schema.io import SCHEMAS, atomic_write_bytes, read_dataset, schema_of, write_dataset
from data_schema.run import RUN
from data_schema.spec import Attribute, DatasetSchema, Variable

__all__ = [
    "COLLAPSE_RESULT", "FLOW_CURVES", "RUN", "SCHEMAS",
    "Attribute", "DataFileError", "DatasetSchema", "Problem", "SchemaError", "Variable",
    "atomic_write_bytes", "perturbation_label", "perturbation_name", "read_dataset", "schema_of", "stress_name",
    "viscosity_name", "write_dataset",
]
