"""The time integrators, by the name :attr:`SimulationConfig.integrator` gives them.

* ``"inertial"``: :class:`~simulator.integrators.inertial.InertialVerlet`, explicit velocity Verlet
  at finite Stokes number (the paper's scheme);
* ``"overdamped"``: :class:`~simulator.integrators.overdamped.stepper.OverdampedImplicit`, the
  St → 0 limit solved by preconditioned conjugate gradients.

:data:`INTEGRATORS` is the one list of names: :mod:`simulator.config` validates against it and
:func:`integrator_for` builds from it. This module imports no kernel (the classes are imported when
first asked for), so the configuration can read the names without compiling or importing the
simulator's state.

Layout: :mod:`.base` (status codes, the :class:`~simulator.integrators.base.Integrator` interface, the
neighbour-list functions), :mod:`.inertial`, :mod:`.pair_sums` (the inertial pair sums, serial and
threaded), and :mod:`.overdamped` (``resistance``, ``preconditioners``, ``cg``, ``stepper``). Every
integrator takes the pair forces of :mod:`simulator.forces` and the body forces of
:mod:`simulator.body_forces`.
"""

from __future__ import annotations

import importlib

REGISTRY = {
    "inertial": ("simulator.integrators.inertial", "InertialVerlet"),
    "overdamped": ("simulator.integrators.overdamped.stepper", "OverdampedImplicit"),
}
"""Integrator name: (module, class)."""

INTEGRATORS = tuple(REGISTRY)
"""The integrator names a configuration may ask for."""


def integrator_class(name: str):
    """The integrator class of ``name``; a ValueError naming the known ones for another name."""
    try:
        module, cls = REGISTRY[name]
    except KeyError:
        raise ValueError(f"integrator {name!r}: expected one of {INTEGRATORS}") from None
    return getattr(importlib.import_module(module), cls)


def integrator_for(name: str, threads: int = 1, **options):
    """An integrator instance by name, with ``threads`` numba threads and the class's ``options``
    (numerical knobs such as the overdamped ``max_displacement``; benchmarks vary them).

    An integrator whose kernels are serial (the overdamped one) runs on one thread whatever ``threads`` says.
    """
    from simulator.threads import check_threads

    integrator = integrator_class(name)(**options)
    integrator.threads = check_threads(threads)
    return integrator
