"""The state point and numerical settings of one simulation, in code units (docs/model.md).

Code units: small radius a = 1, solvent viscosity eta_f = 1, shear rate shear_rate = 1 by default.
The physical knobs are the repulsion f_r and the active force f_a; their dimensionless forms are
``gamma_dot_star = 6 pi eta_f a^2 shear_rate / f_r`` (sigma* = eta_r gamma_dot_star / (6 pi)) and
``sigma_a_star = f_a / (6 pi eta_f shear_rate a^2)``.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass
from typing import Any

from simulator.integrators import INTEGRATORS


OVERLAP_TARGET = 0.001
"""Typical contact overlap aimed at by the default k_n: force_scale / k_n, in a (docs/model.md section 2, item 3)."""

REFERENCE_STOKES_NUMBER = 0.01
"""St at which an overdamped run takes its default k_n (the inertial default; 4.16e7)."""

FREE_STIFFNESS_MARGIN = 0.98
"""The default k_n is at least the stiffest spring that the lubrication-limited explicit step still
resolves (DT_SPRING sqrt(m_red/k_n) = dt_lubrication), times this margin: stiffer contacts cost
nothing there and keep overlaps small. Force chains carry many times the typical force: at
phi = 0.56, sigma* = inf (eta_r ~ 1700) the stress rule alone (k_n = 1e7) let overlaps reach 4 % of a."""

ETA_R_GUESS_PHI_FRICTIONAL = 0.585
ETA_R_GUESS_PHI_FRICTIONLESS = 0.64
ETA_R_GUESS_MAX = 2000.0
"""The default k_n sizes the hydrodynamic force with eta_r ~ (1 - phi/phi_m)^-2, capped at 2000, with
phi_m near the frictional (mu_p > 0) or frictionless jamming point of this mixture (docs/model.md section 3):
the rate-controlled stress is not known beforehand, so the guess is that of the thickened state."""

DT_LUBRICATION = 0.25
"""Explicit dt <= 0.25 m / zeta_n(clamped gap) for two small spheres: the alternating mode of a chain
of clamped pairs relaxes at 4 zeta/m, and forward stepping needs dt < 2/rate (half of that, safety)."""

DT_SPRING = 0.1
"""dt <= 0.1 sqrt(m_red / k) for the contact spring k_n and the repulsion's f_r/lambda (period/63)."""

DT_DRAG = 0.1
"""dt <= 0.1 m / (6 pi eta_f a): the one-body drag relaxation."""


OSP_SAMPLES_PER_PERIOD = 8
"""With orthogonal superposition, sample_every may be at most 1/8 of the OSP period in strain,
2 pi / osp_frequency, so that the recorded sigma_yz(t) resolves the oscillation."""


TUMBLING_MODES = ("synchronous", "asynchronous")
"""``tumbling``: every particle redraws its direction at the same times (the default), or each at its own."""

REPULSION_INSIDE_MODES = ("capped", "exponential", "none")
"""``repulsion_inside``: the repulsion for h <= 0 (docs/model.md section 2, item 4)."""

OPTIONAL_DEFAULTS = {"lubrication_rotation": False, "osp_amplitude": 0.0, "osp_frequency": 0.0,
                     "tumbling": "synchronous", "repulsion_inside": "capped"}
"""Fields that :meth:`SimulationConfig.to_dict` leaves out when they have these values."""


class ConfigError(ValueError):
    """A simulation configuration is invalid; the message lists every bad field.

    Attributes
    ----------
    problems : list of str
        One sentence per bad field (a single string is one problem, said in full).
    """

    def __init__(self, problems: str | list[str]):
        if isinstance(problems, str):  # one problem said in full
            self.problems = [problems]
            super().__init__(problems)
            return
        self.problems = list(problems)
        if len(self.problems) == 1:
            super().__init__(f"invalid simulation configuration: {self.problems[0]}")
        else:
            super().__init__("invalid simulation configuration:\n  - " + "\n  - ".join(self.problems))


@dataclass(frozen=True)
class SimulationConfig:
    """Everything that defines one run. Frozen and hashable: its content names its state point.

    Parameters
    ----------
    phi : float
        Volume fraction, 0 < phi <= 0.64.
    N : int
        Number of particles (half radius a, half radius_ratio * a).
    f_r : float
        Repulsion amplitude (code force). 0 means no repulsion: sigma* = inf.
    f_a : float
        Active force amplitude (code force). 0 means a passive run (no activity computed).
    mu_p : float
        Coulomb friction coefficient. 0 keeps no tangential history.
    strain : float
        Total strain to run: a whole number of ``sample_every`` (the run stops exactly there).
    seed : int
        Seed of the packing and the activity.
    shear_rate, eta_f, a : float
        The units (default 1).
    radius_ratio : float
        Large / small radius (1.4).
    k_n : float or None
        Normal stiffness; None picks one from the largest expected force (see ``normal_stiffness``).
    k_t : float or None
        Tangential stiffness; None means 2/7 k_n.
    debye_length : float
        Repulsion decay length lambda (0.02 a).
    tau_p : float or None
        Persistence time; None means 1/shear_rate.
    stokes_number : float
        St = rho shear_rate a^2/eta_f for the inertial integrator.
    integrator : {"inertial", "overdamped"}
        "inertial" (the default): velocity Verlet at Stokes number ``stokes_number``, the paper's
        scheme. "overdamped": the St → 0 limit, velocities from the resistance problem each substep;
        at phi = 0.56, N = 150-500 it costs about what inertial St = 0.01 costs on the frictional
        branch and 1.6-2.9 times less at low stress (docs/benchmarks/integrators.md); it has no
        orthogonal superposition or pump couple yet.
    dt : float or None
        Time step; None derives it from the stiffness and lubrication limits (``max_time_step``).
        Either way the step used (``time_step``) is rounded down to divide ``sample_every``.
    lubrication_cutoff : float
        Lubrication acts for h < lubrication_cutoff * a' (0.5).
    gap_clamp : float
        h_eff = max(h, gap_clamp * a') (0.001).
    lubrication_rotation : bool
        Add the leading-order Jeffrey–Onishi rotational ("pump") lubrication (docs/model.md section 2, item 2 allows
        it as an option; off by default, not in the paper). Per pair with h < lubrication_cutoff a',
        a pure couple T_i = −zeta_r (I − nn)(ω_i − ω_j), T_j = −T_i, with
        zeta_r = (24/5) π eta_f â³ ln(ā / h_eff) (code_force · a · code_time; â = a_i a_j/(a_i + a_j),
        ā = (a_i + a_j)/2, the same clamped h_eff): it resists the relative spin of neighbours that
        roll on each other without slip. No force, so no stress part. Inertial integrator only.
        At its default (False) it is left out of :meth:`to_dict`, so the ids and checkpoints of
        runs made before it existed stay valid.
    osp_amplitude : float
        Orthogonal superposition (docs/model.md): strain amplitude gamma_osp of the oscillating flow
        gamma_osp omega_osp cos(omega_osp t) y z on top of the shear (0: off). Set with ``osp_frequency``.
    osp_frequency : float
        Its angular frequency omega_osp in units of the shear rate (0: off). The perturbation
        variable is ``osp_rate`` = gamma_osp omega_osp / shear_rate. Both are left out of
        :meth:`to_dict` at 0, so the ids and checkpoints of runs without it stay valid. Inertial
        integrator only.
    tumbling : {"synchronous", "asynchronous"}
        When the run-and-tumble directions are redrawn (docs/model.md section 2, item 5).
        "synchronous" (default): all particles every tau_p, at the same times. "asynchronous": each
        particle every tau_p at its own phase, offset by a whole number of steps in [0, tau_p) drawn
        from the seed (the same hash as the directions, so restarts stay exact).
    repulsion_inside : {"capped", "exponential", "none"}
        The repulsion for h <= 0 (docs/model.md section 2, item 4). "capped" (default): -f_r n, the
        value at contact. "exponential": -f_r exp(-h/lambda) n continued into the overlap.
        "none": no repulsion in contact (only the contact spring).
        ``tumbling`` and ``repulsion_inside`` are left out of :meth:`to_dict` at their defaults.
    sample_every : float
        Strain between samples of the time series (with OSP at most 1/8 of its period in strain,
        2 pi / osp_frequency).
    checkpoint_every : float
        Strain between checkpoints.
    max_overlap_abort : float
        Stop with an error when an overlap exceeds this fraction of a' (blow-up guard).
    """

    phi: float
    N: int = 1000
    f_r: float = 1.0
    f_a: float = 0.0
    mu_p: float = 1.0
    strain: float = 10.0
    seed: int = 0
    shear_rate: float = 1.0
    eta_f: float = 1.0
    a: float = 1.0
    radius_ratio: float = 1.4
    k_n: float | None = None
    k_t: float | None = None
    debye_length: float = 0.02
    tau_p: float | None = None
    stokes_number: float = 0.01
    integrator: str = "inertial"
    dt: float | None = None
    lubrication_cutoff: float = 0.5
    gap_clamp: float = 0.001
    lubrication_rotation: bool = False
    osp_amplitude: float = 0.0
    osp_frequency: float = 0.0
    tumbling: str = "synchronous"
    repulsion_inside: str = "capped"
    sample_every: float = 0.01
    checkpoint_every: float = 1.0
    max_overlap_abort: float = 0.1

    def __post_init__(self):
        problems = []

        def need(ok: bool, text: str):
            if not ok:
                problems.append(text)

        need(0 < self.phi <= 0.64, f"phi = {self.phi}: expected 0 < phi <= 0.64")
        need(isinstance(self.N, int) and self.N >= 2, f"N = {self.N}: expected an integer >= 2")
        for name in ("f_r", "f_a", "mu_p", "stokes_number", "osp_amplitude", "osp_frequency"):
            need(getattr(self, name) >= 0 and math.isfinite(getattr(self, name)), f"{name} = {getattr(self, name)}: expected a finite value >= 0")
        for name in ("strain", "shear_rate", "eta_f", "a", "debye_length", "sample_every", "checkpoint_every", "gap_clamp", "lubrication_cutoff", "max_overlap_abort"):
            value = getattr(self, name)
            need(value > 0 and math.isfinite(value), f"{name} = {value}: expected a finite value > 0")
        need(self.radius_ratio >= 1 and math.isfinite(self.radius_ratio), f"radius_ratio = {self.radius_ratio}: expected a finite value >= 1")
        for name in ("k_n", "k_t", "tau_p", "dt"):
            value = getattr(self, name)
            need(value is None or (value > 0 and math.isfinite(value)), f"{name} = {value}: expected a finite value > 0 or None")
        if not problems:
            need(_whole_samples(self.strain, self.sample_every) is not None,
                 f"strain = {self.strain:g} is not a whole number of samples of sample_every = {self.sample_every:g} "
                 + (f"(the smallest strain is {self.sample_every:g})" if self.strain < self.sample_every else
                    f"(the nearest allowed are {math.floor(self.strain / self.sample_every) * self.sample_every:g} "
                    f"and {math.ceil(self.strain / self.sample_every) * self.sample_every:g})"))
        need(self.integrator in INTEGRATORS, f"integrator = {self.integrator!r}: expected one of {INTEGRATORS}")
        need(self.integrator != "inertial" or self.stokes_number > 0, "stokes_number = 0 needs integrator = 'overdamped'")
        need(isinstance(self.seed, int) and self.seed >= 0, f"seed = {self.seed}: expected an integer >= 0")
        need(isinstance(self.lubrication_rotation, bool),
             f"lubrication_rotation = {self.lubrication_rotation!r}: expected true or false")
        need(self.tumbling in TUMBLING_MODES, f"tumbling = {self.tumbling!r}: expected one of {TUMBLING_MODES}")
        need(self.repulsion_inside in REPULSION_INSIDE_MODES,
             f"repulsion_inside = {self.repulsion_inside!r}: expected one of {REPULSION_INSIDE_MODES}")
        need(not (self.lubrication_rotation and self.integrator == "overdamped"),
             "lubrication_rotation = True is not supported by integrator = 'overdamped' yet (its resistance "
             "matrix and preconditioner have no rotational couple); use integrator = 'inertial' or switch it off")
        if not problems:
            problems += self._osp_problems()
        if problems:
            raise ConfigError(problems)

    def _osp_problems(self) -> list[str]:
        """What is wrong with the orthogonal superposition settings (nothing if it is off)."""
        if self.osp_amplitude == 0 and self.osp_frequency == 0:
            return []
        if self.osp_amplitude == 0 or self.osp_frequency == 0:
            return [f"osp_amplitude = {self.osp_amplitude:g}, osp_frequency = {self.osp_frequency:g}: orthogonal "
                    "superposition needs both > 0 (or both 0: off)"]
        problems = []
        if self.integrator != "inertial":
            problems.append(f"orthogonal superposition (osp_amplitude = {self.osp_amplitude:g}) is not supported by "
                            f"integrator = {self.integrator!r} yet (its resistance problem has no oscillating flow); "
                            "use integrator = 'inertial'")
        period = 2 * math.pi / self.osp_frequency
        if self.sample_every > period / OSP_SAMPLES_PER_PERIOD * (1 + 1e-12):
            problems.append(f"sample_every = {self.sample_every:g} is too coarse for osp_frequency = "
                            f"{self.osp_frequency:g}: its period is {period:.4g} strain and sample_every may be at "
                            f"most 1/{OSP_SAMPLES_PER_PERIOD} of it ({period / OSP_SAMPLES_PER_PERIOD:.4g})")
        return problems

    # -- derived quantities -----------------------------------------------------------------
    @property
    def passive(self) -> bool:
        return self.f_a == 0.0

    @property
    def frictional(self) -> bool:
        return self.mu_p > 0.0

    @property
    def repulsive(self) -> bool:
        return self.f_r > 0.0

    @property
    def sigma_a_star(self) -> float:
        return self.f_a / (6 * math.pi * self.eta_f * self.shear_rate * self.a**2)

    @property
    def gamma_dot_star(self) -> float:
        """6 pi eta_f a^2 shear_rate / f_r (inf without repulsion)."""
        return math.inf if self.f_r == 0 else 6 * math.pi * self.eta_f * self.a**2 * self.shear_rate / self.f_r

    @property
    def osp(self) -> bool:
        """Whether orthogonal superposition is on."""
        return self.osp_amplitude > 0.0

    @property
    def osp_rate(self) -> float:
        """Gamma_dot = gamma_osp omega_osp / shear_rate = osp_amplitude osp_frequency (0 without OSP)."""
        return self.osp_amplitude * self.osp_frequency

    @property
    def osp_omega(self) -> float:
        """omega_osp in code units, osp_frequency shear_rate (1/code_time)."""
        return self.osp_frequency * self.shear_rate

    @property
    def flow_rate_max(self) -> float:
        """The largest total rate of the imposed flow, shear_rate sqrt(1 + osp_rate^2) (shear_rate without OSP)."""
        return self.shear_rate * math.sqrt(1.0 + self.osp_rate**2) if self.osp else self.shear_rate

    @property
    def persistence_time(self) -> float:
        return 1.0 / self.shear_rate if self.tau_p is None else self.tau_p

    @property
    def density(self) -> float:
        """rho from St = rho shear_rate a^2 / eta_f."""
        return self.stokes_number * self.eta_f / (self.shear_rate * self.a**2)

    @property
    def expected_eta_r(self) -> float:
        """A rough eta_r, used only to size the default k_n: (1 - phi/phi_m)^-2, at most 2000.

        phi_m = 0.585 with friction and 0.64 without (see ETA_R_GUESS_PHI_*).
        """
        phi_m = ETA_R_GUESS_PHI_FRICTIONAL if self.mu_p > 0 else ETA_R_GUESS_PHI_FRICTIONLESS
        gap = max(1.0 - self.phi / phi_m, ETA_R_GUESS_MAX**-0.5)
        return gap**-2

    @property
    def force_scale(self) -> float:
        """The largest expected typical pair force: max(f_r, f_a, 6 pi eta_f rate a^2 eta_r_guess), with
        rate the largest total flow rate (``flow_rate_max``: the shear rate, or more with OSP)."""
        hydro = 6 * math.pi * self.eta_f * self.flow_rate_max * self.a**2 * self.expected_eta_r
        return max(self.f_r, self.f_a, hydro)

    @property
    def small_mass(self) -> float:
        """m = (4/3) pi rho a^3 of a small sphere."""
        return 4.0 / 3.0 * math.pi * self.density * self.a**3

    @property
    def lubrication_time_step(self) -> float:
        """DT_LUBRICATION m / zeta_n for two small spheres at the clamped gap (explicit stability)."""
        zeta_n = 6 * math.pi * self.eta_f * (self.a / 2) ** 2 / (self.gap_clamp * self.a)
        return DT_LUBRICATION * self.small_mass / zeta_n

    @property
    def normal_stiffness(self) -> float:
        """k_n: the given value, or the larger of two rules.

        * the stress rule, force_scale / (OVERLAP_TARGET a): stiffness scales with the stress;
        * the free stiffness, FREE_STIFFNESS_MARGIN 0.5 m (DT_SPRING / lubrication_time_step)^2:
          the stiffest spring the lubrication-limited explicit step resolves (4e7 at St = 0.01).
          It scales as 1/St; above St = REFERENCE_STOKES_NUMBER it is held at its value there, so
          that a larger St buys a larger step but never softer contacts: at phi = 0.56, N = 1000 the
          1/St rule's softer contacts raised eta_r by 36-47 % at St = 0.03 on the frictional branch,
          the St = 0.01 contacts at St = 0.03 by 6 +- 10 % (sigma* = inf) and 16 +- 12 % (sigma* ~ 5)
          (docs/benchmarks/time_to_accuracy.md).
          An overdamped run has no such step and takes the inertial default at
          St = REFERENCE_STOKES_NUMBER, so that both integrators model the same contacts.
        """
        if self.k_n is not None:
            return self.k_n
        if self.integrator == "overdamped":
            # No explicit step to resolve, but the same contacts as the default inertial run, so that
            # both integrators model the same system: the stress rule alone left 5-7 % overlaps at
            # phi = 0.56 and large sigma*, where soft contacts inflate eta_r (docs/validation.md 3.3).
            return self.replace(integrator="inertial", stokes_number=REFERENCE_STOKES_NUMBER).normal_stiffness
        free = FREE_STIFFNESS_MARGIN * 0.5 * self.small_mass * (DT_SPRING / self.lubrication_time_step) ** 2
        if self.stokes_number > REFERENCE_STOKES_NUMBER:    # never softer than the contacts at St = 0.01
            free = max(free, self.replace(stokes_number=REFERENCE_STOKES_NUMBER).normal_stiffness)
        return max(self.force_scale / (OVERLAP_TARGET * self.a), free)

    @property
    def tangential_stiffness(self) -> float:
        """k_t: the given value, or (2/7) k_n."""
        return self.k_t if self.k_t is not None else 2.0 / 7.0 * self.normal_stiffness

    @property
    def max_time_step(self) -> float:
        """The largest stable step of the explicit inertial scheme (the given dt if set).

        (An overdamped integrator has no inertial limits and should define its own rule.)

        The smallest of: DT_LUBRICATION m / zeta_n for two small spheres at the clamped gap
        (zeta_n = 6 pi eta_f a_hat^2 / (gap_clamp a)); DT_SPRING sqrt(m_red / k_n) and
        sqrt(m_red lambda / f_r) with m_red = m/2; DT_DRAG m / (6 pi eta_f a); m the small mass.
        None of these depends on the flow rate; the faster flow of orthogonal superposition enters
        through the default k_n (``force_scale`` uses ``flow_rate_max``) and so the spring limit.
        """
        if self.dt is not None:
            return self.dt
        if self.integrator == "overdamped":  # one outer step per sample; the overdamped stepper substeps adaptively
            return self.sample_every / self.shear_rate
        m = self.small_mass
        limits = [self.lubrication_time_step, DT_SPRING * math.sqrt(0.5 * m / self.normal_stiffness),
                  DT_DRAG * m / (6 * math.pi * self.eta_f * self.a)]
        if self.f_r > 0:
            limits.append(DT_SPRING * math.sqrt(0.5 * m * self.debye_length / self.f_r))
        return min(limits)

    @property
    def n_samples(self) -> int:
        """Samples of the run: strain / sample_every, a whole number (checked on construction)."""
        return _whole_samples(self.strain, self.sample_every)

    @property
    def steps_per_sample(self) -> int:
        """Steps between samples: sample_every / (shear_rate max_time_step), rounded up."""
        return max(1, math.ceil(self.sample_every / (self.shear_rate * self.max_time_step) * (1 - 1e-12)))

    @property
    def time_step(self) -> float:
        """dt used: the largest step <= max_time_step that divides sample_every exactly."""
        return self.sample_every / self.shear_rate / self.steps_per_sample

    # -- conversion -------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """All fields, except opt-in model options left at their default (``OPTIONAL_DEFAULTS``).

        Those came after state-point ids and checkpoints existed; leaving them out at their default
        keeps the ids and checkpoints of the runs made before them (``from_dict`` restores them).
        """
        d = dataclasses.asdict(self)
        for name, default in OPTIONAL_DEFAULTS.items():
            if d[name] == default:
                del d[name]
        return d

    def replace(self, **changes) -> "SimulationConfig":
        return dataclasses.replace(self, **changes)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "SimulationConfig":
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ConfigError(f"unknown simulation setting(s) {unknown}; known: {sorted(known)}")
        return cls(**d)

    @classmethod
    def from_toml(cls, path) -> "SimulationConfig":
        with open(path, "rb") as fh:
            return cls.from_dict(tomllib.load(fh))

    @classmethod
    def from_sigma_a_star(cls, sigma_a_star: float, **kwargs) -> "SimulationConfig":
        """Make a config whose active force gives the requested sigma*_a."""
        probe = cls(**kwargs)
        return probe.replace(f_a=sigma_a_star * 6 * math.pi * probe.eta_f * probe.shear_rate * probe.a**2)

    @classmethod
    def from_gamma_dot_star(cls, gamma_dot_star: float, **kwargs) -> "SimulationConfig":
        """Make a config whose repulsion gives the requested dimensionless rate (inf: f_r = 0)."""
        probe = cls(**kwargs)
        return probe.replace(f_r=repulsion_for_gamma_dot_star(gamma_dot_star, probe.eta_f, probe.a, probe.shear_rate))


def repulsion_for_gamma_dot_star(gamma_dot_star: float, eta_f: float = 1.0, a: float = 1.0,
                                 shear_rate: float = 1.0) -> float:
    """f_r = 6 pi eta_f a^2 shear_rate / gamma_dot_star (0, no repulsion, for gamma_dot_star = inf).

    Raises
    ------
    ConfigError
        If ``gamma_dot_star`` is not > 0 (0 would need an infinite repulsion; NaN means nothing).
    """
    if not gamma_dot_star > 0:
        raise ConfigError(f"gamma_dot_star = {gamma_dot_star}: expected a value > 0 (inf: no repulsion, "
                          "sigma* = inf)")
    return 0.0 if math.isinf(gamma_dot_star) else 6 * math.pi * eta_f * a**2 * shear_rate / gamma_dot_star


WHOLE_SAMPLE_TOLERANCE = 1e-9
"""Relative slack of ``strain / sample_every`` around a whole number (decimal strains are not exact in binary)."""


def _whole_samples(strain: float, sample_every: float) -> int | None:
    """strain / sample_every as a whole number >= 1, or None if it is not one."""
    ratio = strain / sample_every
    n = round(ratio)
    if n < 1 or abs(ratio - n) > WHOLE_SAMPLE_TOLERANCE * n:
        return None
    return n
