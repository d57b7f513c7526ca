"""The collapse evaluator as it was at commit eefd510 (before the registry of model pieces).

Kept unchanged as the oracle of tests/test_forms.py: the generic evaluator must give the same
ln eta and Jacobian on the forms that existed then.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from scalingrheo.collapse import GAP_MIN, LOG_X_MIN, RESIDUAL_GUARD, X_JAM_EPS


class ReferenceEvaluator:
    """ln eta of a model for a parameter vector ``theta`` (shape (nparam,) or (k, nparam))."""

    def __init__(self, model: ScalingModel, names: list[str]):
        self.model = model
        self.names = list(names)
        self.pos = {n: i for i, n in enumerate(self.names)}
        c_names = model.anisotropy_names
        self.c_pos = np.array([self.pos[n] for n in c_names]) if model.anisotropy == "per_phi" else None

    def _p(self, theta: np.ndarray, name: str) -> np.ndarray:
        return theta[..., self.pos[name], None]

    def log_eta(self, theta: np.ndarray, d: _Design) -> np.ndarray:
        m, p = self.model, lambda n: self._p(theta, n)  # noqa: E731
        with np.errstate(over="ignore", divide="ignore", invalid="ignore", under="ignore"):
            log_sigma0 = np.log(p("sigma0"))
            if m.perturbation == "onset_shift" and d.sigma_a is not None:
                log_sigma0 = np.log(p("sigma0") + p("k_onset") * d.sigma_a)
            log_f = -np.exp(p("beta") * (log_sigma0 - d.log_sigma))
            log_g = 0.0
            if m.perturbation == "stretched_exp" and d.sigma_a is not None:
                log_g = -np.power(d.sigma_a / p("sigma_a0"), p("alpha"))
            if m.anisotropy == "per_phi":
                C = theta[..., self.c_pos][..., d.index]
            elif m.anisotropy == "linear":
                C = p("c1") * d.phi + p("c0")
            else:
                C = (p("c2") * d.phi + p("c1")) * d.phi + p("c0")
            log_C = np.log(np.maximum(C, 1e-300))
            gap = p("phi0") - d.phi
            log_gap = np.where(gap > GAP_MIN, np.log(np.maximum(gap, GAP_MIN)), np.log(GAP_MIN) + (gap - GAP_MIN) / GAP_MIN)
            lx = log_f + log_g + log_C - log_gap
            lx = np.where(np.isnan(lx), LOG_X_MIN, np.maximum(lx, LOG_X_MIN))
            log_F = self._log_F(theta, lx)
        return log_F - 2.0 * log_gap

    def _log_F(self, theta: np.ndarray, lx: np.ndarray) -> np.ndarray:
        """ln F(x) from ln x, continued linearly in ln x beyond x_max = 1 - X_JAM_EPS."""
        m, p = self.model, lambda n: self._p(theta, n)  # noqa: E731
        lx_max = np.log1p(-X_JAM_EPS)
        lxc = np.minimum(lx, lx_max)
        x = np.exp(lxc)
        l1mx = np.log1p(-x)
        if m.crossover == "wyart_cates":
            delta = 2.0
            log_F = np.log(p("F0")) - 2.0 * l1mx
        elif m.crossover == "asymptote":
            delta = p("delta")
            log_F = np.log(p("A")) - delta * l1mx
        else:
            delta = p("delta")
            lA, lF0, w = np.log(p("A")), np.log(p("F0")), p("w")
            d2 = delta - 2.0
            d2 = np.where(np.abs(d2) < 1e-9, 1e-9, d2)
            log_xi = l1mx - lxc
            u = log_xi - (lA - lF0) / d2
            log_H = 0.5 * (lA + lF0) - 0.5 * (d2 + 4.0) * log_xi + d2 / (2.0 * w) * np.logaddexp(w * u, -w * u)
            log_F = log_H - 2.0 * lxc
        x_max = 1.0 - X_JAM_EPS
        slope = delta * x_max / X_JAM_EPS
        return log_F + np.where(lx > lx_max, slope * (lx - lx_max), 0.0)

    def log_eta_grad(self, theta: np.ndarray, d: _Design) -> np.ndarray:
        """d ln eta/d theta, shape (npoints, nparam), for one parameter vector (analytic)."""
        m, names = self.model, self.names
        t = {n: theta[self.pos[n]] for n in names}
        J = np.zeros((d.phi.size, len(names)))
        with np.errstate(over="ignore", divide="ignore", invalid="ignore", under="ignore"):
            sigma0 = t["sigma0"]
            if m.perturbation == "onset_shift" and d.sigma_a is not None:
                sigma0 = t["sigma0"] + t["k_onset"] * d.sigma_a
            ls0 = np.log(sigma0)
            q = np.exp(t["beta"] * (ls0 - d.log_sigma))        # (sigma0/sigma)^beta; 0 at sigma = inf
            log_f = -q
            dlx = {}                                               # d lx / d parameter
            dlx["sigma0"] = np.where(q > 0, -t["beta"] * q / sigma0, 0.0)
            dlx["beta"] = np.where(q > 0, -q * (ls0 - d.log_sigma), 0.0)
            if m.perturbation == "onset_shift" and d.sigma_a is not None:
                dlx["k_onset"] = dlx["sigma0"] * d.sigma_a
            log_g = 0.0
            if m.perturbation == "stretched_exp" and d.sigma_a is not None:
                ratio = d.sigma_a / t["sigma_a0"]
                rg = np.power(ratio, t["alpha"])
                log_g = -rg
                dlx["sigma_a0"] = t["alpha"] * rg / t["sigma_a0"]
                dlx["alpha"] = np.where(rg > 0, -rg * np.log(np.where(ratio > 0, ratio, 1.0)), 0.0)
            if m.anisotropy == "per_phi":
                C = theta[self.c_pos][d.index]
            elif m.anisotropy == "linear":
                C = t["c1"] * d.phi + t["c0"]
            else:
                C = (t["c2"] * d.phi + t["c1"]) * d.phi + t["c0"]
            inv_C = np.where(C > 1e-300, 1.0 / C, 0.0)
            log_C = np.log(np.maximum(C, 1e-300))
            gap = t["phi0"] - d.phi
            open_gap = gap > GAP_MIN
            log_gap = np.where(open_gap, np.log(np.maximum(gap, GAP_MIN)), np.log(GAP_MIN) + (gap - GAP_MIN) / GAP_MIN)
            dlog_gap = np.where(open_gap, 1.0 / np.maximum(gap, GAP_MIN), 1.0 / GAP_MIN)
            lx_raw = log_f + log_g + log_C - log_gap
            live = lx_raw > LOG_X_MIN                              # below the clip ln x is flat
            lx = np.where(live, lx_raw, LOG_X_MIN)
            D, dF = self._log_F_grad(t, lx)                        # d lnF/d lx and d lnF/d crossover parameter
            D = np.where(live, D, 0.0)
            for n, v in dlx.items():
                J[:, self.pos[n]] = D * v
            if m.anisotropy == "per_phi":
                J[np.arange(d.phi.size), self.c_pos[d.index]] = D * inv_C
            else:
                J[:, self.pos["c0"]] = D * inv_C
                J[:, self.pos["c1"]] = D * inv_C * d.phi
                if m.anisotropy == "quadratic":
                    J[:, self.pos["c2"]] = D * inv_C * d.phi**2
            J[:, self.pos["phi0"]] = -(D + 2.0) * dlog_gap
            for n, v in dF.items():
                J[:, self.pos[n]] += v
        return np.nan_to_num(J, nan=0.0, posinf=RESIDUAL_GUARD, neginf=-RESIDUAL_GUARD)

    def _log_F_grad(self, t: Mapping[str, float], lx: np.ndarray):
        m = self.model
        lx_max = np.log1p(-X_JAM_EPS)
        beyond = lx > lx_max
        lxc = np.minimum(lx, lx_max)
        x = np.exp(lxc)
        l1mx = np.log1p(-x)
        x_max = 1.0 - X_JAM_EPS
        dF = {}
        if m.crossover == "wyart_cates":
            delta = 2.0
            D = 2.0 * x / (1.0 - x)
            dF["F0"] = np.full(lx.shape, 1.0 / t["F0"])
        elif m.crossover == "asymptote":
            delta = t["delta"]
            D = delta * x / (1.0 - x)
            dF["A"] = np.full(lx.shape, 1.0 / t["A"])
            dF["delta"] = -l1mx + np.where(beyond, x_max / X_JAM_EPS * (lx - lx_max), 0.0)
        else:
            delta, w = t["delta"], t["w"]
            lA, lF0 = np.log(t["A"]), np.log(t["F0"])
            d2 = delta - 2.0
            if abs(d2) < 1e-9:
                d2 = 1e-9
            log_xi = l1mx - lxc
            u = log_xi - (lA - lF0) / d2
            th = np.tanh(w * u)
            bracket = np.logaddexp(w * u, -w * u)
            D = (-0.5 * (d2 + 4.0) + 0.5 * d2 * th) * (-1.0 / (1.0 - x)) - 2.0
            dF["A"] = (0.5 - 0.5 * th) / t["A"]
            dF["F0"] = (0.5 + 0.5 * th) / t["F0"]
            dF["delta"] = -0.5 * log_xi + bracket / (2.0 * w) + 0.5 * th * (lA - lF0) / d2
            dF["delta"] = dF["delta"] + np.where(beyond, x_max / X_JAM_EPS * (lx - lx_max), 0.0)
            dF["w"] = d2 * (-bracket / (2.0 * w * w) + u * th / (2.0 * w))
        D = np.where(beyond, delta * x_max / X_JAM_EPS, D)
        return D, dF

    def residual(self, theta: np.ndarray, d: _Design) -> np.ndarray:
        r = (d.y - self.log_eta(theta, d)) / d.s
        return np.nan_to_num(r, nan=RESIDUAL_GUARD, posinf=RESIDUAL_GUARD, neginf=-RESIDUAL_GUARD)
