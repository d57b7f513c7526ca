"""Write the importer test fixtures in this folder (run once: ``python make_fixtures.py``).

The files imitate real exports (layouts modelled on Anton Paar RheoCompass, TA TRIOS, LAMMPS
29 Sep 2021 and LF-DEM output) with synthetic numbers from known formulas, so the tests can check
the values read back. See README.md.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

HERE = Path(__file__).parent


def anton_paar_utf16() -> None:
    # One flow curve at one volume fraction: tab separated, UTF-16 LE with BOM, a preamble, a header
    # row and a units row, viscosity in mPa·s. eta = sigma / rate holds exactly in the data.
    rates = np.geomspace(0.1, 100.0, 8)
    eta_mpas = 2000.0 * rates**0.3  # shear thickening, mPa s
    lines = [
        "Project:\tcornstarch_2024",
        "Test:\tFlow curve 52 %",
        "Device:\tMCR 302 SN81234567; FW3.90; Slot3",
        "Application:\tRheoCompass V1.30.1064",
        "Measuring System:\tCC27-SN12345; [d=0 mm]",
        "",
        "Result:\tcornstarch 52 - 1",
        "Interval and data points:\t1\t8",
        "Meas. Pts.\tShear Rate\tShear Stress\tViscosity\tStatus",
        "\t[1/s]\t[Pa]\t[mPa·s]\t[]",
    ]
    for k, (rate, eta) in enumerate(zip(rates, eta_mpas), start=1):
        stress = eta * 1e-3 * rate
        lines.append(f"{k}\t{rate:.6g}\t{stress:.6g}\t{eta:.6g}\tDy_auto")
    (HERE / "anton_paar_flow_curve.txt").write_bytes(("\r\n".join(lines) + "\r\n").encode("utf-16"))  # utf-16 writes the BOM


def semicolon_decimal_comma() -> None:
    # Long layout, UTF-8 with BOM, semicolons, decimal commas, a named perturbation column.
    rows = ["phi;Shear stress [Pa];Viscosity [Pa s];OSP rate [1/s];Viscosity error [Pa s]"]
    for phi in (0.50, 0.52):
        for stress in (1.0, 10.0, 100.0):
            for osp in (0.0, 5.0):
                eta = 10.0 * phi * (1 + stress / 100.0) / (1 + osp / 10.0)
                rows.append(";".join(f"{v:.6g}".replace(".", ",") for v in (phi, stress, eta, osp, 0.01 * eta)))
    (HERE / "osp_semicolon_comma.csv").write_bytes(("\n".join(rows) + "\n").encode("utf-8-sig"))


def wide() -> None:
    # Wide layout: one stress column, one viscosity column per volume fraction; empty cells where a
    # volume fraction was not measured at that stress.
    stresses = [0.5, 1, 2, 5, 10, 20]
    header = "Shear Stress [Pa],eta phi=0.50 [Pa s],eta phi=0.52 [Pa s],eta phi=0.54 [Pa s]"
    out = [header]
    for i, s in enumerate(stresses):
        cells = [f"{s:g}"]
        for j, phi in enumerate((0.50, 0.52, 0.54)):
            eta = 1.0 / (0.6 - phi) ** 2 * (1 + 0.1 * s)
            cells.append("" if (j == 2 and i >= 4) else f"{eta:.6g}")
        out.append(",".join(cells))
    (HERE / "wide_layout.csv").write_text("\n".join(out) + "\n", encoding="utf-8")


def reduced() -> None:
    # Dimensionless data (sigma_star, eta_r, sigma_a_star) as a simulation group might tabulate it.
    out = ["phi,sigma_star,eta_r,eta_r_err,sigma_a_star,n_fc"]
    for phi in (0.54, 0.56):
        for s in (0.1, 1.0, 10.0):
            for sa in (0.0, 50.0):
                eta = 20.0 * (1 + s) * (1 + phi) / (1 + sa / 100)
                out.append(f"{phi},{s},{eta:.6g},{0.02 * eta:.4g},{sa},{2.0 + s / 10:.3g}")
    (HERE / "reduced_units.csv").write_text("\n".join(out) + "\n", encoding="utf-8")


def broken_tables() -> None:
    (HERE / "broken_cells.csv").write_text(
        "phi,Shear Stress [Pa],Viscosity [Pa s]\n"
        "0.50,1.0,2.0\n"
        "0.50,abc,2.1\n"        # line 3: non-numeric stress
        "0.50,3.0,\n"           # line 4: empty viscosity
        "0.50,4.0,NaN\n"        # line 5: NaN viscosity
        "1.20,5.0,2.5\n"        # line 6: phi outside (0, 1)
        "0.50,6.0,-2.6\n",      # line 7: negative viscosity
        encoding="utf-8",
    )
    (HERE / "broken_units.csv").write_text(
        "phi,Shear Stress [furlong],Viscosity [Pa s]\n0.5,1,2\n0.5,2,3\n", encoding="utf-8"
    )
    (HERE / "missing_column.csv").write_text(
        "phi,Torque [mNm],Viscosity [Pa s]\n0.5,1,2\n0.5,2,3\n", encoding="utf-8"
    )
    (HERE / "jammed_table.csv").write_text(
        "phi,sigma_star,eta_r\n0.55,1.0,100\n0.60,1.0,-50\n0.62,1.0,1e15\n0.56,2.0,120\n", encoding="utf-8"
    )


def _ar1(n: int, rho: float, mean: float, sd: float, rng) -> np.ndarray:
    x = np.empty(n)
    x[0] = rng.normal(0.0, sd)
    noise = rng.normal(0.0, sd * math.sqrt(1 - rho**2), n)
    for i in range(1, n):
        x[i] = rho * x[i - 1] + noise[i]
    return mean + x


def lammps(name: str, eta_mean: float, sigstar_mean: float, nfc_mean: float, phi: float, seed: int, columns_ok: bool = True) -> None:
    rng = np.random.default_rng(seed)
    n1, n2 = 21, 201
    strain_rate, dt, every = 1.0, 1e-4, 500  # strain per thermo row = 0.05
    visc = _ar1(n1 + n2, 0.5, eta_mean, 0.05 * abs(eta_mean), rng)
    visc[:n1] = eta_mean * np.linspace(0.2, 1.0, n1)  # the start-up transient
    sig = sigstar_mean * visc / eta_mean
    nfc = _ar1(n1 + n2, 0.5, nfc_mean, 0.1, rng)
    third = "c_nfc" if columns_ok else "c_ncontact"
    header = f"   Step          Temp          v_visc       v_sigstar       {third}        v_strain"
    out = [
        "LAMMPS (29 Sep 2021 - Update 2)",
        "OMP_NUM_THREADS environment is not set. Defaulting to 1 thread. (src/comm.cpp:98)",
        "  using 1 OpenMP thread(s) per MPI task",
        f"variable phi equal {phi}",
        "variable sigastar equal 25.0",
        "variable erate equal 1.0",
        "units lj",
        "atom_style sphere",
        "comm_modify vel yes",
        "fix 1 all nve/sphere",
        "fix 2 all deform 1 xy erate ${erate} remap v",
        "fix 2 all deform 1 xy erate 1 remap v",
        "thermo_style custom step temp v_visc v_sigstar c_nfc v_strain",
        f"thermo {every}",
        "run 10000",
        "WARNING: Using 'neigh_modify every 1 delay 0 check yes' setting during minimization (src/min.cpp:188)",
        "Per MPI rank memory allocation (min/avg/max) = 5.123 | 5.123 | 5.123 Mbytes",
        header,
    ]
    step = 0

    def row(k):
        return f"{step:8d} {1e-6 * (1 + k % 3):13.6g} {visc[k]:13.8g} {sig[k]:13.8g} {nfc[k]:13.8g} {step * dt * strain_rate:13.8g}"

    for k in range(n1):
        step = k * every
        out.append(row(k))
        if k == 7:
            out.append("WARNING: Shake determinant < 0.0 (src/RIGID/fix_shake.cpp:2512)")
    out += [
        "Loop time of 12.3456 on 1 procs for 10000 steps with 1000 atoms",
        "",
        "Performance: 69987.654 tau/day, 810.042 timesteps/s",
        "99.8% CPU use with 1 MPI tasks x 1 OpenMP threads",
        "",
        "run 100000",
        "Per MPI rank memory allocation (min/avg/max) = 5.123 | 5.123 | 5.123 Mbytes",
        header,
    ]
    # The second run starts with the last row of the first (same Step), as LAMMPS prints it.
    for k in range(n1 - 1, n1 + n2):
        step = k * every
        out.append(row(k))
        if k == n1 + 50:
            out.append("WARNING: Dihedral problem: 0 100000 12 13 14 15 (src/dihedral.cpp:123)")
    out += [
        "Loop time of 123.456 on 1 procs for 100000 steps with 1000 atoms",
        "",
        "Total wall time: 0:02:15",
    ]
    (HERE / name).write_text("\n".join(out) + "\n", encoding="utf-8")


def lfdem(name: str, phi_in_header: bool = True, bad_cell: bool = False) -> None:
    rng = np.random.default_rng(7)
    n = 200
    strain = np.arange(n) * 0.05
    visc = _ar1(n, 0.6, 150.0, 8.0, rng)
    visc[:20] = np.linspace(40, 150, 20)
    target_stress = 2.0  # stress-controlled, in r units: sigma_LF
    rate = target_stress / visc
    nfc = _ar1(n, 0.6, 3.2, 0.1, rng)
    header = [
        "# LF_DEM version v2.5.1-12-gabc1234",
        "# np 500",
    ]
    if phi_in_header:
        header.append("# VF 0.56")
    header += [
        "# Lx 24.5", "# Ly 24.5", "# Lz 24.5", "# flow_type shear",
        "# data in r units.",
        "#1: time", "#2: cumulated shear strain", "#3: shear rate", "#4: viscosity",
        "#5: Viscosity(contact)", "#6: Viscosity(hydro)", "#7: Viscosity(repulsion)",
        "#8: particle pressure", "#9: particle pressure contact", "#10: N1 viscosity", "#11: N2 viscosity",
        "#12: energy", "#13: min gap", "#14: max tangential displacement",
        "#15: contact number", "#16: frictional contact number", "#17: number of interaction",
        "#18: max velocity", "#19: max angular velocity", "#20: dt", "#21: kn", "#22: kt", "#23: kr",
        "#24-26: shear strain", "#27: shear stress", "#28: theta shear",
        "",
    ]
    rows = []
    for k in range(n):
        cells = [
            f"{strain[k] / rate[k]:.6g}", f"{strain[k]:.6g}", f"{rate[k]:.6g}", f"{visc[k]:.6g}",
            f"{0.7 * visc[k]:.6g}", f"{0.2 * visc[k]:.6g}", f"{0.1 * visc[k]:.6g}",
            "12.3", "10.1", "5.5", "-2.2", "0.01", "-0.012", "0.003",
            f"{nfc[k] + 0.4:.6g}", f"{nfc[k]:.6g}", "2300", "1.2", "0.8", "1e-4", "10000", "7000", "n",
            f"{strain[k]:.6g}", "0", "0", f"{target_stress:g}", "0",
        ]
        if bad_cell and k == 30:
            cells[3] = "1.2.3"
        rows.append(" ".join(cells) + " ")
    (HERE / name).write_text("\n".join(header + rows) + "\n", encoding="utf-8")

# Multi-interval RheoCompass export: the numbers of each interval follow these formulas, so the
# tests can recompute them. Four intervals of 380/97/88/380 points at four volume fractions.
RHEOCOMPASS_INTERVALS = ((380, 0.50), (97, 0.52), (88, 0.54), (380, 0.56))


def rheocompass_eta_mpas(stress: np.ndarray, phi: float) -> np.ndarray:
    """Viscosity (mPa·s) written in interval at volume fraction ``phi``: thickening with stress."""
    return 1000.0 / (0.6 - phi) * (1.0 + np.sqrt(stress / 10.0))


def rheocompass_multi_interval() -> None:
    # The layout of a RheoCompass "multi-interval" table export: UTF-16 LE with BOM, CRLF, tab
    # separated; a preamble; per interval a "Result:" block, a header whose first cell is the label
    # "Interval data:", a line of tabs only, a units row starting with two empty cells, then data
    # rows whose first cell is empty. Viscosity and Complex Viscosity are both in mPa·s (the second
    # is 0.7 x the first, so choosing by unit instead of name would be caught).
    names = ["Interval data:", "Point No.", "Time", "Shear Stress", "Shear Rate", "Viscosity", "Gap",
             "Complex Viscosity", "Torque"]
    units = ["", "", "[s]", "[Pa]", "[1/s]", "[mPa·s]", "[mm]", "[mPa·s]", "[mN·m]"]
    lines = [
        "Project:\tsilica_acoustic",
        "Test:\tFlow curves at four volume fractions",
        "Device:\tMCR 302 SN81234567; FW3.90; Slot3",
        "Application:\tRheoCompass V1.30.1064",
        "",
    ]
    for k, (n, phi) in enumerate(RHEOCOMPASS_INTERVALS, start=1):
        stress = np.geomspace(0.1, 1000.0, n)
        eta = rheocompass_eta_mpas(stress, phi)
        rate = stress / (eta * 1e-3)
        lines += [f"Result:\tsilica {phi:.2f} - {k}", f"Interval:\t{k}", "\t".join(names),
                  "\t" * (len(names) - 1), "\t".join(units)]
        for i in range(n):
            cells = ["", str(i + 1), f"{10.0 * (i + 1):.1f}", f"{stress[i]:.6g}", f"{rate[i]:.6g}", f"{eta[i]:.6g}",
                     "1", f"{0.7 * eta[i]:.6g}", f"{0.05 * stress[i]:.6g}"]
            lines.append("\t".join(cells))
        lines.append("")
    (HERE / "rheocompass_four_intervals.txt").write_bytes(("\r\n".join(lines) + "\r\n").encode("utf-16"))


def trios_steps() -> None:
    # TA Instruments TRIOS text export ("Export to LIMS"): name/value preamble and [section] blocks,
    # then per step "[step]", the step name, a header, a units row without brackets, the data. No
    # blank line between steps. The first step (a peak hold) is not a flow curve.
    out = ["Filename\tcornstarch_0p44.tri", "Instrument name\tDHR-3 5343-1234", "Operator\tlab", "rundate\t12/03/2024",
           "Sample name\tcornstarch 44 %", "Geometry name\t40 mm parallel plate", "Procedure name\tPeak hold",
           "\tFlow ramp", "\tFlow ramp", "[File Parameters]", "Instrument type\tDHR", "Trios version\t5.1.0.46403",
           "[Geometry Parameters]", "Geometry Type\tParallel plate", "Gap\t1000.0 µm",
           "[step]", "Peak hold - 1", "Time\tStep time\tStress\tShear rate\tViscosity", "s\ts\tPa\t1/s\tPa.s"]
    for i in range(5):
        out.append(f"{i + 1:.5g}\t{i + 1:.5g}\t{50.0 + i:.6g}\t10\t{(50.0 + i) / 10:.6g}")
    for step, phi_shift in ((2, 0.0), (3, 0.1)):
        out += ["[step]", f"Flow ramp - {step}", "Shear rate\tStress\tViscosity\tStep time\tTemperature",
                "1/s\tPa\tPa.s\ts\t°C"]
        for i, rate in enumerate(np.geomspace(0.1, 100.0, 6)):
            eta = 2.0 * (1.0 + phi_shift) * rate**0.2
            out.append(f"{rate:.6g}\t{eta * rate:.6g}\t{eta:.6g}\t{5.0 * (i + 1):g}\t25.01")
    (HERE / "trios_steps.txt").write_text("\n".join(out) + "\n", encoding="utf-8")


def kinexus_rspace() -> None:
    # Malvern Kinexus rSpace table export: one header row "Name(unit)" with the unit glued in
    # parentheses ("Shear rate(s-¹)"), semicolons and decimal commas (a French/German locale),
    # exponents written "1,284E-003", empty cells for quantities an action does not measure, and
    # one column "Action Name" naming the action each row belongs to.
    header = ["Action Name", "Time (sequence)(s)", "Time (action)(s)", "Shear stress(Pa)", "Shear rate(s-¹)",
              "Shear viscosity(Pa s)", "Complex shear stress(Pa)", "Torque(N m)", "Temperature(°C)", "Gap(mm)"]
    out = [";".join(header)]

    def cell(v: float, fmt: str) -> str:
        return format(v, fmt).replace(".", ",")

    t = 100.0
    for action, stresses in (("Pre Shear Initial", np.full(4, 50.0)), ("Up table viscometry", np.geomspace(1.0, 100.0, 7)),
                             ("Down table viscometry", np.geomspace(100.0, 1.0, 7))):
        for i, stress in enumerate(stresses):
            t += 1.0
            eta = 0.8 * (1.0 + stress / 50.0)
            out.append(";".join([action, cell(t, ".1f"), cell(i + 1.0, ".3f"), cell(stress, ".4g"), cell(stress / eta, ".4g"),
                                 cell(eta, ".4g"), "", cell(stress * 4.2e-5, ".4E").replace("E-0", "E-00"), "20,93", "9,1500"]))
    (HERE / "kinexus_rspace.csv").write_text("\n".join(out) + "\n", encoding="utf-8")


def plain_long() -> None:
    # The plain long CSV: the schema's own names (phi, sigma in Pa, eta in Pa s) and a perturbation.
    out = ["phi,sigma,eta,perturbation"]
    for phi in (0.50, 0.54):
        for volts in (0.0, 20.0):
            for sigma in (1.0, 10.0, 100.0):
                out.append(f"{phi},{sigma:g},{10.0 * phi * (1 + sigma / (30.0 + volts)):.6g},{volts:g}")
    (HERE / "plain_long.csv").write_text("\n".join(out) + "\n", encoding="utf-8")


def refusals() -> None:
    # Numbers and units that could be read two ways, and a file cut while written.
    (HERE / "us_thousands.csv").write_text(  # semicolons, thousands separators, no other number that tells
        "phi [%];Shear Stress [Pa];Viscosity [mPa s]\n50;1;1,000\n50;2;1,250\n50;3;2,500\n", encoding="utf-8")
    (HERE / "us_thousands_quoted.csv").write_text(  # a US spreadsheet: commas, quoted cells with thousands separators
        'phi,Shear Stress [Pa],Viscosity [mPa s]\n0.5,1,"1,000"\n0.5,2,"12,500.5"\n', encoding="utf-8")
    (HERE / "stress_in_megapascal.csv").write_text(
        "phi,Shear Stress [MPa],Viscosity [Pa s]\n0.5,1e-6,2\n0.5,2e-6,3\n", encoding="utf-8")
    (HERE / "stress_unit_mpa_lowercase.csv").write_text(
        "phi,Shear Stress [mpa],Viscosity [Pa s]\n0.5,1,2\n0.5,2,3\n", encoding="utf-8")
    # The last row "0.5,3,40.125" cut to "0.5,3,4" while the file was being copied: no final line break.
    (HERE / "table_cut_mid_line.csv").write_text(
        "phi,Shear Stress [Pa],Viscosity [Pa s]\n0.5,1,40.5\n0.5,2,40.25\n0.5,3,4", encoding="utf-8")
    (HERE / "negative_stress.csv").write_text(
        "phi,Shear Stress [Pa],Viscosity [Pa s]\n0.5,1,2\n0.5,-2,3\n", encoding="utf-8")
    (HERE / "angular_rate.csv").write_text(
        "phi,Shear Stress [Pa],Shear Rate [rad/s]\n0.5,1,2\n0.5,2,3\n", encoding="utf-8")


def lammps_cut_in_number() -> None:
    # A log copied while LAMMPS was writing it: the last thermo row ends inside "40.125" ("4").
    rows = [f"{k * 100} {0.1 * k:.1f} 2.5 {40.0 + 0.25 * (k % 2):.3f}" for k in range(30)]
    text = "LAMMPS (29 Sep 2021 - Update 2)\nvariable phi equal 0.55\nStep Time v_sigma_star v_eta_r\n"
    text += "\n".join(rows) + "\n3000 3.0 2.5 4"
    (HERE / "log_cut_in_number.lammps").write_text(text, encoding="utf-8")


def haake_rheowin() -> None:
    # Thermo HAAKE RheoWin text export: a preamble, a blank line, one header of "NAME en UNIT"
    # cells (a French installation; "in" in English) separated by semicolons with a trailing one,
    # a "Nr-Seg" column "segment|point" splitting the rows into measuring segments, empty cells
    # written as a space, and the Windows code page (cp1252) for "Société" and "°C".
    out = ["Thermo RheoWin  3/12/2026 / 1:03 PM", "", "Société: lab Opérateur: admin",
           "Date: 12.03.2026 Temps: 10:17:48 AM Version: HAAKE RheoWin 4.91.0000",
           "Echantillon: cornstarch 46 % N° Echant.: 7", "",
           "Nr-Seg;t en s;t_seg en s;Tau en Pa;GP en 1/s;Eta en Pas;Om en 1/min;M en µNm;T en °C;"]
    t = 0.0
    for segment, stresses in ((1, np.full(3, 5.0)), (2, np.geomspace(0.5, 50.0, 6)), (3, np.geomspace(50.0, 0.5, 6))):
        for i, tau in enumerate(stresses, start=1):
            t += 18.4
            eta = 3.0 * (1.0 + tau / 20.0)
            out.append(f"{segment}|{i};{t:.4g};{18.4 * (i - 1):.4g};{tau:.4g};{tau / eta:.4g};{eta:.4g}; ;{2.1 * tau:.3g};25.0;")
    (HERE / "haake_rheowin.txt").write_bytes(("\r\n".join(out) + "\r\n").encode("cp1252"))


def main() -> None:
    anton_paar_utf16()
    semicolon_decimal_comma()
    wide()
    reduced()
    broken_tables()
    rheocompass_multi_interval()
    trios_steps()
    kinexus_rspace()
    haake_rheowin()
    plain_long()
    refusals()
    lammps_cut_in_number()
    lammps("log_phi0.56.lammps", 80.0, 1.5, 3.1, 0.56, seed=1)
    lammps("log_jammed.lammps", -4.0e15, 2.0, 4.5, 0.62, seed=2)
    lammps("log_wrong_columns.lammps", 80.0, 1.5, 3.1, 0.56, seed=3, columns_ok=False)
    lfdem("data_D3N500VF0.56Bidi1.4_0.5Cubic_1_nobrownian_2X_stress2r.dat")
    lfdem("data_D3N500VF0.58Bidi1.4_0.5Cubic_1_noheader_stress2r.dat", phi_in_header=False)
    lfdem("data_D3N500VF0.56Bidi1.4_0.5Cubic_1_badcell_stress2r.dat", bad_cell=True)


if __name__ == "__main__":
    main()
