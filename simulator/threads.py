"""How many threads the compiled kernels use: a run-time choice, not part of the physics.

The thread count never enters :class:`~simulator.config.SimulationConfig`, ids or checkpoints:
the threaded kernels give the same numbers bit for bit with any number of threads (see
:mod:`simulator.integrators.pair_sums`), so a run may be resumed with another count, and a 32-core node
repeats a laptop's run as far as the thread count goes (another CPU or libm may still round exp
and log differently).

A kernel written with ``prange`` is compiled twice (:func:`serial_and_threaded`). One thread runs
the serial compilation, in which ``prange`` is a plain ``range``: it executes the same loops in the
same order and never starts numba's thread pool. That matters beyond the cost of starting threads:
numba's default threading layer on Linux is GNU OpenMP, and a process that has compiled or run a
``parallel=True`` kernel cannot ``fork`` a child that runs one (numba terminates the child). The
sweep forks its workers (:mod:`simulator.sweep`), so single-threaded runs must leave OpenMP alone.
"""

from __future__ import annotations

import contextlib
import operator
import os
import types
from typing import Callable, Iterator

from numba import config, njit

WAIT_POLICY = "PASSIVE"
"""``OMP_WAIT_POLICY`` set for numba's OpenMP threads unless the environment names one. GNU
OpenMP's default lets a thread that waits at the end of a parallel loop spin for a while: on a
machine whose cores are shared with other jobs the spinning threads take the cores from the
working ones. Measured (docs/benchmarks/parallel.md, 2 cores): at load 4–7, 2 spinning (``ACTIVE``)
threads were 1.6–2.9x slower than one thread and ``PASSIVE`` ones 1.09–1.27x faster; on a quiet
machine the two were alike at N = 4000 (1.25x, 1.27x) and ``ACTIVE`` was better at N = 1000 (1.17x
against 0.93x), so this default favours shared machines."""


def check_threads(threads: int, local: bool = True) -> int:
    """``threads`` as an int, or a ValueError that says what is allowed.

    Parameters
    ----------
    threads : int
    local : bool
        Also check that this process may start that many threads (False for threads that will run
        in another process, perhaps on another machine).

    Raises
    ------
    ValueError
        If ``threads`` is not a whole number >= 1, or (``local``) exceeds the threads numba may
        start in this process (``NUMBA_NUM_THREADS``, by default the number of cores).
    """
    try:
        count = operator.index(threads)
    except TypeError:
        count = 0
    if isinstance(threads, bool) or count < 1:
        raise ValueError(f"threads = {threads!r}: expected a whole number >= 1")
    limit = config.NUMBA_NUM_THREADS
    if local and count > limit:
        raise ValueError(
            f"threads = {count}: numba may start at most {limit} threads in this process (NUMBA_NUM_THREADS, "
            "by default the number of cores); ask for fewer, or set NUMBA_NUM_THREADS before starting Python")
    return count


@contextlib.contextmanager
def numba_threads(threads: int) -> Iterator[None]:
    """Run the body with numba's thread count set to ``threads``; the previous count is restored.

    One thread changes nothing (and does not start numba's thread pool): the caller runs the serial
    compilation of its kernel instead (:func:`serial_and_threaded`). More threads also set
    ``OMP_WAIT_POLICY`` to :data:`WAIT_POLICY` if the environment has none and OpenMP is not yet
    loaded.
    """
    threads = check_threads(threads)
    if threads == 1:
        yield
        return
    # before numba loads GNU OpenMP (which reads it once): waiting threads sleep instead of spinning
    os.environ.setdefault("OMP_WAIT_POLICY", WAIT_POLICY)
    import numba

    previous = numba.get_num_threads()
    numba.set_num_threads(threads)
    try:
        yield
    finally:
        numba.set_num_threads(previous)


def serial_and_threaded(kernel: Callable) -> tuple[Callable, Callable]:
    """Compile a kernel that loops with ``prange`` twice: serially, and with numba's threads.

    Returns
    -------
    serial, threaded : numba dispatchers
        Both cached on disk. ``threaded`` is compiled only when it is first called.

    Numba's on-disk cache names a kernel by its qualified name and does not tell a serial from a
    parallel compilation of the same function, so the threaded one is compiled from a copy of the
    function named ``<name>_threaded``.
    """
    serial = njit(cache=True)(kernel)
    twin = types.FunctionType(kernel.__code__, kernel.__globals__, kernel.__name__ + "_threaded",
                              kernel.__defaults__, kernel.__closure__)
    twin.__qualname__ = kernel.__qualname__ + "_threaded"
    twin.__module__ = kernel.__module__
    twin.__doc__ = kernel.__doc__
    threaded = njit(cache=True, parallel=True)(twin)
    return serial, threaded
