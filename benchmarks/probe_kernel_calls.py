"""Which helper calls the compiled stepping kernels still make (run on demand, not a test).

    python benchmarks/probe_kernel_calls.py

Numba passes each array argument as nine machine values, and LLVM does not inline a helper that
takes many of them: such a helper stays a call, with a reference-count update per array, and in a
loop over particles or pairs that call can cost more than the helper's arithmetic (60-70 ns per
particle and step for the inertial kernel's old kick; docs/benchmarks/simulator.md, "Helpers that
take many arrays"). This probe compiles the kernels afresh (numba's on-disk cache holds no LLVM
IR), runs a few steps of a small system with each integrator (the inertial one also on two
threads), and lists, per kernel, the functions of the simulator that its LLVM IR still calls,
with the number of call sites. A helper that a kernel calls once per step is harmless; one called
inside a loop over particles or pairs is what to look at.
"""

from __future__ import annotations

import re
from collections import Counter

import numba.core.dispatcher as dispatcher

MANGLED = re.compile(r"call [^@\n]*@_ZN(\w+)")
"""A call of a numba-compiled function: its mangled name, a run of <length><identifier> parts
(then numba's suffixes, which :func:`_demangle` stops at)."""


def _demangle(parts: str) -> str:
    names, k = [], 0
    while k < len(parts) and parts[k].isdigit():
        j = k
        while j < len(parts) and parts[j].isdigit():
            j += 1
        length = int(parts[k:j])
        names.append(parts[j:j + length])
        k = j + length
    return ".".join(names)


def calls_of(kernel) -> Counter:
    """The simulator functions that the LLVM IR of ``kernel`` calls, with their call sites."""
    found = Counter()
    own = kernel.py_func.__name__
    for ir in kernel.inspect_llvm().values():
        for match in MANGLED.finditer(ir):
            name = _demangle(match.group(1))
            if name.startswith("simulator.") and not name.endswith("." + own):
                found[name] += 1
    return found


def main() -> int:
    dispatcher.Dispatcher.enable_caching = lambda self: None  # compile afresh, so that the IR is there

    from simulator import SimulationConfig, simulate
    from simulator.integrators import inertial
    from simulator.integrators.overdamped import stepper

    base = dict(phi=0.5, N=60, f_r=10.0, mu_p=1.0, seed=1, strain=0.01, sample_every=0.01)
    simulate(SimulationConfig(**base), progress=False)
    simulate(SimulationConfig(**base), progress=False, threads=2)
    simulate(SimulationConfig(**base, integrator="overdamped", stokes_number=0.0), progress=False)
    kernels = {"inertial, one thread": inertial._advance_verlet,
               "inertial, threads": inertial._advance_verlet_threaded,
               "overdamped": stepper._advance_overdamped}
    for label, kernel in kernels.items():
        print(f"{label} ({kernel.py_func.__module__}.{kernel.py_func.__name__}):")
        for name, sites in sorted(calls_of(kernel).items()):
            print(f"    {sites} x {name}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
