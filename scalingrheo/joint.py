"""Joint collapse fits of several materials that share part of the model.

:func:`fit_joint` fits one form of the scaling model to the flow curves of several materials at
once: the parameters named in ``shared`` (by default the shape of the crossover, delta, A and w)
are common to all materials, every other parameter (phi0, the onset sigma0 and beta, F0, C(phi),
the perturbation) is one per material. Each material is first fitted alone with
:func:`scalingrheo.collapse.fit_collapse`; those fits give the selected points, their weights and
the starting values of the joint fit, and stay in the result, so that the joint and separate fits
can be compared (chi-square, BIC) on the same points.

Parameter names of the joint fit are ``name__label``: ``phi0__silica``, ``C_3__cornstarch``
(the label with every character other than a letter, digit or underscore replaced by ``_``),
and the shared names as they are (``delta``).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import xarray as xr

from data_schema import perturbation_name, stress_name, viscosity_name
from scalingrheo.collapse import (DELTA_STARTS, CollapseFit, CollapseFitError, _Design, _Evaluator, _least_squares,
                                  _make_params, _one_blas_thread, fit_collapse)
from scalingrheo.models import ScalingModel


def material_key(label) -> str:
    """The suffix of a material's parameter names: ``label`` with non-identifier characters as ``_``."""
    return re.sub(r"\W", "_", str(label))


def default_shared(model: ScalingModel) -> tuple[str, ...]:
    """The crossover's parameters without its amplitude F0 (delta, A, w for ``ramaswamy``)."""
    return tuple(n for n in model.pieces["crossover"].parameter_names if n != "F0")


def _design_of(fit: CollapseFit) -> _Design:
    """The selected points of a fit, with its weights, as the evaluator's input."""
    flow, mask = fit.flow, np.asarray(fit.mask, dtype=bool)
    rows = np.flatnonzero(mask)
    phi = np.asarray(flow["phi"].values, dtype=float)[rows]
    stress = np.asarray(flow[stress_name(flow)].values, dtype=float)[rows]
    eta_name = viscosity_name(flow)
    eta = np.asarray(flow[eta_name].values, dtype=float)[rows]
    if eta_name == "eta" and fit.eta_solvent is not None:
        eta = eta / fit.eta_solvent
    sa = None
    if fit.model.perturbation is not None:
        sa = np.asarray(flow[perturbation_name(flow)].values, dtype=float)[rows]
        sa = np.where(np.isfinite(sa), sa, 0.0)
    if fit.model.pieces["anisotropy"].tabulated:
        index = fit.model.phi_index(phi)
    else:
        index = np.searchsorted(np.unique(np.round(phi, 9)), np.round(phi, 9))
    with np.errstate(divide="ignore"):
        log_sigma = np.log(stress)
    return _Design(phi, log_sigma, sa, np.log(eta), np.asarray(fit.log_error, dtype=float)[rows], index, None, None)


class _JointEvaluator:
    """Residuals and Jacobian of all materials, each a slice of the joint parameter vector."""

    def __init__(self, evaluators: Sequence[_Evaluator], columns: Sequence[np.ndarray], names: list[str]):
        self.evaluators, self.columns, self.names = list(evaluators), [np.asarray(c) for c in columns], names

    def residual(self, theta: np.ndarray, designs) -> np.ndarray:
        return np.concatenate([ev.residual(theta[c], d) for ev, c, d in zip(self.evaluators, self.columns, designs)])

    def residual_jacobian(self, theta: np.ndarray, designs) -> np.ndarray:
        blocks = []
        for ev, c, d in zip(self.evaluators, self.columns, designs):
            part = ev.residual_jacobian(theta[c], d)
            J = np.zeros((part.shape[0], len(self.names)))
            J[:, c] = part
            blocks.append(J)
        return np.vstack(blocks)


@dataclass(frozen=True, eq=False)
class JointFit:
    """A joint fit of several materials.

    Attributes
    ----------
    materials : tuple of str
        The material labels, in the order of the data.
    shared : tuple of str
        The parameters common to all materials.
    models : dict
        ``{label: ScalingModel}`` of each material (its per-phi volume fractions, its levels).
    params, stderr : dict
        Joint parameters (``name__key`` and the shared names) and their covariance standard errors
        (NaN where not estimated or fixed).
    separate : dict
        ``{label: CollapseFit}``: each material fitted alone (the joint fit's starting point).
    chisqr, redchi, aic, bic : float; n_data, n_varys : int; success : bool
        Statistics of the joint fit (lmfit definitions, as for :class:`CollapseFit`).
    """

    materials: tuple
    shared: tuple
    models: dict
    params: dict
    stderr: dict
    separate: dict
    chisqr: float
    redchi: float
    aic: float
    bic: float
    n_data: int
    n_varys: int
    success: bool

    def material_params(self, label) -> dict[str, float]:
        """One material's parameters under the model's own names (for ``models[label]``)."""
        key = material_key(label)
        names = self.models[label].parameter_names
        return {n: self.params[n if n in self.shared else f"{n}__{key}"] for n in names}

    def comparison(self) -> dict[str, float]:
        """Joint against separate fits on the same points: chi-square, free parameters and BIC of each.

        BIC = n ln(chi2/n) + k ln n with n the number of points of all materials; lower is better.
        """
        chi_sep = sum(f.chisqr for f in self.separate.values())
        k_sep = sum(f.n_varys for f in self.separate.values())
        n = self.n_data
        bic = lambda chi, k: n * math.log(chi / n) + k * math.log(n) if chi > 0 else -math.inf  # noqa: E731
        return {"chisqr_joint": self.chisqr, "n_varys_joint": self.n_varys, "bic_joint": bic(self.chisqr, self.n_varys),
                "chisqr_separate": chi_sep, "n_varys_separate": k_sep, "bic_separate": bic(chi_sep, k_sep)}


@_one_blas_thread
def fit_joint(flow: xr.Dataset, model: ScalingModel | None = None, *, material: str = "material",
              shared: Sequence[str] | None = None, fixed: Mapping[str, float] | None = None,
              initial: Mapping | None = None, loss: str = "linear", **fit_options) -> JointFit:
    """Fit one form to several materials with some parameters in common.

    Parameters
    ----------
    flow : xarray.Dataset
        A ``flow_curves`` dataset with a per-point variable ``material`` naming each point's
        material (any labels; at least two distinct).
    model : ScalingModel, optional
        The form of every material (default: :func:`fit_collapse`'s default form).
    material : str
        Name of the label variable.
    shared : sequence of str, optional
        Parameters common to all materials (default :func:`default_shared`: the crossover's
        delta, A, w). Any model parameter may be shared, except per-phi C_i and per-level onsets.
    fixed : dict, optional
        Fixed values by the model's own names, applied to every material (``{"w": 1.0}``).
    initial : dict, optional
        Starting values of the separate fits by the model's own names: one dict for every
        material, or ``{label: dict}`` per material.
    loss : str
        As for :func:`fit_collapse`.
    **fit_options
        Further keywords of :func:`fit_collapse` for the separate fits (``selection``,
        ``error_model``, ``eta_solvent``, ``perturbation``, ...).

    Returns
    -------
    JointFit

    Raises
    ------
    CollapseFitError
        No ``material`` variable, a single material, or a shared name the model does not have.
    """
    if material not in flow:
        raise CollapseFitError(f"the dataset has no per-point variable {material!r} naming the materials of a joint fit")
    labels_all = np.asarray(flow[material].values).astype(str)
    labels = tuple(dict.fromkeys(labels_all))
    if len(labels) < 2:
        raise CollapseFitError(f"a joint fit needs at least two materials; {material!r} has only {list(labels)}")
    keys = [material_key(lb) for lb in labels]
    if len(set(keys)) != len(keys):
        raise CollapseFitError(f"material labels {list(labels)} give the same parameter suffix; rename them")
    fixed = dict(fixed or {})
    separate = {}
    for lb in labels:
        sub = flow.isel(point=np.flatnonzero(labels_all == lb))
        start = initial.get(lb) if initial and lb in initial else initial
        separate[lb] = fit_collapse(sub, model, fixed=fixed or None, initial=start or None, loss=loss, **fit_options)
    models = {lb: f.model for lb, f in separate.items()}
    first = models[labels[0]]
    shared = tuple(default_shared(first) if shared is None else shared)
    for lb, m in models.items():
        bad = [n for n in shared if n not in m.parameter_names or (m.pieces["anisotropy"].tabulated and n in m.anisotropy_names)]
        if bad:
            raise CollapseFitError(f"cannot share {bad} for material {lb!r}: its parameters are {m.parameter_names} "
                                   "(per-phi C_i are one per material and phi)")

    names, values, bounds, fixed_joint, columns = list(shared), {}, {}, {}, []
    for n in shared:
        values[n] = float(np.median([separate[lb].params[n] for lb in labels]))
        lo = max(separate[lb].bounds[n][0] for lb in labels)
        hi = min(separate[lb].bounds[n][1] for lb in labels)
        bounds[n] = (lo, hi)
        if n in fixed:
            fixed_joint[n] = fixed[n]
    for lb, key in zip(labels, keys):
        fit, cols = separate[lb], []
        for n in fit.parameter_names:
            if n in shared:
                cols.append(names.index(n))
                continue
            full = f"{n}__{key}"
            names.append(full)
            cols.append(len(names) - 1)
            values[full], bounds[full] = fit.params[n], fit.bounds[n]
            if not fit.vary[n]:
                fixed_joint[full] = fit.params[n]
        columns.append(np.array(cols))
    ev = _JointEvaluator([_Evaluator(models[lb], models[lb].parameter_names) for lb in labels], columns, names)
    designs = [_design_of(separate[lb]) for lb in labels]
    scale_covar = all(f.error_model.scale_covar for f in separate.values())

    starts = [values]
    if "delta" in shared and "delta" not in fixed_joint:
        starts += [dict(values, delta=d0) for d0 in DELTA_STARTS]
    res = None
    for start in starts:
        trial = _least_squares(ev, designs, _make_params(names, start, bounds, fixed_joint), loss, scale_covar,
                               tol=1e-5 if len(starts) > 1 else 1e-8)
        if res is None or trial.chisqr < res.chisqr:
            res = trial
    res = _least_squares(ev, designs, res.params, loss, scale_covar)
    params = {n: float(res.params[n].value) for n in names}
    stderr = {n: float(res.params[n].stderr) if res.params[n].vary and res.params[n].stderr is not None else math.nan
              for n in names}
    stat = lambda v: float(v) if v is not None and np.isfinite(v) else math.nan  # noqa: E731
    return JointFit(materials=labels, shared=shared, models=models, params=params, stderr=stderr, separate=separate,
                    chisqr=stat(res.chisqr), redchi=stat(res.redchi), aic=stat(res.aic), bic=stat(res.bic),
                    n_data=int(res.ndata), n_varys=int(res.nvarys), success=bool(res.success))
