"""The packages depend one way: data_schema at the bottom, simulator and scalingrheo on it."""

from __future__ import annotations

import subprocess
import sys

import pytest


def _imported_after(statement: str) -> set[str]:
    code = f"import sys; {statement}; print(' '.join(sorted({{m.split('.')[0] for m in sys.modules}})))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return set(out.stdout.split())


@pytest.mark.parametrize("statement, forbidden", [
    ("import data_schema", {"scalingrheo", "simulator"}),
    ("import simulator, simulator.sweep", {"scalingrheo"}),
    ("import scalingrheo.importers, scalingrheo.targeting, scalingrheo.collect, scalingrheo.flags", {"simulator"}),
])
def test_no_upward_imports(statement, forbidden):
    assert not (_imported_after(statement) & forbidden)
