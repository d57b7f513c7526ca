"""The pieces of the scaling form, one class per form, found by name in :data:`REGISTRY`.

The scaling form (docs/model.md, gauge x_c = 1)

    ln x = ln f(sigma; sigma0 + sigma_a(P), beta) + ln g(P) + ln C(phi) - ln(phi0 - phi),
    ln eta_r = ln F(x) - 2 ln(phi0 - phi),

is assembled from four kinds of piece:

* ``onset``: the fraction of frictional contacts f (``stretched``: ln f = -(sigma0/sigma)^beta);
* ``perturbation``: either a multiplicative factor g of x (``stretched_exp``) or an additive shift
  sigma_a(P) of the onset stress (``onset_shift``, ``additive_power``, ``additive_voltage``,
  ``additive_user``, ``onset_per_level``), or nothing (``None``);
* ``anisotropy``: C(phi) (``per_phi`` with an optional smoothness penalty, ``linear``,
  ``quadratic``, ``logistic``);
* ``crossover``: F(x) (``ramaswamy``, ``asymptote``, ``wyart_cates``).

Each class owns its parameter names, default bounds, value, analytic gradient with respect to its
parameters and starting guess. A new form is one class decorated with :func:`register`; the
model (:class:`scalingrheo.models.ScalingModel`) and the fit's evaluator
(:class:`scalingrheo.collapse._Evaluator`) loop over the pieces and know no form by name.

Conventions
-----------
Parameter values are passed as a mapping ``name -> value``; a value may be a float or an array of
shape (k, 1) (k parameter sets at once, for MCMC); values broadcast against the per-point arrays.
Gradients are for one parameter set (floats) and are returned as ``{name: array over points}``.
"""

from __future__ import annotations

import functools
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

#: The kinds of piece, in the order their parameters appear in a model.
KINDS = ("onset", "perturbation", "anisotropy", "crossover")
#: x_max = 1 - X_JAM_EPS: beyond it ln F is continued linearly in ln x (see :class:`Crossover`).
X_JAM_EPS = 1e-7

#: (kind, name) -> class. Filled by :func:`register`.
REGISTRY: dict[tuple[str, str | None], type] = {}


def register(cls):
    """Class decorator: make a piece findable by ``(cls.kind, cls.name)``."""
    if cls.kind not in KINDS:
        raise ValueError(f"a piece's kind must be one of {KINDS}, got {cls.kind!r}")
    REGISTRY[(cls.kind, cls.name)] = cls
    return cls


def forms(kind: str) -> tuple:
    """The registered form names of one kind, in registration order."""
    return tuple(name for k, name in REGISTRY if k == kind)


def piece_class(kind: str, name: str | None) -> type:
    """The class registered as ``name`` of ``kind``; ValueError lists the known names."""
    try:
        return REGISTRY[(kind, name)]
    except KeyError:
        raise ValueError(f"{kind} must be one of {forms(kind)}, got {name!r}") from None


@dataclass(frozen=True)
class PieceOptions:
    """What a piece may need besides its parameters (taken from the model).

    Attributes
    ----------
    phis : tuple of float
        The distinct volume fractions (``per_phi``).
    levels : tuple of float
        The distinct non-zero perturbation levels (``onset_per_level``).
    smoothness : float
        lambda of the per-phi smoothness penalty (0: none).
    transform : PerturbationTransform or None
        The user's sigma_a(P) (``additive_user``).
    """

    phis: tuple = ()
    levels: tuple = ()
    smoothness: float = 0.0
    transform: object = None


@dataclass
class GuessContext:
    """What the data-derived starting values of the pieces are built from.

    Attributes
    ----------
    phis : numpy.ndarray
        Distinct fitted volume fractions (sorted).
    sigma_a : numpy.ndarray or None
        Perturbation level of each point.
    sigma_a_half : float
        Level at which the perturbation scans have lost half of their thickening (1 if none).
    known : dict
        User initial and fixed values (they win over guesses).
    values : dict
        Guesses made so far (phi0, F0, sigma0, ...); pieces read and add to it.
    C : numpy.ndarray or None
        C of each fitted phi from the grid search, once known.
    """

    phis: np.ndarray
    sigma_a: np.ndarray | None
    sigma_a_half: float
    known: dict
    values: dict = field(default_factory=dict)
    C: np.ndarray | None = None


class OneHot(Mapping):
    """A gradient that is 1 for one parameter of a table at each point and 0 for the others.

    Reads as ``{name: array over points}`` like any gradient, and lets the evaluator fill the
    Jacobian with one indexed assignment instead of one dense column per parameter.

    Parameters
    ----------
    names : list of str
        The parameters of the table.
    index : numpy.ndarray
        Per point, the position in ``names`` of the parameter it depends on (-1: none).
    """

    def __init__(self, names: Sequence[str], index: np.ndarray):
        self.names, self.index = list(names), np.asarray(index)

    def __getitem__(self, name):
        return (self.index == self.names.index(name)).astype(float)

    def __iter__(self):
        return iter(self.names)

    def __len__(self):
        return len(self.names)


def _table(p: Mapping, names: Sequence[str], lead: tuple = ()):
    """The values of ``names`` side by side on the last axis (after ``lead`` leading zeros)."""
    values = [p[n] for n in names]
    if not isinstance(values[0], np.ndarray) or values[0].ndim == 0:
        # one parameter set (all values of a set come from one vector, so they share a shape)
        return np.array([*lead, *values], dtype=float)
    columns = [np.asarray(v, dtype=float) for v in values]
    shape = np.broadcast_shapes(*(c.shape for c in columns))
    columns = [np.full(shape, z) for z in lead] + [np.broadcast_to(c, shape) for c in columns]
    return np.concatenate(columns, axis=-1)


def _safe_log(a):
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.log(np.where(a > 0, a, 1.0))


class Piece:
    """Base of all pieces: names, bounds and guesses; see the subclasses for values."""

    kind: ClassVar[str]
    name: ClassVar[str | None]
    #: The formula in words (for tables, notes and figure labels).
    formula: ClassVar[str] = ""
    #: True when the form cannot be written to JSON (it holds a Python callable).
    serialisable: ClassVar[bool] = True

    def __init__(self, options: PieceOptions | None = None):
        self.options = options or PieceOptions()

    @functools.cached_property
    def _names(self) -> tuple:
        return tuple(self.default_bounds())      # fixed by the options: computed once

    @property
    def parameter_names(self) -> list[str]:
        """The piece's parameters, in order."""
        return list(self._names)

    def default_bounds(self) -> dict[str, tuple[float, float]]:
        """``{name: (lower, upper)}`` in the order of the parameters."""
        return {}

    def guess(self, ctx: GuessContext) -> dict[str, float]:
        """Starting values from the data (``ctx``); the caller lets ``ctx.known`` override them."""
        return {}

    def check(self) -> None:
        """Raise ValueError if the options cannot make this form (called by the model)."""


# --------------------------------------------------------------------------------------------
# onset f
# --------------------------------------------------------------------------------------------
@register
class StretchedOnset(Piece):
    """f(sigma) = exp[-(sigma0_total/sigma)^beta]; sigma0_total = sigma0 + sigma_a(P)."""

    kind, name = "onset", "stretched"
    formula = "f = exp[-(sigma0/sigma)^beta]"

    def default_bounds(self):
        return {"sigma0": (0.0, np.inf), "beta": (0.05, 10.0)}

    def guess(self, ctx):
        return {"beta": 1.0}

    @staticmethod
    def log_f(p: Mapping, log_sigma, sigma0_total):
        """ln f from ln sigma (inf allowed) and the total onset stress."""
        with np.errstate(over="ignore", divide="ignore", invalid="ignore", under="ignore"):
            return -np.exp(p["beta"] * (np.log(sigma0_total) - log_sigma))

    @staticmethod
    def log_f_grad(p: Mapping, log_sigma, sigma0_total):
        """(d ln f/d sigma0_total, {"beta": d ln f/d beta}) for one parameter set."""
        with np.errstate(over="ignore", divide="ignore", invalid="ignore", under="ignore"):
            ls0 = np.log(sigma0_total)
            q = np.exp(p["beta"] * (ls0 - log_sigma))         # (sigma0/sigma)^beta; 0 at sigma = inf
            d_s0 = np.where(q > 0, -p["beta"] * q / sigma0_total, 0.0)
            d_beta = np.where(q > 0, -q * (ls0 - log_sigma), 0.0)
        return d_s0, {"beta": d_beta}


# --------------------------------------------------------------------------------------------
# perturbations
# --------------------------------------------------------------------------------------------
class Perturbation(Piece):
    """A perturbation enters as ln g (multiplying x) and/or as a shift of the onset stress.

    Subclasses override :meth:`log_g` / :meth:`log_g_grad` (multiplicative) or :meth:`shift` /
    :meth:`shift_grad` (additive onset sigma_a(P)); the defaults contribute nothing.
    """

    kind = "perturbation"
    #: True for the additive onset forms (sigma*_total = sigma0 + sigma_a(P)).
    additive: ClassVar[bool] = False

    def formula_for(self, level: str) -> str:
        """:attr:`formula` with the perturbation written as the data name it (``level``, e.g. ``osp_rate``)."""
        name = lambda _: level  # noqa: E731  (a function: the level may hold backslashes, e.g. mathtext)
        return re.sub(r"\bP\b", name, re.sub(r"\bsigma_a\b(?![_0-9])", name, self.formula))

    def log_g(self, p: Mapping, sigma_a):
        return 0.0

    def log_g_grad(self, p: Mapping, sigma_a) -> dict:
        return {}

    def shift(self, p: Mapping, sigma_a):
        return 0.0

    def shift_grad(self, p: Mapping, sigma_a) -> dict:
        return {}


@register
class NoPerturbation(Perturbation):
    """No perturbation axis: g = 1 and no parameters."""

    name = None
    formula = "g = 1"


@register
class StretchedExpPerturbation(Perturbation):
    """Multiplicative g = exp[-(P/sigma_a0)^alpha] (0 at P = 0)."""

    name = "stretched_exp"
    formula = "g = exp[-(sigma_a/sigma_a0)^alpha]"

    def default_bounds(self):
        return {"sigma_a0": (0.0, np.inf), "alpha": (0.05, 20.0)}

    def guess(self, ctx):
        return {"sigma_a0": ctx.sigma_a_half, "alpha": 2.0}

    def log_g(self, p, sigma_a):
        with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
            return -np.power(sigma_a / p["sigma_a0"], p["alpha"])

    def log_g_grad(self, p, sigma_a):
        with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
            ratio = sigma_a / p["sigma_a0"]
            rg = np.power(ratio, p["alpha"])
            return {"sigma_a0": p["alpha"] * rg / p["sigma_a0"],
                    "alpha": np.where(rg > 0, -rg * np.log(np.where(ratio > 0, ratio, 1.0)), 0.0)}


class AdditiveOnset(Perturbation):
    """Base of the additive forms: sigma*_total = sigma0 + sigma_a(P); g = 1."""

    additive = True


@register
class LinearOnsetShift(AdditiveOnset):
    """sigma_a(P) = k_onset P (the stored variable taken as linear in the onset)."""

    name = "onset_shift"
    formula = "sigma0 -> sigma0 + k_onset sigma_a"

    def default_bounds(self):
        return {"k_onset": (0.0, np.inf)}

    def guess(self, ctx):
        return {"k_onset": 0.0}

    def shift(self, p, sigma_a):
        return p["k_onset"] * sigma_a

    def shift_grad(self, p, sigma_a):
        return {"k_onset": np.asarray(sigma_a, dtype=float)}


@register
class PowerLawOnset(AdditiveOnset):
    """sigma_a(P) = s_a P^p_a (additive onset, free exponent)."""

    name = "additive_power"
    formula = "sigma0 -> sigma0 + s_a P^p_a"

    def default_bounds(self):
        return {"s_a": (0.0, np.inf), "p_a": (0.05, 10.0)}

    def guess(self, ctx):
        # the onset has moved by about sigma0 where the scans have lost half their thickening
        p_a = float(ctx.known.get("p_a", 1.0))
        return {"s_a": ctx.values.get("sigma0", 1.0) / ctx.sigma_a_half**p_a, "p_a": p_a}

    def shift(self, p, sigma_a):
        with np.errstate(divide="ignore", invalid="ignore"):
            return p["s_a"] * np.power(sigma_a, p["p_a"])

    def shift_grad(self, p, sigma_a):
        with np.errstate(divide="ignore", invalid="ignore"):
            power = np.power(sigma_a, p["p_a"])
            return {"s_a": power, "p_a": p["s_a"] * power * _safe_log(sigma_a)}


@register
class VoltageEnergyOnset(AdditiveOnset):
    """sigma_a(P) = s_a V^2: the acoustic energy density grows as the drive voltage squared."""

    name = "additive_voltage"
    formula = "sigma0 -> sigma0 + s_a V^2"

    def default_bounds(self):
        return {"s_a": (0.0, np.inf)}

    def guess(self, ctx):
        # the onset has moved by about sigma0 where the scans have lost half their thickening
        return {"s_a": ctx.values.get("sigma0", 1.0) / ctx.sigma_a_half**2}

    def shift(self, p, sigma_a):
        return p["s_a"] * np.square(sigma_a)

    def shift_grad(self, p, sigma_a):
        return {"s_a": np.square(np.asarray(sigma_a, dtype=float))}


@dataclass(frozen=True)
class PerturbationTransform:
    """A user's onset shift sigma_a(P; params), for ``perturbation="additive_user"``.

    Parameters
    ----------
    function : callable
        ``function(P, **params) -> sigma_a`` in the units of the stress; vectorized over P, and the
        parameters may be arrays of shape (k, 1) (MCMC evaluates k sets at once).
    parameters : dict
        ``{name: (start, lower, upper)}``; the names must not clash with the model's others.
    gradient : callable, optional
        ``gradient(P, **params) -> {name: d sigma_a/d name}``. Without it central finite
        differences (relative step 1e-6) are used.
    label : str
        A name for tables and JSON (the function itself is not serialisable).

    Notes
    -----
    A model with a user function is written to JSON with ``"perturbation": "additive_user"`` and
    the label only; reading it back needs the function again
    (``ScalingModel.from_json(text, transform=...)``).
    """

    function: Callable
    parameters: Mapping[str, tuple[float, float, float]]
    gradient: Callable | None = None
    label: str = "user"


@register
class UserOnset(AdditiveOnset):
    """sigma_a(P) from a user's function (:class:`PerturbationTransform`); not serialisable."""

    name = "additive_user"
    formula = "sigma0 -> sigma0 + sigma_a(P) (user function)"
    serialisable = False

    def check(self):
        if not isinstance(self.options.transform, PerturbationTransform):
            raise ValueError("perturbation='additive_user' needs transform=PerturbationTransform(function, parameters)")

    @property
    def transform(self) -> PerturbationTransform:
        self.check()
        return self.options.transform

    def default_bounds(self):
        return {n: (float(v[1]), float(v[2])) for n, v in self.transform.parameters.items()}

    def guess(self, ctx):
        return {n: float(v[0]) for n, v in self.transform.parameters.items()}

    def _kwargs(self, p):
        return {n: p[n] for n in self.transform.parameters}

    def shift(self, p, sigma_a):
        return self.transform.function(sigma_a, **self._kwargs(p))

    def shift_grad(self, p, sigma_a):
        kw = self._kwargs(p)
        if self.transform.gradient is not None:
            return {n: np.asarray(v, dtype=float) for n, v in self.transform.gradient(sigma_a, **kw).items()}
        out = {}
        for n, v in kw.items():
            h = 1e-6 * max(abs(float(v)), 1e-8)
            up = self.transform.function(sigma_a, **{**kw, n: v + h})
            down = self.transform.function(sigma_a, **{**kw, n: v - h})
            out[n] = (np.asarray(up, dtype=float) - down) / (2 * h)
        return out


@register
class PerLevelOnset(AdditiveOnset):
    """A free onset shift per distinct non-zero perturbation level: sigma_a_1 ... sigma_a_n.

    ``sigma_a_i`` belongs to ``levels[i - 1]`` (sorted); P = 0 has no shift. Reading the fitted
    values against the level gives sigma*_a(P) without assuming its form.
    """

    name = "onset_per_level"
    formula = "sigma0 -> sigma0 + sigma_a_i at level i"

    def default_bounds(self):
        return {f"sigma_a_{i + 1}": (0.0, np.inf) for i in range(len(self.options.levels))}

    def guess(self, ctx):
        s0 = ctx.values.get("sigma0", 1.0)
        return {f"sigma_a_{i + 1}": s0 * lv / ctx.sigma_a_half for i, lv in enumerate(self.options.levels)}

    def level_index(self, sigma_a) -> np.ndarray:
        """Position of each level in ``(0,) + levels``; ValueError names levels not fitted."""
        sa = np.asarray(sigma_a, dtype=float)
        known = np.concatenate([[0.0], self.options.levels])
        diff = np.abs(sa[..., None] - known)
        index = np.argmin(diff, axis=-1)
        missing = np.min(diff, axis=-1) > 1e-9 * np.maximum(1.0, np.abs(sa))
        if np.any(missing):
            raise ValueError(f"perturbation level(s) {np.unique(sa[missing]).tolist()} are not among the fitted levels "
                             f"{list(self.options.levels)} of onset_per_level (it has an onset only at those)")
        return index

    def shift(self, p, sigma_a):
        names = self.parameter_names
        if not names:
            return 0.0
        return _table(p, names, lead=(0.0,))[..., self.level_index(sigma_a)]

    def shift_grad(self, p, sigma_a):
        return OneHot(self.parameter_names, self.level_index(sigma_a) - 1)


# --------------------------------------------------------------------------------------------
# anisotropy C(phi)
# --------------------------------------------------------------------------------------------
class Anisotropy(Piece):
    """C(phi). Subclasses give :meth:`C` and :meth:`C_grad`; smooth forms fit C from ``ctx.C``."""

    kind = "anisotropy"
    #: True when C is a table over the fitted volume fractions.
    tabulated: ClassVar[bool] = False

    def C(self, p: Mapping, phi, index=None):
        raise NotImplementedError

    def C_grad(self, p: Mapping, phi, index=None) -> dict:
        raise NotImplementedError

    def penalty(self, p: Mapping) -> np.ndarray | None:
        """Extra residual rows (a smoothness prior); None when the form has none."""
        return None

    def penalty_grad(self, p: Mapping) -> dict:
        """``{name: d rows/d name}`` for :meth:`penalty`."""
        return {}

    def default_bounds(self):
        return {n: (-np.inf, np.inf) for n in self.coefficient_names}

    coefficient_names: ClassVar[tuple] = ()

    @property
    def scale_names(self) -> list[str]:
        """The parameters proportional to C (they change with the gauge x_c: C -> x_c C)."""
        return self.parameter_names


@register
class PerPhiAnisotropy(Anisotropy):
    """One C per fitted volume fraction (``C_0``, ``C_1``, ... in the order of ``phis``).

    With ``smoothness`` lambda > 0 the fit gets extra residual rows lambda h^2 D2 ln C_i, D2 the
    second divided difference over the sorted phis and h their mean spacing (for an even grid
    this is lambda times the plain second difference of ln C): a prior that C varies smoothly.
    """

    name = "per_phi"
    formula = "C_i per volume fraction"
    tabulated = True

    def check(self):
        if not self.options.phis:
            raise ValueError("anisotropy='per_phi' needs the volume fractions: pass phis=(...)")
        if not (np.isfinite(self.options.smoothness) and self.options.smoothness >= 0):
            raise ValueError(f"smoothness must be a finite number >= 0, got {self.options.smoothness!r}")

    def default_bounds(self):
        return {f"C_{i}": (0.0, np.inf) for i in range(len(self.options.phis))}

    def guess(self, ctx):
        return {f"C_{i}": float(c) for i, c in enumerate(ctx.C)}

    def phi_index(self, phi) -> np.ndarray:
        """Index of each phi in ``phis`` (matching to 1e-9); ValueError names the unknown ones."""
        phi = np.asarray(phi, dtype=float)
        known = np.asarray(self.options.phis)
        diff = np.abs(phi[..., None] - known)
        index = np.argmin(diff, axis=-1)
        missing = np.min(diff, axis=-1) > 1e-9
        if np.any(missing):
            raise ValueError(f"phi {np.unique(phi[missing])} not among the model's volume fractions {self.options.phis}")
        return index

    def _table(self, p):
        return _table(p, self.parameter_names)

    def C(self, p, phi, index=None):
        index = self.phi_index(phi) if index is None else index
        return self._table(p)[..., index]

    def C_grad(self, p, phi, index=None):
        return OneHot(self.parameter_names, self.phi_index(phi) if index is None else index)

    def _second_difference(self) -> np.ndarray:
        """(n - 2, n) matrix of lambda h^2 times the second divided difference over ``phis``."""
        phis = np.asarray(self.options.phis)
        n = phis.size
        M = np.zeros((max(n - 2, 0), n))
        if n < 3:
            return M
        h = np.diff(phis)
        mean_h = h.mean()
        for i in range(n - 2):
            h1, h2 = h[i], h[i + 1]
            scale = 2.0 * mean_h**2 / (h1 + h2)
            M[i, i], M[i, i + 1], M[i, i + 2] = scale / h1, -scale * (1 / h1 + 1 / h2), scale / h2
        return self.options.smoothness * M

    def penalty(self, p):
        if self.options.smoothness == 0 or len(self.options.phis) < 3:
            return None
        log_C = np.log(np.maximum(self._table(p), 1e-300))
        return log_C @ self._second_difference().T

    def penalty_grad(self, p):
        if self.options.smoothness == 0 or len(self.options.phis) < 3:
            return {}
        C = self._table(p)
        M = self._second_difference()
        inv = np.where(C > 1e-300, 1.0 / np.maximum(C, 1e-300), 0.0)
        return {n: M[:, i] * inv[i] for i, n in enumerate(self.parameter_names)}


class Polynomial(Anisotropy):
    """C = sum_k c_k phi^k; the coefficients from a least-squares fit to the grid-search C."""

    degree: ClassVar[int]

    @property
    def coefficient_names(self):
        return tuple(f"c{k}" for k in range(self.degree, -1, -1))

    def C(self, p, phi, index=None):
        phi = np.asarray(phi, dtype=float)
        out = p[self.coefficient_names[0]]
        for n in self.coefficient_names[1:]:
            out = out * phi + p[n]
        return out

    def C_grad(self, p, phi, index=None):
        phi = np.asarray(phi, dtype=float)
        return {f"c{k}": (phi**k if k > 1 else (phi if k == 1 else np.ones_like(phi))) for k in range(self.degree + 1)}


@register
class LinearAnisotropy(Polynomial):
    """C(phi) = c1 phi + c0 (paper: c1 = 7.51, c0 = -2.85, in its own x_c normalization)."""

    name, degree = "linear", 1
    formula = "C(phi) = c1 phi + c0"

    def guess(self, ctx):
        if ctx.phis.size >= 2:
            c1, c0 = np.polyfit(ctx.phis, ctx.C, 1)
        else:
            c1, c0 = 0.0, float(ctx.C[0])
        return {"c1": float(c1), "c0": float(c0)}


@register
class QuadraticAnisotropy(LinearAnisotropy):
    """C(phi) = c2 phi^2 + c1 phi + c0: the smallest smooth form with an interior maximum."""

    name, degree = "quadratic", 2
    formula = "C(phi) = c2 phi^2 + c1 phi + c0"

    def guess(self, ctx):
        return {"c2": 0.0, **super().guess(ctx)}


@register
class LogisticAnisotropy(Anisotropy):
    """C(phi) = c_max/(1 + exp(-(phi - phi_c)/w_c)): a smooth rise that saturates at c_max."""

    name = "logistic"
    formula = "C(phi) = c_max/(1 + exp(-(phi - phi_c)/w_c))"
    coefficient_names = ("c_max", "phi_c", "w_c")
    scale_names = ["c_max"]

    def default_bounds(self):
        return {"c_max": (0.0, np.inf), "phi_c": (0.0, 1.0), "w_c": (1e-4, 1.0)}

    def guess(self, ctx):
        phis, C = np.asarray(ctx.phis, dtype=float), np.asarray(ctx.C, dtype=float)
        c_max = 1.2 * float(np.max(C))
        span = float(np.ptp(phis)) if phis.size > 1 else 0.05
        # the phi where C crosses c_max/2 (or the middle of the range when it does not)
        order = np.argsort(C)
        phi_c = float(np.interp(0.5 * c_max, C[order], phis[order])) if phis.size > 1 else float(phis[0])
        return {"c_max": c_max, "phi_c": phi_c, "w_c": max(span / 4, 1e-3)}

    def C(self, p, phi, index=None):
        phi = np.asarray(phi, dtype=float)
        with np.errstate(over="ignore"):
            return p["c_max"] / (1.0 + np.exp(-(phi - p["phi_c"]) / p["w_c"]))

    def C_grad(self, p, phi, index=None):
        phi = np.asarray(phi, dtype=float)
        with np.errstate(over="ignore"):
            e = np.exp(-(phi - p["phi_c"]) / p["w_c"])
            s = 1.0 / (1.0 + e)                    # logistic sigmoid
            ds = s * (1.0 - s)                     # its derivative with respect to its argument
        return {"c_max": s, "phi_c": -p["c_max"] * ds / p["w_c"],
                "w_c": -p["c_max"] * ds * (phi - p["phi_c"]) / p["w_c"] ** 2}


# --------------------------------------------------------------------------------------------
# crossover F(x)
# --------------------------------------------------------------------------------------------
class Crossover(Piece):
    """F(x) in the x_c = 1 gauge, in logs from ln x.

    Subclasses give ln F and its gradient for x < x_max = 1 - :data:`X_JAM_EPS`
    (:meth:`log_F_inside`, :meth:`log_F_inside_grad`), the exponent delta of the divergence
    (:meth:`delta`, with :attr:`delta_name` the parameter it is, if any) and F(x) on any x
    (:meth:`F`). :meth:`log_F` continues ln F linearly in ln x beyond x_max with the slope it has
    there, delta x_max/(1 - x_max), so that a jammed point costs more the deeper it is jammed.
    """

    kind = "crossover"
    delta_name: ClassVar[str | None] = "delta"

    def delta(self, p):
        return p[self.delta_name]

    def log_F_inside(self, p, lx, x, l1mx):
        raise NotImplementedError

    def log_F_inside_grad(self, p, lx, x, l1mx):
        """(d ln F/d ln x, {name: d ln F/d name}) for x < x_max, one parameter set."""
        raise NotImplementedError

    def log_F(self, p: Mapping, lx):
        """ln F(x) from ln x, continued linearly in ln x beyond x_max."""
        lx_max = np.log1p(-X_JAM_EPS)
        lxc = np.minimum(lx, lx_max)
        x = np.exp(lxc)
        l1mx = np.log1p(-x)
        log_F = self.log_F_inside(p, lxc, x, l1mx)
        slope = self.delta(p) * (1.0 - X_JAM_EPS) / X_JAM_EPS
        return log_F + np.where(lx > lx_max, slope * (lx - lx_max), 0.0)

    def log_F_grad(self, p: Mapping, lx):
        """(d ln F/d ln x, {name: d ln F/d name}) of :meth:`log_F`, one parameter set."""
        lx_max = np.log1p(-X_JAM_EPS)
        beyond = lx > lx_max
        lxc = np.minimum(lx, lx_max)
        x = np.exp(lxc)
        l1mx = np.log1p(-x)
        D, dF = self.log_F_inside_grad(p, lxc, x, l1mx)
        x_max = 1.0 - X_JAM_EPS
        if self.delta_name is not None:
            dF[self.delta_name] = dF[self.delta_name] + np.where(beyond, x_max / X_JAM_EPS * (lx - lx_max), 0.0)
        D = np.where(beyond, self.delta(p) * x_max / X_JAM_EPS, D)
        return D, dF

    def F(self, p: Mapping, x):
        """F(x); F(0) = F0 and F = inf for x >= 1."""
        x = np.asarray(x, dtype=float)
        out = np.full(x.shape, np.inf)
        inside = (x > 0) & (x < 1)
        lx = np.log(x[inside])
        xi = np.exp(lx)
        out[inside] = np.exp(self.log_F_inside(p, lx, xi, np.log1p(-xi)))
        out[x <= 0] = p["F0"]
        out[np.isnan(x)] = np.nan
        return out


@register
class RamaswamyCrossover(Crossover):
    """H(xi) = sqrt(A F0) xi^(-(delta+2)/2) [(xi/xi0)^w + (xi/xi0)^(-w)]^((delta-2)/(2w)), F = H/x^2.

    xi = 1/x - 1, xi0 = (A/F0)^(1/(delta-2)); F -> F0 as x -> 0 and F ~ A (1 - x)^-delta as
    x -> 1. ``delta = 2`` is nudged by 1e-9 to stay on the smooth branch.
    """

    name = "ramaswamy"
    formula = "F = H(1/x - 1)/x^2 (F0, A, delta, w)"

    def default_bounds(self):
        return {"F0": (1e-300, np.inf), "A": (1e-300, np.inf), "delta": (0.05, 10.0), "w": (0.01, 50.0)}

    def guess(self, ctx):
        F0 = ctx.values["F0"]
        return {"F0": F0, "A": F0, "delta": 1.8, "w": 1.0}

    @staticmethod
    def log_H(log_xi, F0, A, delta, w):
        """ln H(xi) from ln xi (logaddexp: no overflow, both limits kept)."""
        lA, lF0 = np.log(A), np.log(F0)
        d2 = delta - 2.0
        d2 = np.where(np.abs(d2) < 1e-9, 1e-9, d2)
        u = log_xi - (lA - lF0) / d2
        return 0.5 * (lA + lF0) - 0.5 * (d2 + 4.0) * log_xi + d2 / (2.0 * w) * np.logaddexp(w * u, -w * u)

    def log_F_inside(self, p, lx, x, l1mx):
        return self.log_H(l1mx - lx, p["F0"], p["A"], p["delta"], p["w"]) - 2.0 * lx

    def log_F_inside_grad(self, p, lx, x, l1mx):
        delta, w = p["delta"], p["w"]
        lA, lF0 = np.log(p["A"]), np.log(p["F0"])
        d2 = delta - 2.0
        if abs(d2) < 1e-9:
            d2 = 1e-9
        log_xi = l1mx - lx
        u = log_xi - (lA - lF0) / d2
        th = np.tanh(w * u)
        bracket = np.logaddexp(w * u, -w * u)
        D = (-0.5 * (d2 + 4.0) + 0.5 * d2 * th) * (-1.0 / (1.0 - x)) - 2.0
        dF = {"A": (0.5 - 0.5 * th) / p["A"], "F0": (0.5 + 0.5 * th) / p["F0"],
              "delta": -0.5 * log_xi + bracket / (2.0 * w) + 0.5 * th * (lA - lF0) / d2,
              "w": d2 * (-bracket / (2.0 * w * w) + u * th / (2.0 * w))}
        return D, dF


@register
class AsymptoteCrossover(Crossover):
    """The near-x_c asymptote F(x) = A (1 - x)^(-delta); inf for x >= 1."""

    name = "asymptote"
    formula = "F = A (1 - x)^-delta"

    def default_bounds(self):
        return {"A": (1e-300, np.inf), "delta": (0.05, 10.0)}

    def guess(self, ctx):
        return {"A": ctx.values["F0"], "delta": 1.8}

    def log_F_inside(self, p, lx, x, l1mx):
        return np.log(p["A"]) - p["delta"] * l1mx

    def log_F_inside_grad(self, p, lx, x, l1mx):
        return p["delta"] * x / (1.0 - x), {"A": np.full(np.shape(lx), 1.0 / p["A"]), "delta": -l1mx}

    def F(self, p, x):
        x = np.asarray(x, dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(x >= 1, np.inf, p["A"] * np.power(1.0 - x, -p["delta"]))


@register
class WyartCatesCrossover(AsymptoteCrossover):
    """Wyart-Cates as a crossover function: F(x) = F0 (1 - x)^(-2); inf for x >= 1."""

    name = "wyart_cates"
    formula = "F = F0 (1 - x)^-2"
    delta_name = None

    def default_bounds(self):
        return {"F0": (1e-300, np.inf)}

    def guess(self, ctx):
        return {"F0": ctx.values["F0"]}

    def delta(self, p):
        return 2.0

    def log_F_inside(self, p, lx, x, l1mx):
        return np.log(p["F0"]) - 2.0 * l1mx

    def log_F_inside_grad(self, p, lx, x, l1mx):
        return 2.0 * x / (1.0 - x), {"F0": np.full(np.shape(lx), 1.0 / p["F0"])}

    def F(self, p, x):
        return super().F({"A": p["F0"], "delta": 2.0}, x)


def pieces_for(crossover: str, anisotropy: str, perturbation: str | None, options: PieceOptions,
               onset: str = "stretched") -> dict[str, Piece]:
    """``{kind: piece}`` for the named forms, checked (ValueError names what is wrong)."""
    out = {"onset": piece_class("onset", onset)(options),
           "perturbation": piece_class("perturbation", perturbation)(options),
           "anisotropy": piece_class("anisotropy", anisotropy)(options),
           "crossover": piece_class("crossover", crossover)(options)}
    for p in out.values():
        p.check()
    return out


def parameter_names(pieces: Mapping[str, Piece]) -> list[str]:
    """The model's parameters: onset, perturbation, phi0, anisotropy, crossover (in this order)."""
    names = pieces["onset"].parameter_names + pieces["perturbation"].parameter_names + ["phi0"]
    names += pieces["anisotropy"].parameter_names + pieces["crossover"].parameter_names
    if len(set(names)) != len(names):
        seen = [n for i, n in enumerate(names) if n in names[:i]]
        raise ValueError(f"the model's pieces share parameter name(s) {sorted(set(seen))}; rename the user function's parameters")
    return names
