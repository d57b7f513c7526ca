"""The pieces of the universal scaling form and the model that assembles them.

The scaling form (PHYSICS.md section 4, Ramaswamy et al. 2023/2025, Barth et al. 2025):

    x = f(sigma) C(phi) g(sigma_a) / (phi0 - phi),     eta_r (phi0 - phi)^2 = F(x),

with F -> F0 as x -> 0 and F ~ A (x_c - x)^(-delta) as x -> x_c. Internally the gauge is fixed at
``x_c = 1`` (C absorbs the scale); :func:`to_gauge` converts to any other x_c, for instance the
normalization of a paper.

All functions are vectorized over NumPy arrays, accept ``sigma = inf`` (f = 1) and ``sigma -> 0``
(f underflows to 0 without warnings), and return ``inf`` where the model is jammed (x >= x_c or
phi >= phi0) rather than NaN.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

CROSSOVERS = ("ramaswamy", "asymptote", "wyart_cates")
ANISOTROPIES = ("per_phi", "linear", "quadratic")
PERTURBATIONS = (None, "stretched_exp", "onset_shift")


# --------------------------------------------------------------------------------------------
# f, g, C
# --------------------------------------------------------------------------------------------
def log_onset_f(sigma, sigma0: float, beta: float) -> np.ndarray:
    """ln f(sigma) = -(sigma0/sigma)^beta. ``sigma = inf`` gives 0; ``sigma = 0`` gives -inf."""
    sigma = np.asarray(sigma, dtype=float)
    with np.errstate(divide="ignore", over="ignore"):
        return -np.power(sigma0 / sigma, beta)


def onset_f(sigma, sigma0: float, beta: float) -> np.ndarray:
    """Fraction of frictional contacts f(sigma) = exp[-(sigma0/sigma)^beta] (paper: sigma0 = 0.25, beta = 1)."""
    return np.exp(log_onset_f(sigma, sigma0, beta))


def log_perturbation_g(sigma_a, sigma_a0: float, alpha: float) -> np.ndarray:
    """ln g(sigma_a) = -(sigma_a/sigma_a0)^alpha; 0 at sigma_a = 0."""
    sigma_a = np.asarray(sigma_a, dtype=float)
    with np.errstate(over="ignore"):
        return -np.power(np.maximum(sigma_a, 0.0) / sigma_a0, alpha)


def perturbation_g(sigma_a, sigma_a0: float, alpha: float) -> np.ndarray:
    """Suppression of frictional contacts by a perturbation, g = exp[-(sigma_a/sigma_a0)^alpha] (paper: 125, 3.2)."""
    return np.exp(log_perturbation_g(sigma_a, sigma_a0, alpha))


def anisotropy_linear(phi, c1: float, c0: float) -> np.ndarray:
    """C(phi) = c1 phi + c0 (paper: c1 = 7.51, c0 = -2.85, in its own x_c normalization)."""
    return c1 * np.asarray(phi, dtype=float) + c0


def anisotropy_quadratic(phi, c2: float, c1: float, c0: float) -> np.ndarray:
    """C(phi) = c2 phi^2 + c1 phi + c0: the smallest smooth form with an interior maximum (experiments)."""
    phi = np.asarray(phi, dtype=float)
    return (c2 * phi + c1) * phi + c0


# --------------------------------------------------------------------------------------------
# crossover functions F(x), in the x_c = 1 gauge
# --------------------------------------------------------------------------------------------
def log_cardy_H(xi, F0: float, A: float, delta: float, w: float) -> np.ndarray:
    """ln H(xi) of the crossover form, xi = 1/x - 1 > 0 (x_c = 1 gauge).

    H(xi) = sqrt(A F0) xi^(-(delta+2)/2) [(xi/xi0)^w + (xi/xi0)^(-w)]^((delta-2)/(2w)),
    xi0 = (A/F0)^(1/(delta-2)); H -> F0 xi^-2 for xi >> xi0 and H -> A xi^-delta for xi << xi0.
    Computed in logs (logaddexp), so it neither overflows nor loses the limits. ``delta = 2``
    (both branches with the same exponent) is nudged by 1e-9 to stay on the smooth branch.
    """
    xi = np.asarray(xi, dtype=float)
    d2 = delta - 2.0
    if abs(d2) < 1e-9:
        d2 = 1e-9
    with np.errstate(divide="ignore", invalid="ignore"):
        log_xi = np.log(xi)
        u = log_xi - (np.log(A) - np.log(F0)) / d2
        bracket = np.logaddexp(w * u, -w * u)
        out = 0.5 * (np.log(A) + np.log(F0)) - 0.5 * (d2 + 4.0) * log_xi + d2 / (2.0 * w) * bracket
    return out


def crossover_F(x, F0: float, A: float, delta: float, w: float) -> np.ndarray:
    """Ramaswamy/Barth crossover F(x) = H(1/x - 1)/x^2 with x_c = 1.

    F(0) = F0; F -> A (1 - x)^(-delta) as x -> 1; F = inf for x >= 1.
    """
    x = np.asarray(x, dtype=float)
    out = np.full(x.shape, np.inf)
    inside = (x > 0) & (x < 1)
    xi = 1.0 / x[inside] - 1.0
    out[inside] = np.exp(log_cardy_H(xi, F0, A, delta, w) - 2.0 * np.log(x[inside]))
    out[x <= 0] = F0
    out[np.isnan(x)] = np.nan
    return out


def asymptote_F(x, A: float, delta: float) -> np.ndarray:
    """The pure near-x_c asymptote F(x) = A (1 - x)^(-delta); inf for x >= 1."""
    x = np.asarray(x, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(x >= 1, np.inf, A * np.power(1.0 - x, -delta))


def wyart_cates_F(x, F0: float) -> np.ndarray:
    """Wyart-Cates as a crossover function: F(x) = F0 (1 - x)^(-2); inf for x >= 1."""
    return asymptote_F(x, F0, 2.0)


# --------------------------------------------------------------------------------------------
# the assembled model
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ScalingModel:
    """Which form each piece of the scaling collapse takes, and the parameter names it needs.

    Parameters
    ----------
    crossover : {"ramaswamy", "asymptote", "wyart_cates"}
        F(x): the full crossover form (F0, A, delta, w), the near-x_c power law (A, delta), or
        Wyart-Cates (F0, delta = 2).
    anisotropy : {"per_phi", "linear", "quadratic"}
        C(phi): one value per volume fraction (``C_0``, ``C_1``, ... in the order of ``phis``),
        ``c1 phi + c0``, or ``c2 phi^2 + c1 phi + c0``.
    perturbation : {None, "stretched_exp", "onset_shift"}
        None: no perturbation axis (g = 1, no parameters). "stretched_exp":
        g = exp[-(sigma_a/sigma_a0)^alpha]. "onset_shift": g = 1 and sigma0 -> sigma0 + k_onset sigma_a
        (the acoustic-perturbation picture).
    phis : tuple of float
        The distinct volume fractions, for ``per_phi``.

    Notes
    -----
    Parameters are plain mappings ``name -> float`` so that lmfit Parameters, a fit result and a
    user's dict all work. The gauge is x_c = 1.
    """

    crossover: str = "ramaswamy"
    anisotropy: str = "per_phi"
    perturbation: str | None = "stretched_exp"
    phis: tuple[float, ...] = field(default_factory=tuple)

    def __post_init__(self):
        if self.crossover not in CROSSOVERS:
            raise ValueError(f"crossover must be one of {CROSSOVERS}, got {self.crossover!r}")
        if self.anisotropy not in ANISOTROPIES:
            raise ValueError(f"anisotropy must be one of {ANISOTROPIES}, got {self.anisotropy!r}")
        if self.perturbation not in PERTURBATIONS:
            raise ValueError(f"perturbation must be one of {PERTURBATIONS}, got {self.perturbation!r}")
        if self.anisotropy == "per_phi" and not self.phis:
            raise ValueError("anisotropy='per_phi' needs the volume fractions: pass phis=(...)")
        object.__setattr__(self, "phis", tuple(float(p) for p in self.phis))

    # -- parameters ---------------------------------------------------------------------------
    @property
    def anisotropy_names(self) -> list[str]:
        if self.anisotropy == "per_phi":
            return [f"C_{i}" for i in range(len(self.phis))]
        return ["c1", "c0"] if self.anisotropy == "linear" else ["c2", "c1", "c0"]

    @property
    def parameter_names(self) -> list[str]:
        names = ["sigma0", "beta"]
        if self.perturbation == "stretched_exp":
            names += ["sigma_a0", "alpha"]
        elif self.perturbation == "onset_shift":
            names += ["k_onset"]
        names += ["phi0"] + self.anisotropy_names
        names += {"ramaswamy": ["F0", "A", "delta", "w"], "asymptote": ["A", "delta"], "wyart_cates": ["F0"]}[self.crossover]
        return names

    # -- pieces -------------------------------------------------------------------------------
    def log_f(self, p: Mapping[str, float], sigma, sigma_a=None) -> np.ndarray:
        sigma0 = p["sigma0"]
        if self.perturbation == "onset_shift" and sigma_a is not None:
            sigma0 = sigma0 + p["k_onset"] * np.asarray(sigma_a, dtype=float)
        return log_onset_f(sigma, sigma0, p["beta"])

    def log_g(self, p: Mapping[str, float], sigma_a) -> np.ndarray | float:
        if self.perturbation != "stretched_exp" or sigma_a is None:
            return 0.0
        return log_perturbation_g(sigma_a, p["sigma_a0"], p["alpha"])

    def C(self, p: Mapping[str, float], phi) -> np.ndarray:
        phi = np.asarray(phi, dtype=float)
        if self.anisotropy == "linear":
            return anisotropy_linear(phi, p["c1"], p["c0"])
        if self.anisotropy == "quadratic":
            return anisotropy_quadratic(phi, p["c2"], p["c1"], p["c0"])
        table = np.array([p[n] for n in self.anisotropy_names])
        index = self.phi_index(phi)
        return table[index]

    def phi_index(self, phi) -> np.ndarray:
        """Index of each phi in ``phis`` (matching to 1e-9); ValueError names the unknown ones."""
        phi = np.asarray(phi, dtype=float)
        known = np.asarray(self.phis)
        diff = np.abs(phi[..., None] - known)
        index = np.argmin(diff, axis=-1)
        missing = np.min(diff, axis=-1) > 1e-9
        if np.any(missing):
            raise ValueError(f"phi {np.unique(phi[missing])} not among the model's volume fractions {self.phis}")
        return index

    def x(self, p: Mapping[str, float], phi, sigma, sigma_a=None) -> np.ndarray:
        """Scaling variable x = f C g/(phi0 - phi); inf at or above phi0 (isotropically jammed)."""
        phi = np.asarray(phi, dtype=float)
        gap = p["phi0"] - phi
        with np.errstate(divide="ignore", invalid="ignore"):
            out = np.exp(self.log_f(p, sigma, sigma_a) + self.log_g(p, sigma_a)) * self.C(p, phi) / gap
        return np.where(gap > 0, out, np.inf)

    def F(self, p: Mapping[str, float], x) -> np.ndarray:
        """The crossover function F(x) in the x_c = 1 gauge."""
        if self.crossover == "ramaswamy":
            return crossover_F(x, p["F0"], p["A"], p["delta"], p["w"])
        if self.crossover == "asymptote":
            return asymptote_F(x, p["A"], p["delta"])
        return wyart_cates_F(x, p["F0"])

    def eta_r(self, p: Mapping[str, float], phi, sigma, sigma_a=None) -> np.ndarray:
        """Predicted relative viscosity F(x)/(phi0 - phi)^2; inf where jammed."""
        phi = np.asarray(phi, dtype=float)
        gap = p["phi0"] - phi
        with np.errstate(divide="ignore", invalid="ignore"):
            out = self.F(p, self.x(p, phi, sigma, sigma_a)) / gap**2
        return np.where(gap > 0, out, np.inf)

    # -- serialization ------------------------------------------------------------------------
    def to_json(self) -> str:
        return json.dumps({"crossover": self.crossover, "anisotropy": self.anisotropy,
                           "perturbation": self.perturbation, "phis": list(self.phis), "x_c_gauge": 1.0})

    @classmethod
    def from_json(cls, text: str) -> "ScalingModel":
        d = json.loads(text)
        return cls(crossover=d["crossover"], anisotropy=d["anisotropy"], perturbation=d["perturbation"], phis=tuple(d.get("phis", ())))


def to_gauge(p: Mapping[str, float], model: ScalingModel, x_c: float) -> dict[str, float]:
    """Parameters in the gauge where the critical scaling variable is ``x_c`` instead of 1.

    x -> x_c x leaves the collapse unchanged if C -> x_c C and F(x) -> F(x/x_c); F0, A (with
    A -> A x_c^delta for the asymptote amplitude in (x_c - x)^-delta) and delta keep their meaning.
    """
    out = dict(p)
    for name in model.anisotropy_names:
        out[name] = p[name] * x_c
    if "A" in p and "delta" in p:
        out["A"] = p["A"] * x_c ** p["delta"]
    out["x_c"] = x_c
    return out


def paper_parameters() -> dict[str, float]:
    """The functions fitted by Bhowmik & Ness (sigma0 = 0.25, beta = 1, sigma_a0 = 125, alpha = 3.2,
    C = 7.51 phi - 2.85), to be combined with a phi0 and x_c that the paper does not print."""
    return {"sigma0": 0.25, "beta": 1.0, "sigma_a0": 125.0, "alpha": 3.2, "c1": 7.51, "c0": -2.85}


def model_from_result(result) -> tuple[ScalingModel, dict[str, float]]:
    """The model and best-fit parameters stored in a collapse-result dataset.

    Parameters
    ----------
    result : xarray.Dataset
        A ``collapse_result`` dataset (its ``model`` attribute is :meth:`ScalingModel.to_json`).

    Returns
    -------
    (ScalingModel, dict)
        The model and ``{parameter: value}`` in the x_c = 1 gauge.
    """
    model = ScalingModel.from_json(result.attrs["model"])
    names = [str(n) for n in result["parameter"].values]
    values = {n: float(v) for n, v in zip(names, result["value"].values)}
    return model, values
