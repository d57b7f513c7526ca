"""The Numba kernel cache is keyed on all of the simulator's source (simulator.kernel_cache)."""

import shutil
from pathlib import Path

from numba.core import config

import simulator
from simulator import forces, kernel_cache


def test_numba_caches_the_kernels_in_the_directory_named_after_the_source():
    assert config.CACHE_DIR == str(kernel_cache.CACHE_DIR)
    assert kernel_cache.CACHE_DIR.name == f"numba-{kernel_cache.source_hash()}"
    # a kernel's cache lives there, not next to its own source file only
    assert str(forces.pair_forces._cache._cache_path).startswith(str(kernel_cache.CACHE_DIR))


def test_changing_any_source_file_changes_the_cache_directory(tmp_path):
    copy = tmp_path / "simulator"
    shutil.copytree(Path(simulator.__file__).parent, copy, ignore=shutil.ignore_patterns("__pycache__"))
    before = kernel_cache.source_hash(copy)
    assert before == kernel_cache.source_hash()               # the same tree, the same key
    forces_py = copy / "forces.py"
    forces_py.write_text(forces_py.read_text() + "\n# a change in a callee only\n")
    assert kernel_cache.source_hash(copy) != before          # the integrators' cached code is not reused
