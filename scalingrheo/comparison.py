"""Fit several forms of the scaling model to one data set and compare them in one table.

:func:`compare_forms` fits each form with :func:`scalingrheo.collapse.fit_collapse` and tabulates
the number of free parameters, chi-square, reduced chi-square, AIC, BIC and the model-free
collapse quality of :mod:`scalingrheo.quality`. A form is named by a short spec (see
:func:`parse_form`), e.g. ``"logistic"``, ``"perturbation=additive_voltage"`` or
``"per_phi,smoothness=1"``.

Statistics
----------
chi-square is the sum of squared weighted residuals of the *data* points (a smoothness
penalty's rows are reported apart, in ``penalty``); n is the number of fitted points and k the
number of free parameters. AIC = n ln(chi2/n) + 2k and BIC = n ln(chi2/n) + k ln n (lmfit's
definitions, as in :class:`~scalingrheo.collapse.CollapseFit`): lower is better, and only
differences between forms fitted to the same points mean anything. For ``per_phi`` with a
smoothness penalty, k counts every C_i although the penalty makes them less than free, so its
AIC and BIC are conservative.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
import xarray as xr

from scalingrheo import model_pieces
from scalingrheo.collapse import CollapseFitError, fit_collapse
from scalingrheo.models import ScalingModel
from scalingrheo.quality import collapse_quality

#: Options of :class:`~scalingrheo.models.ScalingModel` a form spec may set besides the forms.
FORM_OPTIONS = ("smoothness",)
#: The CollapseFit attribute whose per-parameter verdicts fill the ``identifiability`` column
#: (``{name: verdict}``, :attr:`scalingrheo.collapse.CollapseFit.verdicts`).
VERDICTS_ATTRIBUTE = "verdicts"


def parse_form(spec: str | Mapping | ScalingModel, base: ScalingModel) -> ScalingModel:
    """The model a form spec names, starting from ``base``.

    Parameters
    ----------
    spec : str, mapping or ScalingModel
        A comma-separated list of ``key=value`` (keys ``crossover``, ``anisotropy``,
        ``perturbation``, ``smoothness``) or bare form names, each of which must be registered
        for exactly one kind (``"logistic"``, ``"additive_voltage"``, ``"none"`` for no
        perturbation); a mapping of the same; or a model (used as it is).
    base : ScalingModel
        The forms that the spec does not name.

    Raises
    ------
    ValueError
        An unknown key, form or option value (the message names it).
    """
    if isinstance(spec, ScalingModel):
        return spec
    if isinstance(spec, str):
        items = {}
        for token in (t.strip() for t in spec.split(",")):
            if not token:
                continue
            key, sep, value = token.partition("=")
            if sep:
                items[key.strip()] = value.strip()
                continue
            kinds = [k for k in ("crossover", "anisotropy", "perturbation") if _form_name(token) in model_pieces.forms(k)]
            if len(kinds) != 1:
                raise ValueError(f"form {spec!r}: {token!r} is not a form name (crossovers {model_pieces.forms('crossover')}, "
                                 f"anisotropies {model_pieces.forms('anisotropy')}, perturbations "
                                 f"{tuple('none' if p is None else p for p in model_pieces.forms('perturbation'))})")
            items[kinds[0]] = token
        spec = items
    changes = {}
    for key, value in dict(spec).items():
        if key in ("crossover", "anisotropy", "perturbation"):
            changes[key] = _form_name(value)
        elif key in FORM_OPTIONS:
            try:
                changes[key] = float(value)
            except ValueError:
                raise ValueError(f"form option {key}={value!r}: expected a number") from None
        else:
            raise ValueError(f"form key {key!r} unknown: use crossover, anisotropy, perturbation or {', '.join(FORM_OPTIONS)}")
    return dataclasses.replace(base, **changes)


def _form_name(value):
    return None if value in (None, "none", "None") else value


def form_label(model: ScalingModel) -> str:
    """A short name of a model's forms: ``crossover/anisotropy/perturbation`` (+ options)."""
    label = f"{model.crossover}/{model.anisotropy}/{model.perturbation or 'none'}"
    if model.smoothness:
        label += f" (smoothness {model.smoothness:g})"
    if model.transform is not None:
        label += f" ({model.transform.label})"
    return label


@dataclass(frozen=True)
class FormComparison:
    """The table of a comparison and the fits behind it.

    Attributes
    ----------
    table : pandas.DataFrame
        One row per form (index: :func:`form_label`), columns ``n_parameters``, ``n_data``,
        ``chisqr``, ``penalty``, ``redchi``, ``aic``, ``bic``, ``delta_bic`` (BIC minus the lowest),
        ``houdayer_hartmann``, ``bhattacharjee_seno``, ``success``, ``identifiability`` and
        ``note`` (why a form could not be fitted).
    fits : dict
        ``{label: CollapseFit}`` of the forms that were fitted.
    """

    table: pd.DataFrame
    fits: dict

    @property
    def best(self) -> str | None:
        """Label of the form with the lowest BIC (None when no form was fitted)."""
        bic = self.table["bic"].dropna()
        return None if bic.empty else str(bic.idxmin())


def _identifiability(fit) -> str:
    """The verdicts of a fit, summarised (empty while the fit gives none)."""
    verdicts = getattr(fit, VERDICTS_ATTRIBUTE, None)
    if not verdicts:
        return ""
    bad = {}
    for name, verdict in dict(verdicts).items():
        if verdict not in ("determined", "fixed"):
            bad.setdefault(str(verdict), []).append(name)
    if not bad:
        return "all determined"
    return "; ".join(f"{verdict}: {', '.join(names)}" for verdict, names in bad.items())


def _row(fit) -> dict:
    r = np.asarray(fit.residuals, dtype=float)[np.asarray(fit.mask, dtype=bool)]
    chisqr = float(np.sum(r**2))
    n, k = int(r.size), int(fit.n_varys)
    with np.errstate(divide="ignore"):
        log_term = n * math.log(chisqr / n) if chisqr > 0 else -math.inf
    quality = collapse_quality(fit)
    return {"n_parameters": k, "n_data": n, "chisqr": chisqr, "penalty": max(float(fit.chisqr) - chisqr, 0.0),
            "redchi": chisqr / (n - k) if n > k else math.nan, "aic": log_term + 2 * k, "bic": log_term + k * math.log(n),
            "houdayer_hartmann": float(quality["houdayer_hartmann"]), "bhattacharjee_seno": float(quality["bhattacharjee_seno"]),
            "success": bool(fit.success), "identifiability": _identifiability(fit), "note": ""}


def compare_forms(flow: xr.Dataset, forms: Sequence, *, base: ScalingModel | None = None,
                  fixed: Mapping[str, float] | None = None, initial: Mapping[str, float] | None = None,
                  **fit_options) -> FormComparison:
    """Fit each form to ``flow`` and tabulate how well it does.

    Parameters
    ----------
    flow : xarray.Dataset
        A ``flow_curves`` dataset.
    forms : sequence
        Form specs (:func:`parse_form`) or models.
    base : ScalingModel, optional
        The forms a spec does not name. Default: Ramaswamy crossover, per-phi C, and the
        multiplicative g when the data have a non-zero perturbation (none otherwise).
    fixed, initial : dict, optional
        Passed to each fit, restricted to the parameters of its form (``{"w": 1}`` fixes w
        where the form has it).
    **fit_options
        Further keywords of :func:`~scalingrheo.collapse.fit_collapse` (``selection``,
        ``error_model``, ``loss``, ``eta_solvent``).

    Returns
    -------
    FormComparison

    Notes
    -----
    A form that cannot be fitted (e.g. more parameters than points) gets a row with its reason
    in ``note`` and NaN statistics; other errors (an invalid dataset) are raised. Warnings of a
    fit are issued again, once each, with the form's label in front.
    """
    if base is None:
        pert = next((n for n in ("sigma_a_star", "perturbation") if n in flow), None)
        active = pert is not None and bool(np.any(np.nan_to_num(np.asarray(flow[pert].values, dtype=float)) > 0))
        phis = tuple(np.unique(np.round(np.asarray(flow["phi"].values, dtype=float), 9)))
        base = ScalingModel("ramaswamy", "per_phi", "stretched_exp" if active else None, phis=phis)
    models = [parse_form(f, base) for f in forms]
    if not models:
        raise ValueError("compare_forms needs at least one form")
    rows, fits = {}, {}
    for model in models:
        label = form_label(model)
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                fit = fit_collapse(flow, model, fixed=_restrict(fixed, model), initial=_restrict(initial, model), **fit_options)
        except CollapseFitError as err:
            rows[label] = {"note": str(err), "success": False}
            continue
        fits[label] = fit
        rows[label] = _row(fit)
        for message, category in dict.fromkeys((str(w.message), w.category) for w in caught):
            warnings.warn(f"{label}: {message}", category, stacklevel=2)
    table = pd.DataFrame.from_dict(rows, orient="index")
    columns = ["n_parameters", "n_data", "chisqr", "penalty", "redchi", "aic", "bic", "houdayer_hartmann",
               "bhattacharjee_seno", "success", "identifiability", "note"]
    table = table.reindex(columns=columns)
    table.insert(columns.index("bic") + 1, "delta_bic", table["bic"] - table["bic"].min())
    table.index.name = "form"
    return FormComparison(table=table, fits=fits)


def _restrict(values: Mapping[str, float] | None, model: ScalingModel) -> dict | None:
    """The entries of ``values`` that are parameters of ``model`` (per-phi C_i are matched after
    the fit sets the volume fractions, so they are kept for a per-phi model)."""
    if not values:
        return None
    names = set(model.parameter_names)
    tabulated = model.pieces["anisotropy"].tabulated
    return {k: v for k, v in values.items() if k in names or (tabulated and k.startswith("C_"))} or None
