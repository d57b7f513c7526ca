"""The pieces of the universal scaling form and the model that assembles them.

The scaling form (docs/model.md; Ramaswamy et al. 2023/2025, Barth et al. 2025):

    x = f(sigma) C(phi) g(sigma_a) / (phi0 - phi),     eta_r (phi0 - phi)^2 = F(x),

with F -> F0 as x -> 0 and F ~ A (x_c - x)^(-delta) as x -> x_c. Internally the gauge is fixed at
``x_c = 1`` (C absorbs the scale); :func:`to_gauge` converts to any other x_c, for instance the
normalization of a paper.

All functions are vectorized over NumPy arrays, accept ``sigma = inf`` (f = 1) and ``sigma -> 0``
(f underflows to 0 without warnings), and return ``inf`` where the model is jammed (x >= x_c or
phi >= phi0) rather than NaN.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from scalingrheo import model_pieces as pieces

#: The registered forms of each piece (see :mod:`scalingrheo.model_pieces`).
CROSSOVERS = pieces.forms("crossover")
ANISOTROPIES = pieces.forms("anisotropy")
PERTURBATIONS = pieces.forms("perturbation")


# --------------------------------------------------------------------------------------------
# f, g, C and F as plain functions of their parameters (each is the registered piece's value)
# --------------------------------------------------------------------------------------------
_ONSET = pieces.StretchedOnset()
_G = pieces.StretchedExpPerturbation()
_LINEAR = pieces.LinearAnisotropy()
_QUADRATIC = pieces.QuadraticAnisotropy()
_RAMASWAMY = pieces.RamaswamyCrossover()
_ASYMPTOTE = pieces.AsymptoteCrossover()


def _log(a) -> np.ndarray:
    with np.errstate(divide="ignore"):
        return np.log(np.asarray(a, dtype=float))


def log_onset_f(sigma, sigma0: float, beta: float) -> np.ndarray:
    """ln f(sigma) = -(sigma0/sigma)^beta. ``sigma = inf`` gives 0; ``sigma = 0`` gives -inf."""
    return _ONSET.log_f({"beta": beta}, _log(sigma), sigma0)


def onset_f(sigma, sigma0: float, beta: float) -> np.ndarray:
    """Fraction of frictional contacts f(sigma) = exp[-(sigma0/sigma)^beta] (paper: sigma0 = 0.25, beta = 1)."""
    return np.exp(log_onset_f(sigma, sigma0, beta))


def log_perturbation_g(sigma_a, sigma_a0: float, alpha: float) -> np.ndarray:
    """ln g(sigma_a) = -(sigma_a/sigma_a0)^alpha; 0 at sigma_a = 0."""
    return _G.log_g({"sigma_a0": sigma_a0, "alpha": alpha}, np.maximum(np.asarray(sigma_a, dtype=float), 0.0))


def perturbation_g(sigma_a, sigma_a0: float, alpha: float) -> np.ndarray:
    """Suppression of frictional contacts by a perturbation, g = exp[-(sigma_a/sigma_a0)^alpha] (paper: 125, 3.2)."""
    return np.exp(log_perturbation_g(sigma_a, sigma_a0, alpha))


def anisotropy_linear(phi, c1: float, c0: float) -> np.ndarray:
    """C(phi) = c1 phi + c0 (paper: c1 = 7.51, c0 = -2.85, in its own x_c normalization)."""
    return _LINEAR.C({"c1": c1, "c0": c0}, phi)


def anisotropy_quadratic(phi, c2: float, c1: float, c0: float) -> np.ndarray:
    """C(phi) = c2 phi^2 + c1 phi + c0: the smallest smooth form with an interior maximum (experiments)."""
    return _QUADRATIC.C({"c2": c2, "c1": c1, "c0": c0}, phi)


def log_cardy_H(xi, F0: float, A: float, delta: float, w: float) -> np.ndarray:
    """ln H(xi) of the crossover form, xi = 1/x - 1 > 0 (x_c = 1 gauge).

    H(xi) = sqrt(A F0) xi^(-(delta+2)/2) [(xi/xi0)^w + (xi/xi0)^(-w)]^((delta-2)/(2w)),
    xi0 = (A/F0)^(1/(delta-2)); H -> F0 xi^-2 for xi >> xi0 and H -> A xi^-delta for xi << xi0.
    Computed in logs (logaddexp), so it neither overflows nor loses the limits. ``delta = 2``
    (both branches with the same exponent) is nudged by 1e-9 to stay on the smooth branch.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        return pieces.RamaswamyCrossover.log_H(_log(xi), F0, A, delta, w)


def crossover_F(x, F0: float, A: float, delta: float, w: float) -> np.ndarray:
    """Ramaswamy/Barth crossover F(x) = H(1/x - 1)/x^2 with x_c = 1.

    F(0) = F0; F -> A (1 - x)^(-delta) as x -> 1; F = inf for x >= 1.
    """
    return _RAMASWAMY.F({"F0": F0, "A": A, "delta": delta, "w": w}, x)


def asymptote_F(x, A: float, delta: float) -> np.ndarray:
    """The pure near-x_c asymptote F(x) = A (1 - x)^(-delta); inf for x >= 1."""
    return _ASYMPTOTE.F({"A": A, "delta": delta}, x)


def wyart_cates_F(x, F0: float) -> np.ndarray:
    """Wyart-Cates as a crossover function: F(x) = F0 (1 - x)^(-2); inf for x >= 1."""
    return asymptote_F(x, F0, 2.0)


# --------------------------------------------------------------------------------------------
# the assembled model
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ScalingModel:
    """Which form each piece of the scaling collapse takes, and the parameter names it needs.

    Every form is a class of :mod:`scalingrheo.model_pieces`, found by name in its registry; this
    class only assembles them.

    Parameters
    ----------
    crossover : {"ramaswamy", "asymptote", "wyart_cates"}
        F(x): the full crossover form (F0, A, delta, w), the near-x_c power law (A, delta), or
        Wyart-Cates (F0, delta = 2).
    anisotropy : {"per_phi", "linear", "quadratic", "logistic"}
        C(phi): one value per volume fraction (``C_0``, ``C_1``, ... in the order of ``phis``),
        ``c1 phi + c0``, ``c2 phi^2 + c1 phi + c0``, or ``c_max/(1 + exp(-(phi - phi_c)/w_c))``.
    perturbation : {None, "stretched_exp", "onset_shift", "additive_power", "additive_voltage", "additive_user", "onset_per_level"}
        None: no perturbation axis (g = 1, no parameters). "stretched_exp": multiplicative
        g = exp[-(P/sigma_a0)^alpha]. The others shift the onset stress, sigma*_total =
        sigma0 + sigma_a(P), with g = 1: "onset_shift" k_onset P; "additive_power" s_a P^p_a;
        "additive_voltage" s_a V^2 (the stored P is a drive voltage, the shift is the energy
        density); "additive_user" a user function (``transform``); "onset_per_level" one free
        sigma_a_i per non-zero level of ``levels``.
    phis : tuple of float
        The distinct volume fractions, for ``per_phi``.
    levels : tuple of float
        The distinct non-zero perturbation levels, for ``onset_per_level`` (filled from the data
        by the fit).
    smoothness : float
        lambda of the smoothness penalty of ``per_phi`` (extra residual rows lambda h^2 times the
        second divided difference of ln C_i; 0: none).
    transform : model_pieces.PerturbationTransform, optional
        The user function of ``additive_user``. Such a model is written to JSON by the label of the
        function only; :meth:`from_json` then needs ``transform=`` again.

    Notes
    -----
    Parameters are plain mappings ``name -> float`` so that lmfit Parameters, a fit result and a
    user's dict all work. The gauge is x_c = 1.
    """

    crossover: str = "ramaswamy"
    anisotropy: str = "per_phi"
    perturbation: str | None = "stretched_exp"
    phis: tuple[float, ...] = field(default_factory=tuple)
    levels: tuple[float, ...] = field(default_factory=tuple)
    smoothness: float = 0.0
    transform: pieces.PerturbationTransform | None = field(default=None, compare=False)

    def __post_init__(self):
        object.__setattr__(self, "phis", tuple(float(p) for p in self.phis))
        object.__setattr__(self, "levels", tuple(sorted(float(v) for v in self.levels if v != 0)))
        object.__setattr__(self, "smoothness", float(self.smoothness))
        # builds and checks every piece: ValueError names an unknown form or a missing option
        object.__setattr__(self, "pieces", pieces.pieces_for(
            self.crossover, self.anisotropy, self.perturbation,
            pieces.PieceOptions(self.phis, self.levels, self.smoothness, self.transform)))
        pieces.parameter_names(self.pieces)

    # -- parameters ---------------------------------------------------------------------------
    @property
    def anisotropy_names(self) -> list[str]:
        return self.pieces["anisotropy"].parameter_names

    @property
    def parameter_names(self) -> list[str]:
        return pieces.parameter_names(self.pieces)

    def default_bounds(self) -> dict[str, tuple[float, float]]:
        """Bounds of every parameter but phi0 (which depends on the data), from the pieces."""
        out = {}
        for piece in self.pieces.values():
            out.update(piece.default_bounds())
        return out

    # -- pieces -------------------------------------------------------------------------------
    def _sigma0_total(self, p: Mapping[str, float], sigma_a):
        if sigma_a is None:
            return p["sigma0"]
        return p["sigma0"] + self.pieces["perturbation"].shift(p, np.asarray(sigma_a, dtype=float))

    def log_f(self, p: Mapping[str, float], sigma, sigma_a=None) -> np.ndarray:
        """ln f at stress ``sigma``; an additive perturbation moves the onset to sigma0 + sigma_a(P)."""
        return self.pieces["onset"].log_f(p, _log(sigma), self._sigma0_total(p, sigma_a))

    def log_g(self, p: Mapping[str, float], sigma_a) -> np.ndarray | float:
        """ln g of a multiplicative perturbation (0 for the others and for ``sigma_a=None``)."""
        if sigma_a is None:
            return 0.0
        return self.pieces["perturbation"].log_g(p, np.maximum(np.asarray(sigma_a, dtype=float), 0.0))

    def C(self, p: Mapping[str, float], phi) -> np.ndarray:
        return self.pieces["anisotropy"].C(p, np.asarray(phi, dtype=float))

    def phi_index(self, phi) -> np.ndarray:
        """Index of each phi in ``phis`` (matching to 1e-9); ValueError names the unknown ones."""
        return pieces.PerPhiAnisotropy(pieces.PieceOptions(phis=self.phis)).phi_index(phi)

    def x(self, p: Mapping[str, float], phi, sigma, sigma_a=None) -> np.ndarray:
        """Scaling variable x = f C g/(phi0 - phi); inf at or above phi0 (isotropically jammed)."""
        phi = np.asarray(phi, dtype=float)
        gap = p["phi0"] - phi
        with np.errstate(divide="ignore", invalid="ignore"):
            out = np.exp(self.log_f(p, sigma, sigma_a) + self.log_g(p, sigma_a)) * self.C(p, phi) / gap
        return np.where(gap > 0, out, np.inf)

    def F(self, p: Mapping[str, float], x) -> np.ndarray:
        """The crossover function F(x) in the x_c = 1 gauge."""
        return self.pieces["crossover"].F(p, x)

    def eta_r(self, p: Mapping[str, float], phi, sigma, sigma_a=None) -> np.ndarray:
        """Predicted relative viscosity F(x)/(phi0 - phi)^2; inf where jammed."""
        phi = np.asarray(phi, dtype=float)
        gap = p["phi0"] - phi
        with np.errstate(divide="ignore", invalid="ignore"):
            out = self.F(p, self.x(p, phi, sigma, sigma_a)) / gap**2
        return np.where(gap > 0, out, np.inf)

    def covers(self, phi, sigma_a=None) -> np.ndarray:
        """True where the model can be evaluated: phi among ``phis`` (per_phi) and the level among
        ``levels`` (onset_per_level); elsewhere it has no parameter for the point."""
        phi = np.asarray(phi, dtype=float)
        ok = np.ones(phi.shape, dtype=bool)
        if self.pieces["anisotropy"].tabulated:
            ok &= np.min(np.abs(phi[..., None] - np.asarray(self.phis)), axis=-1) <= 1e-9
        if isinstance(self.pieces["perturbation"], pieces.PerLevelOnset) and sigma_a is not None:
            sa = np.asarray(sigma_a, dtype=float)
            grid = np.concatenate([[0.0], self.levels])
            ok &= np.min(np.abs(sa[..., None] - grid), axis=-1) <= 1e-9 * np.maximum(1.0, np.abs(sa))
        return ok

    def for_data(self, phis, sigma_a=None) -> "ScalingModel":
        """This model with its data-dependent options (``phis``, ``levels``) taken from the fitted points."""
        changes = {}
        if self.pieces["anisotropy"].tabulated:
            changes["phis"] = tuple(phis)
        if isinstance(self.pieces["perturbation"], pieces.PerLevelOnset) and sigma_a is not None:
            sa = np.asarray(sigma_a, dtype=float)
            changes["levels"] = tuple(np.unique(sa[np.isfinite(sa) & (sa != 0)]))
        return dataclasses.replace(self, **changes) if changes else self

    # -- serialization ------------------------------------------------------------------------
    def to_json(self) -> str:
        d = {"crossover": self.crossover, "anisotropy": self.anisotropy, "perturbation": self.perturbation,
             "phis": list(self.phis), "x_c_gauge": 1.0}
        if self.levels:
            d["levels"] = list(self.levels)
        if self.smoothness:
            d["smoothness"] = self.smoothness
        if self.transform is not None:
            d["transform"] = {"label": self.transform.label, "parameters": list(self.transform.parameters),
                              "note": "a Python function: not stored; pass transform= to from_json"}
        return json.dumps(d)

    @classmethod
    def from_json(cls, text: str, transform: pieces.PerturbationTransform | None = None) -> "ScalingModel":
        """The model of :meth:`to_json` (also of files written before ``levels`` and ``smoothness`` existed)."""
        d = json.loads(text)
        if d.get("perturbation") == "additive_user" and transform is None:
            label = d.get("transform", {}).get("label", "user")
            raise ValueError(f"this model's onset shift is a user function ({label!r}) that JSON cannot store; "
                             "read it with ScalingModel.from_json(text, transform=PerturbationTransform(...))")
        return cls(crossover=d["crossover"], anisotropy=d["anisotropy"], perturbation=d["perturbation"],
                   phis=tuple(d.get("phis", ())), levels=tuple(d.get("levels", ())),
                   smoothness=float(d.get("smoothness", 0.0)), transform=transform)


def to_gauge(p: Mapping[str, float], model: ScalingModel, x_c: float) -> dict[str, float]:
    """Parameters in the gauge where the critical scaling variable is ``x_c`` instead of 1.

    x -> x_c x leaves the collapse unchanged if C -> x_c C and F(x) -> F(x/x_c); F0, A (with
    A -> A x_c^delta for the asymptote amplitude in (x_c - x)^-delta) and delta keep their meaning.
    """
    out = dict(p)
    for name in model.pieces["anisotropy"].scale_names:
        out[name] = p[name] * x_c
    if "A" in p and "delta" in p:
        out["A"] = p["A"] * x_c ** p["delta"]
    out["x_c"] = x_c
    return out


def paper_parameters() -> dict[str, float]:
    """The functions fitted by Bhowmik & Ness (sigma0 = 0.25, beta = 1, sigma_a0 = 125, alpha = 3.2,
    C = 7.51 phi - 2.85), to be combined with a phi0 and x_c that the paper does not print."""
    return {"sigma0": 0.25, "beta": 1.0, "sigma_a0": 125.0, "alpha": 3.2, "c1": 7.51, "c0": -2.85}


def model_from_result(result, transform: pieces.PerturbationTransform | None = None) -> tuple[ScalingModel, dict[str, float]]:
    """The model and best-fit parameters stored in a collapse-result dataset.

    Parameters
    ----------
    result : xarray.Dataset
        A ``collapse_result`` dataset (its ``model`` attribute is :meth:`ScalingModel.to_json`).
    transform : model_pieces.PerturbationTransform, optional
        The user function, for a model fitted with ``perturbation="additive_user"``.

    Returns
    -------
    (ScalingModel, dict)
        The model and ``{parameter: value}`` in the x_c = 1 gauge.
    """
    model = ScalingModel.from_json(result.attrs["model"], transform=transform)
    names = [str(n) for n in result["parameter"].values]
    values = {n: float(v) for n, v in zip(names, result["value"].values)}
    return model, values
