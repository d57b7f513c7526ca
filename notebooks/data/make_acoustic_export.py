"""Write ``acoustic_rheocompass.txt``: a synthetic Anton Paar RheoCompass export of an acoustically
perturbed suspension, and ``acoustic_truth.json``: the parameters it was made from.

Run from anywhere: ``python notebooks/data/make_acoustic_export.py`` (deterministic: the same
seed gives the same bytes). The numbers are made by the scaling model with the additive onset
(``additive_voltage``): the onset stress of shear thickening is sigma*_total = sigma0 + s_a V^2,
V the drive voltage of the transducer, with the paper's crossover and a linear C(phi) (see
docs/model.md), and log-normal noise of :data:`NOISE` on every viscosity. No real sample was
measured.

Layout (as RheoCompass writes a multi-interval table export): UTF-16 with byte-order mark, tab
separated, CRLF line ends, a file preamble; per measuring interval a "Result:" and an
"Interval:" line, a header line starting with the label cell ``Interval data:``, a line of tabs
only, a units row (``[Pa]``, ``[mPa·s]``), then the data rows with an empty first cell, and a
blank line. Each volume fraction has first a pre-shear interval (constant shear rate, no
voltage), then one stress ramp per drive voltage: 5 x (1 + 4) = 25 intervals.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from scalingrheo.models import ScalingModel

HERE = Path(__file__).resolve().parent
EXPORT = HERE / "acoustic_rheocompass.txt"
TRUTH = HERE / "acoustic_truth.json"

SEED = 2026
#: Relative (log-normal) noise of each viscosity: a typical repeatability of a stress ramp.
NOISE = 0.035
#: Volume fractions of the samples and drive voltages of the transducer (V).
PHIS = (0.52, 0.54, 0.55, 0.56, 0.57)
VOLTAGES = (0.0, 10.0, 20.0, 30.0)
#: Solvent viscosity (Pa s): a glycerol-water mixture.
ETA_SOLVENT = 0.05
#: Stress ramp of each flow curve (Pa): log-spaced, three decades.
STRESS_RANGE, POINTS_PER_RAMP = (0.5, 500.0), 16
#: Pre-shear before each sample's ramps: constant shear rate (1/s), number of points.
PRESHEAR_RATE, PRESHEAR_POINTS = 5.0, 6
#: Torque per stress of the measuring system (mN m per Pa), for the Torque column only.
TORQUE_PER_PA = 0.0053

#: The generating parameters. Stresses in Pa (sigma0, s_a V^2), s_a in Pa/V^2, the x_c = 1 gauge;
#: C(phi) = c1 phi + c0 with phi_mu = 0.58 and phi0 = 0.64 (as scalingrheo.synthetic.paper_truth).
PARAMS = {"sigma0": 5.0, "beta": 1.0, "s_a": 0.02, "phi0": 0.64, "c1": 7.51 / 25.1, "c0": -2.85 / 25.1,
          "F0": 0.5, "A": 0.25, "delta": 1.48, "w": 1.0}
MODEL = ScalingModel("ramaswamy", "linear", "additive_voltage")


def intervals(rng: np.random.Generator):
    """Yield (result name, phi, voltage or None for the pre-shear, stress [Pa], eta [Pa s])."""
    for phi in PHIS:
        low = MODEL.eta_r(PARAMS, np.array([phi]), np.array([1e-6]), np.array([0.0]))[0] * ETA_SOLVENT
        n = PRESHEAR_POINTS
        eta = low * np.exp(NOISE * rng.standard_normal(n))
        yield f"sample phi {phi:.2f} - pre-shear", phi, None, PRESHEAR_RATE * eta, eta
        for volts in VOLTAGES:
            # each ramp starts a little differently, as a user sets the ramp by hand
            lo, hi = STRESS_RANGE
            shift = rng.uniform(-0.3, 0.3) / POINTS_PER_RAMP * np.log10(hi / lo)
            sigma = np.logspace(np.log10(lo) + shift, np.log10(hi) + shift, POINTS_PER_RAMP)
            v = np.full(sigma.size, volts)
            eta_r = MODEL.eta_r(PARAMS, np.full(sigma.size, phi), sigma, v)
            eta = ETA_SOLVENT * eta_r * np.exp(NOISE * rng.standard_normal(sigma.size))
            yield f"sample phi {phi:.2f} - {volts:g} V", phi, volts, sigma, eta


def export_lines(rng: np.random.Generator) -> list[str]:
    """The lines of the export (without line ends)."""
    lines = [
        "Project:\tacoustic_thickening",
        "Test:\tFlow curves under acoustic perturbation, 5 volume fractions x 4 drive voltages",
        "Device:\tMCR 302e SN80000001; FW4.10; Slot2",
        "Measuring system:\tCC27 with piezo transducer",
        "Application:\tRheoCompass V1.30.1064",
        "",
    ]
    header = "Interval data:\tPoint No.\tTime\tShear Stress\tShear Rate\tViscosity\tGap\tComplex Viscosity\tTorque"
    units = "\t\t[s]\t[Pa]\t[1/s]\t[mPa·s]\t[mm]\t[mPa·s]\t[mN·m]"
    for number, (name, _, _, sigma, eta) in enumerate(intervals(rng), start=1):
        lines += [f"Result:\t{name}", f"Interval:\t{number}", header, "\t" * 8, units]
        for k, (s, e) in enumerate(zip(sigma, eta), start=1):
            # the Complex Viscosity column holds another quantity in mPa·s: it must not be taken
            cells = ["", str(k), f"{10.0 * k:.1f}", f"{s:.6g}", f"{s / e:.6g}", f"{1e3 * e:.6g}", "1",
                     f"{0.7e3 * e:.6g}", f"{TORQUE_PER_PA * s:.6g}"]
            lines.append("\t".join(cells))
        lines.append("")
    return lines


def main() -> None:
    """Write the export and the truth file next to this script."""
    rng = np.random.default_rng(SEED)
    text = "\r\n".join(export_lines(rng)) + "\r\n"
    EXPORT.write_bytes(text.encode("utf-16"))  # Python's utf-16 codec writes the byte-order mark
    plan = [{"interval": k, "phi": phi, "voltage": volts, "kind": "pre-shear" if volts is None else "stress ramp"}
            for k, (_, phi, volts, _, _) in enumerate(intervals(np.random.default_rng(SEED)), start=1)]
    truth = {"model": json.loads(MODEL.to_json()), "params": PARAMS, "eta_solvent": ETA_SOLVENT, "noise": NOISE,
             "seed": SEED, "stress_units": "Pa", "perturbation": "acoustic_voltage", "perturbation_units": "V",
             "intervals": plan}
    TRUTH.write_text(json.dumps(truth, indent=1) + "\n", encoding="utf-8")
    print(f"wrote {EXPORT} ({EXPORT.stat().st_size} bytes, {len(plan)} intervals) and {TRUTH}")


if __name__ == "__main__":
    main()
