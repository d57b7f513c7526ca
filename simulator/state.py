"""The simulation state: plain NumPy arrays that the kernels mutate and the checkpoint saves.

A :class:`System` holds everything that evolves (positions, velocities, spins, forces of the last
evaluation, the neighbour list and its tangential history, the run-and-tumble directions, the step
counter) and the fixed parameters in the records the kernels read (``params``, ``flags``;
:mod:`simulator.parameters`). Time is an integer step count: t = step · dt and strain =
shear_rate · t exactly, so chunked and resumed runs see the same numbers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from simulator import forces as fk
from simulator import parameters
from simulator.box import wrap_particle
from simulator.config import SimulationConfig
from simulator.neighbours import NeighbourList, allocate, max_pair_range

SKIN = 0.3
"""Verlet skin (a). It changes only the summation order of the pair forces, not the physics."""


@njit(cache=True)
def le_shift_at(step, dt, shear_rate, box_length):
    """Lees–Edwards x offset after ``step`` steps: ((shear_rate · step · dt) mod 1) · L (a)."""
    strain = shear_rate * (step * dt)
    return (strain - math.floor(strain)) * box_length


@njit(cache=True)
def osp_law(amplitude, omega, phase):
    """The orthogonal superposition at phase omega_osp t: the z strain of the images
    gamma_osp sin(omega_osp t) and its rate gamma_osp omega_osp cos(omega_osp t). The one place
    of the law; :func:`osp_at` (from the step) and :func:`osp_strain` (from the strain) give it
    their phase."""
    return amplitude * math.sin(phase), amplitude * omega * math.cos(phase)


@njit(cache=True)
def osp_at(step, dt, amplitude, omega, box_length):
    """Orthogonal superposition after ``step`` steps (t = step · dt): the z offset of the image
    above the box, (strain_z mod 1) · L (a), and the rate gamma_dot_z(t) (:func:`osp_law`)."""
    strain_z, rate_z = osp_law(amplitude, omega, omega * (step * dt))
    return (strain_z - math.floor(strain_z)) * box_length, rate_z


def set_osp_state(params: np.ndarray, flags: np.ndarray, step: int) -> None:
    """Set the z offset and rate of orthogonal superposition in the record ``params`` for ``step`` (if it is on)."""
    if flags[0].osp:
        p = params[0]
        p.shift_z, p.rate_z = osp_at(step, p.dt, p.osp_amplitude, p.osp_omega, p.box_length)


def set_step_offsets(params: np.ndarray, flags: np.ndarray, step: int) -> None:
    """Set the time-dependent fields of the record ``params`` for ``step``: the Lees–Edwards x offset
    (:func:`le_shift_at`) and, with orthogonal superposition, its z offset and rate (:func:`set_osp_state`)."""
    p = params[0]
    p.shift = le_shift_at(step, p.dt, p.shear_rate, p.box_length)
    set_osp_state(params, flags, step)


@njit(cache=True)
def osp_strain(params, strain):
    """The z strain of the images (:func:`osp_law`) at t = strain / shear_rate (0 without
    orthogonal superposition): the z offset of the image n_y boxes up is n_y times it, times L."""
    p = params[0]
    return osp_law(p.osp_amplitude, p.osp_omega, p.osp_omega * strain / p.shear_rate)[0]


@njit(cache=True)
def in_box(x, y, z, box_length):
    """Whether the point (x, y, z) is inside the primary box [0, L)³ (for a particle's position:
    then :func:`wrap_counting_images` has nothing to do).

    The stepping loops test this first and call :func:`wrap_counting_images` only for the few
    particles that left: that helper takes three arrays and eight numbers, which LLVM did not
    inline, and calling it for every particle cost 60 ns per particle and step
    (docs/benchmarks/simulator.md, "Helpers that take many arrays"). It takes numbers, not the
    position array, so that a threaded loop does not update that array's reference count (an
    atomic operation on memory both threads share) for every particle.
    """
    return 0.0 <= x < box_length and 0.0 <= y < box_length and 0.0 <= z < box_length


@njit(cache=True)
def wrap_counting_images(pos, vel, image, i, box_length, shift, shear_rate, strain, shift_z=0.0, rate_z=0.0,
                         strain_z=0.0):
    """:func:`~simulator.box.wrap_particle` for particle ``i``, keeping its image counts ``image[i]``.

    The unwrapped position (:func:`unwrapped_position`) is
    r + (n_x L + n_y strain L, n_y L, n_z L + n_y strain_z L): across y, the image n_y boxes up moves
    with the Lees–Edwards offsets, in x by the strain and, under orthogonal superposition, in z by
    strain_z = gamma_osp sin(omega_osp t) (:func:`osp_strain`; ``shift_z`` and ``rate_z`` are its offset
    mod L and rate, 0 without). The whole part of an offset is W = round(strain − shift/L) (in z
    W_z = round(strain_z − shift_z/L)). A wrap through the top (y − L, x − shift, z − shift_z) adds 1
    to n_y, −W to n_x and −W_z to n_z; one through the bottom the reverse; a wrap in x or z by ±L
    takes ∓1 from n_x or n_z. The unwrapped position is therefore continuous in time: it moves only
    by the step's displacement, and its velocity is the lab velocity plus n_y L (shear_rate, 0,
    gamma_dot_z) (the image's affine velocity).
    """
    x0 = pos[i, 0]
    y0 = pos[i, 1]
    z0 = pos[i, 2]
    if in_box(x0, y0, z0, box_length):
        return  # no wrap, no image change
    wrap_particle(pos, vel, i, box_length, shift, shear_rate, shift_z, rate_z)
    ky = round((pos[i, 1] - y0) / box_length)
    kx = round((pos[i, 0] - x0 - ky * shift) / box_length)
    kz = round((pos[i, 2] - z0 - ky * shift_z) / box_length)
    if ky != 0:
        image[i, 1] -= ky
        image[i, 0] += ky * round(strain - shift / box_length)
        image[i, 2] += ky * round(strain_z - shift_z / box_length)
    image[i, 0] -= kx
    image[i, 2] -= kz


@njit(cache=True)
def unwrapped_position(pos, image, i, strain, box_length, strain_z=0.0):
    """Particle ``i``'s unwrapped position (x, y, z) at ``strain`` (and z strain ``strain_z``; see
    :func:`wrap_counting_images`)."""
    return (pos[i, 0] + (image[i, 0] + image[i, 1] * strain) * box_length,
            pos[i, 1] + image[i, 1] * box_length,
            pos[i, 2] + (image[i, 2] + image[i, 1] * strain_z) * box_length)


def unwrapped_positions(system: "System") -> np.ndarray:
    """All unwrapped positions (N, 3) of a system at its current strain (a)."""
    image = system.image.astype(np.float64)
    out = system.pos + image * system.box_length
    out[:, 0] += image[:, 1] * system.strain * system.box_length
    out[:, 2] += image[:, 1] * osp_strain(system.params, system.strain) * system.box_length
    return out


# Entries of the integer counter vector.
C_STEP = 0          # steps done since strain 0
C_STEP_AT_BUILD = 1  # step of the last neighbour-list build
C_BUILDS = 2        # number of builds
C_STRESS_STEPS = 3  # force evaluations added into the stress accumulator since its reset
N_COUNTERS = 4


@dataclass
class System:
    """State of one simulation, in code units.

    Attributes
    ----------
    pos, vel, omega : (N, 3) float arrays
        Positions in [0, L)³ (a), lab-frame velocities and angular velocities.
    radius, mass, inertia : (N,) float arrays
        a_i, m_i = (4/3) π ρ a_i³ and I_i = (2/5) m_i a_i².
    force, torque : (N, 3) float arrays
        Total force and torque of the last evaluation (needed by the next half kick).
    orientation : (N, 3) float array
        Run-and-tumble directions e_i (components ±1).
    disp : (N, 3) float array
        Non-affine displacement since the last list build (a).
    nlist : NeighbourList
    params, flags : one-element record arrays
        The parameter and flag records of the kernels (:mod:`simulator.parameters`).
    counters : int64 array (N_COUNTERS,)
    stress : (3, 6) float array
        Σ r ⊗ F_i per pair force type, summed over ``counters[C_STRESS_STEPS]`` evaluations.
    image : (N, 3) int64 array
        Periodic image counts of each particle (:func:`wrap_counting_images`), for the unwrapped
        positions of the one-body stresses.
    body_stress : (2, 6) float array
        −Σ_i (r_i − r̄) ⊗ F_i of the one-body forces, rows ``forces.B_SWIM`` (activity) and
        ``forces.B_DRAG``, summed like ``stress`` (:func:`simulator.body_forces.one_body_stress`).
    stats : float array (forces.N_STATS,)
        Largest overlap since the last reset.
    box_length : float
    seed : int
    tumble_steps : int
        Steps between run-and-tumble redraws.
    """

    pos: np.ndarray
    vel: np.ndarray
    omega: np.ndarray
    radius: np.ndarray
    mass: np.ndarray
    inertia: np.ndarray
    force: np.ndarray
    torque: np.ndarray
    orientation: np.ndarray
    disp: np.ndarray
    nlist: NeighbourList
    params: np.ndarray
    flags: np.ndarray
    counters: np.ndarray
    stress: np.ndarray
    stats: np.ndarray
    box_length: float
    seed: int
    tumble_steps: int
    image: np.ndarray
    body_stress: np.ndarray

    @property
    def n(self) -> int:
        return self.pos.shape[0]

    @property
    def dt(self) -> float:
        return float(self.params[0].dt)

    @property
    def shear_rate(self) -> float:
        return float(self.params[0].shear_rate)

    @property
    def step(self) -> int:
        return int(self.counters[C_STEP])

    @property
    def strain(self) -> float:
        return self.shear_rate * (self.step * self.dt)

    @property
    def volume(self) -> float:
        return self.box_length**3

    @property
    def max_range(self) -> float:
        return max_pair_range(self.radius, self.nlist.reach)

    # arrays that define the state, for checkpoints and comparisons
    STATE_ARRAYS = ("pos", "vel", "omega", "force", "torque", "orientation", "disp", "counters", "params", "flags",
                    "image")
    LIST_ARRAYS = ("pair_i", "pair_j", "xi", "sliding", "n_pairs")


def make_params(config: SimulationConfig, box_length: float) -> tuple[np.ndarray, np.ndarray]:
    """The kernels' parameter and flag records for a configuration, at strain 0 (:mod:`simulator.parameters`)."""
    params = parameters.build(parameters.PARAMETERS, config, box_length)
    flags = parameters.build(parameters.FLAGS, config, box_length)
    set_step_offsets(params, flags, 0)
    return params, flags


def make_system(config: SimulationConfig, pos: np.ndarray, radius: np.ndarray, box_length: float) -> System:
    """A system at strain 0 from a configuration and particle positions and radii (in a).

    Velocities start on the affine flow, u = U∞(y), ω = Ω∞ (with the orthogonal superposition
    rate gamma_dot_z(0) if it is on). Forces are not yet computed (the integrator's ``prepare`` does that).
    """
    pos = np.ascontiguousarray(pos, dtype=np.float64).copy()
    radius = np.ascontiguousarray(radius, dtype=np.float64).copy()
    n = pos.shape[0]
    rho = config.density
    mass = (4.0 / 3.0) * math.pi * rho * radius**3
    inertia = 0.4 * mass * radius**2
    params, flags = make_params(config, box_length)
    vel = np.zeros((n, 3))
    vel[:, 0] = config.shear_rate * pos[:, 1]
    omega = np.zeros((n, 3))
    omega[:, 2] = -0.5 * config.shear_rate
    if config.osp:
        vel[:, 2] = params[0].rate_z * pos[:, 1]
        omega[:, 0] = 0.5 * params[0].rate_z
    dt = float(params[0].dt)
    tumble_steps = max(1, int(round(config.persistence_time / dt)))
    return System(
        pos=pos, vel=vel, omega=omega, radius=radius, mass=mass, inertia=inertia,
        force=np.zeros((n, 3)), torque=np.zeros((n, 3)), orientation=np.zeros((n, 3)),
        disp=np.zeros((n, 3)),
        nlist=allocate(radius, box_length, config.lubrication_cutoff * 1.0, SKIN),
        params=params, flags=flags, counters=np.zeros(N_COUNTERS, np.int64),
        stress=np.zeros((3, 6)), stats=np.zeros(fk.N_STATS),
        box_length=float(box_length), seed=int(config.seed), tumble_steps=tumble_steps,
        image=np.zeros((n, 3), np.int64), body_stress=np.zeros((fk.N_BODY_STRESS, 6)),
    )
