"""Importers: rheometer tables, LAMMPS logs and LF-DEM files to flow-curve sets.

Fixtures are in tests/data/importers/ (see README.md there; regenerate with make_fixtures.py).
Expected values are recomputed here from the fixture text by independent, simpler parsing, or from
the formulas the fixtures were made with, never copied from the importer's output.
"""

from __future__ import annotations

import json
import math
import re
import tempfile
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from data_schema import DataFileError, read_dataset, write_dataset
from scalingrheo.importers import (AmbiguousUnitError, DataFilesError, FlaggedPointsWarning, IgnoredRowsWarning,
                                   TruncatedLineWarning, UnknownUnitError, axis_label, concat_flow_curves, convert,
                                   parse_unit, read_lammps_logs, read_lfdem, read_table)
from scalingrheo.importers.lammps import parse_log
from scalingrheo.importers.runs import steady_start
from scalingrheo.importers.units import KNOWN_UNITS, unit_from_header
from scalingrheo.cli import main
from scalingrheo.steady import ShortRunWarning

DATA = Path(__file__).parent / "data" / "importers"
ANTON = DATA / "anton_paar_flow_curve.txt"
OSP = DATA / "osp_semicolon_comma.csv"
WIDE = DATA / "wide_layout.csv"
REDUCED = DATA / "reduced_units.csv"
LOG = DATA / "log_phi0.56.lammps"
LOG_JAMMED = DATA / "log_jammed.lammps"
LFDEM = DATA / "data_D3N500VF0.56Bidi1.4_0.5Cubic_1_nobrownian_2X_stress2r.dat"
LFDEM_NO_VF = DATA / "data_D3N500VF0.58Bidi1.4_0.5Cubic_1_noheader_stress2r.dat"
LAMMPS_COLUMNS = {"eta_r": "v_visc", "sigma_star": "v_sigstar", "n_fc": "c_nfc", "strain": "v_strain"}


def _round_trip(ds, tmp_path):
    back = read_dataset(write_dataset(ds, tmp_path / "set.nc"), kind="flow_curves")
    for name, var in ds.variables.items():
        if var.dtype.kind in "fiub":
            np.testing.assert_array_equal(back[name].values, var.values, err_msg=name)
        else:
            assert list(back[name].values.astype(str)) == list(var.values.astype(str)), name
        assert back[name].attrs.get("units") == var.attrs.get("units"), name
    assert back.attrs == ds.attrs
    return back


# -- units --------------------------------------------------------------------------------

@pytest.mark.parametrize("text, name", [
    ("Pa", "Pa"), ("mPa", "mPa"), ("Pa s", "Pa s"), ("Pa·s", "Pa s"), ("Pa.s", "Pa s"), ("Pa*s", "Pa s"),
    ("mPa·s", "mPa s"), ("mPas", "mPa s"), ("cP", "cP"), ("1/s", "1/s"), ("s⁻¹", "1/s"), ("s^-1", "1/s"),
    ("[1/s]", "1/s"), ("1", "1"), ("%", "%"),
])
def test_unit_spellings_of_instruments_are_understood(text, name):
    assert parse_unit(text).name == name


def test_unit_conversions_to_schema_units():
    assert convert(2500.0, "mPa s", "Pa s") == pytest.approx(2.5)
    assert convert(1.0, "cP", "mPa s") == pytest.approx(1.0)
    assert convert(1.0, "P", "Pa s") == pytest.approx(0.1)
    assert convert(60.0, "1/min", "1/s") == pytest.approx(1.0)
    assert convert(3.0, "kPa", "Pa") == pytest.approx(3000.0)
    with pytest.raises(ValueError, match="viscosity"):
        convert(1.0, "Pa", "Pa s")


def test_unknown_unit_lists_the_known_ones():
    with pytest.raises(UnknownUnitError) as err:
        parse_unit("furlongs/fortnite")
    for known in ("Pa", "mPa s", "cP", "1/s"):
        assert known in str(err.value)


def test_header_units_are_split_off():
    assert unit_from_header("Shear Stress [Pa]") == ("Shear Stress", "Pa")
    assert unit_from_header("Viscosity (mPa·s)") == ("Viscosity", "mPa·s")
    assert unit_from_header("phi") == ("phi", None)


_UNIT_PAIRS = [(a, b) for a in KNOWN_UNITS.values() for b in KNOWN_UNITS.values() if a.dimension == b.dimension]


@given(st.sampled_from(_UNIT_PAIRS), st.floats(min_value=-1e12, max_value=1e12, allow_nan=False))
def test_converting_there_and_back_is_identity(pair, x):
    a, b = pair
    assert convert(convert(x, a, b), b, a) == pytest.approx(x, rel=1e-12, abs=1e-300)


@settings(max_examples=25, deadline=None)
@given(
    st.lists(st.floats(min_value=1e-3, max_value=1e6, allow_nan=False), min_size=1, max_size=6),
    st.sampled_from([(",", "."), ("\t", "."), (";", ","), ("\t", ",")]),
    st.sampled_from(["utf-8", "utf-8-sig", "utf-16"]),
)
def test_a_table_in_mpa_s_reads_back_in_pa_s(eta_mpas, dialect, encoding):
    delimiter, decimal = dialect
    rows = ["Project: x", "", delimiter.join(["phi", "Shear Stress [Pa]", "Viscosity [mPa·s]"])]
    for k, eta in enumerate(eta_mpas, start=1):
        cells = [f"{0.5:.2f}", f"{float(k):.3f}", repr(eta)]
        rows.append(delimiter.join(c.replace(".", decimal) for c in cells))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "t.csv"
        path.write_bytes(("\n".join(rows) + "\n").encode(encoding))
        ds = read_table(path)
    np.testing.assert_allclose(ds["eta"].values, np.array(eta_mpas) / 1000.0, rtol=1e-15)
    assert ds["eta"].attrs["units"] == "Pa s"


# -- rheometer tables ---------------------------------------------------------------------

def _anton_rows():
    # Independent reading of the fixture: UTF-16, tab separated, rows that start with an integer.
    text = ANTON.read_bytes().decode("utf-16")
    rows = [line.split("\t") for line in text.splitlines()]
    return [(i + 1, r) for i, r in enumerate(rows) if r and r[0].isdigit()]


def test_anton_paar_utf16_export_with_preamble(tmp_path):
    ds = read_table(ANTON, phi=0.52)
    rows = _anton_rows()
    assert ds.sizes["point"] == len(rows) == 8
    np.testing.assert_allclose(ds["eta"].values, [float(r[3]) / 1000 for _, r in rows], rtol=1e-15)
    np.testing.assert_allclose(ds["sigma"].values, [float(r[2]) for _, r in rows], rtol=1e-15)
    np.testing.assert_allclose(ds["eta"].values, ds["sigma"].values / ds["shear_rate"].values, rtol=1e-5)
    assert list(ds["source"].values) == [f"{ANTON.name}:{line}" for line, _ in rows]
    assert ds.attrs["origin"].startswith("Anton Paar")
    prov = json.loads(ds.attrs["provenance"])
    assert prov["encoding"] == "utf-16" and prov["delimiter"] == "\t" and prov["units"]["viscosity"] == "mPa s"
    _round_trip(ds, tmp_path)


def test_given_skip_rows_and_units_override_the_detection():
    detected = read_table(ANTON, phi=0.52)
    given = read_table(ANTON, phi=0.52, skip_rows=8, units={"viscosity": "Pa s"}, origin="MCR 302")
    np.testing.assert_allclose(given["eta"].values, 1000 * detected["eta"].values)
    assert given.attrs["origin"] == "MCR 302"


def test_semicolon_decimal_comma_with_named_perturbation(tmp_path):
    ds = read_table(OSP, perturbation_name="osp_rate")
    phi, sigma, pert = ds["phi"].values, ds["sigma"].values, ds["perturbation"].values
    expected = 10.0 * phi * (1 + sigma / 100.0) / (1 + pert / 10.0)  # the formula of the fixture
    np.testing.assert_allclose(ds["eta"].values, expected, rtol=1e-5)
    np.testing.assert_allclose(ds["eta_err"].values, 0.01 * expected, rtol=1e-4)
    assert ds.sizes["point"] == 12
    assert ds.attrs["perturbation_name"] == "osp_rate"
    assert ds["perturbation"].attrs["units"] == "1/s"
    back = _round_trip(ds, tmp_path)
    assert back.attrs["perturbation_name"] == "osp_rate"


def test_decimal_point_forced_on_a_decimal_comma_file_names_the_cell():
    with pytest.raises(DataFileError) as err:
        read_table(OSP, perturbation_name="osp_rate", decimal=".", skip_rows=0)
    text = str(err.value)
    assert OSP.name in text and "line 2, column 'phi'" in text and "decimal=','" in text


def test_wide_layout(tmp_path):
    ds = read_table(WIDE)
    assert sorted(set(ds["phi"].values.round(6))) == [0.5, 0.52, 0.54]
    assert int((ds["phi"] == 0.54).sum()) == 4  # two cells of that column are empty
    expected = 1.0 / (0.6 - ds["phi"].values) ** 2 * (1 + 0.1 * ds["sigma"].values)
    np.testing.assert_allclose(ds["eta"].values, expected, rtol=1e-5)
    _round_trip(ds, tmp_path)


def test_dimensionless_table_gives_sigma_star_and_eta_r(tmp_path):
    ds = read_table(REDUCED)
    assert {"sigma_star", "eta_r", "eta_r_err", "sigma_a_star", "n_fc"} <= set(ds.data_vars)
    assert "sigma" not in ds and "eta" not in ds
    expected = 20.0 * (1 + ds["sigma_star"]) * (1 + ds["phi"]) / (1 + ds["sigma_a_star"] / 100)
    np.testing.assert_allclose(ds["eta_r"].values, expected.values, rtol=1e-5)
    _round_trip(ds, tmp_path)


def test_viscosity_from_stress_and_rate(tmp_path):
    path = tmp_path / "rate.csv"
    path.write_text("Volume fraction,Stress (kPa),Shear rate [1/min]\n0.4,1,60\n0.4,2,30\n", encoding="utf-8")
    ds = read_table(path)
    np.testing.assert_allclose(ds["sigma"].values, [1000.0, 2000.0])
    np.testing.assert_allclose(ds["eta"].values, [1000.0 / 1.0, 2000.0 / 0.5])


def test_user_column_mapping(tmp_path):
    path = tmp_path / "odd.tsv"
    path.write_text("vol\tTau [Pa]\tEta_app [cP]\n0.3\t1.5\t900\n", encoding="utf-8")
    ds = read_table(path, columns={"phi": "vol", "stress": "tau", "viscosity": "ETA_APP"})
    assert ds["eta"].values[0] == pytest.approx(0.9)
    assert ds["phi"].values[0] == pytest.approx(0.3)


# -- bad tables -----------------------------------------------------------------------------

@pytest.mark.parametrize("line, column, words", [
    (3, "Shear Stress [Pa]", "'abc', not a number"),
    (4, "Viscosity [Pa s]", "empty"),
    (5, "Viscosity [Pa s]", "NaN"),
    (6, "phi", "outside (0, 1)"),
    (7, "Viscosity [Pa s]", "<= 0"),
])
def test_bad_cells_are_named_by_file_line_and_column(line, column, words):
    with pytest.raises(DataFileError) as err:
        read_table(DATA / "broken_cells.csv")
    matching = [str(p) for p in err.value.problems if p.where == f"line {line}, column {column!r}"]
    assert matching, str(err.value)
    assert words in matching[0]
    assert "broken_cells.csv" in str(err.value)


def test_all_problems_of_a_file_are_collected():
    with pytest.raises(DataFileError) as err:
        read_table(DATA / "broken_cells.csv")
    assert len(err.value.problems) == 5
    assert "5 problem(s)" in str(err.value)


def test_unknown_unit_in_header():
    with pytest.raises(DataFileError) as err:
        read_table(DATA / "broken_units.csv")
    text = str(err.value)
    assert "broken_units.csv" in text and "line 1, column 'Shear Stress [furlong]'" in text
    assert "'furlong' ([length]) for stress" in text  # pint knows the furlong, a length, not a stress


def _refusal(path, **options) -> str:
    """The message of the DataFileError that reading ``path`` raises."""
    with pytest.raises(DataFileError) as err:
        read_table(path, **options)
    return str(err.value)


def test_unit_pint_does_not_know(tmp_path):
    path = tmp_path / "u.csv"
    path.write_text("phi,Shear Stress [blorp],Viscosity [Pa s]\n0.5,1,2\n", encoding="utf-8")
    text = _refusal(path)
    assert "line 1, column 'Shear Stress [blorp]': has unknown unit 'blorp' for stress" in text and "mPa s" in text


def test_missing_column_lists_the_columns_there_are():
    with pytest.raises(DataFileError) as err:
        read_table(DATA / "missing_column.csv")
    text = str(err.value)
    assert "missing_column.csv, line 1" in text and "no column for stress" in text and "'Torque [mNm]'" in text


def test_missing_unit_is_an_error(tmp_path):
    path = tmp_path / "nounit.csv"
    path.write_text("phi,stress,viscosity\n0.5,1,2\n", encoding="utf-8")
    with pytest.raises(DataFileError) as err:
        read_table(path)
    text = str(err.value)
    assert "line 1, column 'stress'" in text and "gives no unit" in text and "line 1, column 'viscosity'" in text


def test_undecodable_file_names_the_line(tmp_path):
    path = tmp_path / "latin1.csv"
    path.write_bytes("phi,Shear Stress [Pa],Viscosity [Pa s],T [°C]\n0.5,1,2,20\n".encode("cp1252"))
    with pytest.raises(DataFileError) as err:
        read_table(path)
    assert "line 1" in str(err.value) and "encoding=" in str(err.value)
    ds = read_table(path, encoding="cp1252")
    assert ds["eta"].values[0] == 2.0


# -- flags -----------------------------------------------------------------------------------

def test_table_meaningless_viscosities_are_errors_by_default():
    with pytest.raises(DataFileError) as err:
        read_table(DATA / "jammed_table.csv")
    wheres = [p.where for p in err.value.problems]
    assert wheres == ["line 3, column 'eta_r'", "line 4, column 'eta_r'"]


def test_table_meaningless_viscosities_flagged_on_request(tmp_path):
    with pytest.warns(FlaggedPointsWarning, match=r"2 of 4 points .*1 with eta_r <= 0, 1 with eta_r > 1e\+08"):
        ds = read_table(DATA / "jammed_table.csv", invalid="flag")
    assert list(ds["valid"].values) == [True, False, False, True]
    assert ds["flag"].values[1].startswith("eta_r <= 0") and ds["flag"].values[2].startswith("eta_r > 1e+08")
    assert ds["eta_r"].values[2] == 1e15  # kept as it was
    back = _round_trip(ds, tmp_path)
    assert list(back["valid"].values) == [True, False, False, True]


def test_huge_threshold_is_configurable():
    with pytest.warns(FlaggedPointsWarning, match="3 of 4"):
        ds = read_table(DATA / "jammed_table.csv", invalid="flag", huge=110.0)
    assert list(ds["valid"].values) == [True, False, False, False]


def test_huge_threshold_above_what_the_schema_allows_is_refused():
    # 1e15 can never be a valid point (the flow-curve schema refuses valid viscosities above 1e12)
    with pytest.raises(ValueError, match=r"huge=1e\+16: expected a viscosity threshold in \(0, 1e\+12\]"):
        read_table(DATA / "jammed_table.csv", invalid="flag", huge=1e16)


def test_invalid_option_is_checked():
    with pytest.raises(ValueError, match="invalid="):
        read_table(REDUCED, invalid="ignore")


# -- steady state -----------------------------------------------------------------------------

def test_steady_start():
    assert steady_start(10, discard=0.25) == 3
    assert steady_start(5, strain=[0.0, 0.5, 1.0, 1.5, 2.0], discard_strain=1.0) == 2
    with pytest.raises(ValueError, match="strain"):
        steady_start(5, discard_strain=1.0)


# -- LAMMPS -------------------------------------------------------------------------------------

def _thermo_rows(path):
    # Independent reading: every line of six numbers is a thermo row; repeated steps once.
    rows, seen = [], set()
    for line in path.read_text().splitlines():
        tokens = line.split()
        if len(tokens) == 6 and all(re.fullmatch(r"[-+0-9.eE]+", t) for t in tokens) and tokens[0] not in seen:
            seen.add(tokens[0])
            rows.append([float(t) for t in tokens])
    return np.array(rows)


def test_lammps_log_with_two_blocks_and_warnings(tmp_path):
    blocks, variables, version = parse_log(LOG)
    assert len(blocks) == 2 and all(b.complete for b in blocks)
    assert [len(b.lines) for b in blocks] == [21, 202]  # warnings skipped, the repeated row in both
    assert version == "29 Sep 2021 - Update 2"
    ds = read_lammps_logs(LOG, columns=LAMMPS_COLUMNS, phi_variable="phi", sigma_a_star_variable="sigastar")
    rows = _thermo_rows(LOG)
    kept = rows[math.ceil(0.2 * len(rows)):]
    assert ds["eta_r"].values[0] == pytest.approx(kept[:, 2].mean(), rel=1e-12)
    assert ds["sigma_star"].values[0] == pytest.approx(kept[:, 3].mean(), rel=1e-12)
    assert ds["n_fc"].values[0] == pytest.approx(kept[:, 4].mean(), rel=1e-12)
    assert 0 < ds["eta_r_err"].values[0] < kept[:, 2].std()
    assert ds["phi"].values[0] == 0.56 and ds["sigma_a_star"].values[0] == 25.0
    assert ds.attrs["origin"] == "LAMMPS (29 Sep 2021 - Update 2)"
    assert ds["source"].values[0].startswith(f"{LOG.name}:lines ")
    _round_trip(ds, tmp_path)


def test_lammps_discard_by_strain():
    ds = read_lammps_logs(LOG, columns=LAMMPS_COLUMNS, phi=0.56, discard_strain=2.0)
    rows = _thermo_rows(LOG)
    kept = rows[rows[:, 5] - rows[0, 5] >= 2.0]
    assert ds["eta_r"].values[0] == pytest.approx(kept[:, 2].mean(), rel=1e-12)
    assert json.loads(ds.attrs["provenance"])["runs"][str(LOG)]["first_kept_row"] == len(rows) - len(kept)


def test_lammps_jammed_run_is_flagged_by_default():
    with pytest.warns(FlaggedPointsWarning, match="1 of 2 points"):
        ds = read_lammps_logs([LOG, LOG_JAMMED], columns=LAMMPS_COLUMNS, phi=[0.56, 0.62])
    assert list(ds["valid"].values) == [True, False]
    assert ds["eta_r"].values[1] < 0 and "eta_r <= 0" in ds["flag"].values[1]
    with pytest.raises(DataFileError) as err:
        read_lammps_logs(LOG_JAMMED, columns=LAMMPS_COLUMNS, phi=0.62, invalid="error")
    assert "log_jammed.lammps" in str(err.value) and "column 'v_visc'" in str(err.value) and "lines " in str(err.value)


def test_lammps_missing_column_names_what_exists():
    with pytest.raises(DataFileError) as err:
        read_lammps_logs(DATA / "log_wrong_columns.lammps", columns=LAMMPS_COLUMNS, phi=0.56)
    text = str(err.value)
    assert "log_wrong_columns.lammps, line 18" in text and "'c_nfc' (for n_fc)" in text and "c_ncontact" in text


def test_lammps_default_column_names_and_bad_variables(tmp_path):
    lines = ["variable phi equal ${x}", "variable sa equal 1", "variable sa equal 2", "Step v_eta_r v_sigma_star"]
    lines += [f"{k} {50 + k % 2} 0.5" for k in range(40)] + ["Loop time of 1 on 1 procs"]
    log = tmp_path / "log.lammps"
    log.write_text("\n".join(lines) + "\n")
    ds = read_lammps_logs(log, phi=0.5)
    assert ds["eta_r"].values[0] == pytest.approx(50.5, abs=0.05)
    with pytest.raises(DataFileError) as err:
        read_lammps_logs(log, phi_variable="phi", sigma_a_star_variable="sa")
    text = str(err.value)
    assert "line 1: variable phi is '${x}', not a number" in text
    assert "1 (line 2), 2 (line 3)" in text


def test_short_lammps_run_warns_once_and_lists_why(tmp_path):
    # 12 rows, 9 kept: the steady-state estimator cannot see independent blocks that short.
    values = np.round(np.random.default_rng(1).normal(50.0, 1.0, 12), 6)
    lines = ["Step v_eta_r v_sigma_star"] + [f"{k} {v:.6f} 0.5" for k, v in enumerate(values)] + ["Loop time of 1"]
    log = tmp_path / "log.short"
    log.write_text("\n".join(lines) + "\n")
    with pytest.warns(ShortRunWarning, match="steady-state warning") as caught:
        ds = read_lammps_logs([log, log], phi=0.5)
    assert len([w for w in caught if issubclass(w.category, ShortRunWarning)]) == 1
    assert ds["eta_r"].values[0] == pytest.approx(values[3:].mean(), rel=1e-12)
    steady = json.loads(ds.attrs["provenance"])["runs"][str(log)]["steady_state"]["eta_r"]
    assert not steady["steady"] and steady["warnings"]


def test_lammps_non_numeric_thermo_cell(tmp_path):
    lines = ["Step v_eta_r v_sigma_star"] + [f"{k} 50 0.5" for k in range(20)] + ["20 fifty 0.5", "Loop time of 1"]
    log = tmp_path / "log.bad"
    log.write_text("\n".join(lines) + "\n")
    with pytest.raises(DataFileError) as err:
        read_lammps_logs(log, phi=0.5)
    assert "log.bad, line 22, column 'v_eta_r': is 'fifty', not a number" in str(err.value)


# -- LF-DEM --------------------------------------------------------------------------------------

def _lfdem_table(path):
    text = [line.replace(" n ", " nan ") for line in path.read_text().splitlines() if line.strip() and not line.startswith("#")]
    return np.loadtxt(text)


def test_lfdem_file_with_header(tmp_path):
    ds = read_lfdem(LFDEM)
    table = _lfdem_table(LFDEM)
    kept = table[math.ceil(0.2 * len(table)):]
    assert ds["phi"].values[0] == 0.56  # from "# VF 0.56"
    assert ds["eta_r"].values[0] == pytest.approx(kept[:, 3].mean(), rel=1e-12)  # "#4: viscosity"
    assert ds["n_fc"].values[0] == pytest.approx(kept[:, 15].mean(), rel=1e-12)  # "#16: frictional contact number"
    # stress-controlled at sigma_LF = 2 in r units: sigma_star = sigma_LF / (6 pi)
    assert ds["sigma_star"].values[0] == pytest.approx(2.0 / (6 * math.pi), rel=1e-12)
    assert ds.attrs["origin"] == "LF_DEM v2.5.1-12-gabc1234"
    _round_trip(ds, tmp_path)


def test_lfdem_rate_controlled_stress_is_viscosity_times_rate(tmp_path):
    # Zero the "shear stress" column: sigma_LF then comes from eta_r * rate, which is 2 here.
    lines = LFDEM.read_text().splitlines()
    out = []
    for line in lines:
        if line.strip() and not line.startswith("#"):
            cells = line.split()
            cells[26] = "0"
            line = " ".join(cells)
        out.append(line)
    path = tmp_path / "data_rate.dat"
    path.write_text("\n".join(out) + "\n")
    ds = read_lfdem(path)
    assert ds["sigma_star"].values[0] == pytest.approx(2.0 / (6 * math.pi), rel=1e-5)
    assert json.loads(ds.attrs["provenance"])["runs"][str(path)]["stress_from"] == "viscosity * shear rate"


def test_lfdem_phi_from_file_name_or_user():
    with warnings.catch_warnings():
        warnings.simplefilter("error", FlaggedPointsWarning)  # valid runs raise no flag warning
        ds = read_lfdem([LFDEM, LFDEM_NO_VF])
    assert list(ds["phi"].values) == [0.56, 0.58]
    ds = read_lfdem([LFDEM, LFDEM_NO_VF], phi={LFDEM.name: 0.5, LFDEM_NO_VF.name: 0.51}, sigma_a_star=10.0)
    assert list(ds["phi"].values) == [0.5, 0.51] and list(ds["sigma_a_star"].values) == [10.0, 10.0]


def test_lfdem_old_header_ranges_off_by_one(tmp_path):
    # Some LF-DEM versions wrote "#24-27" for a 3-wide column; columns must follow the start numbers.
    text = LFDEM.read_text().replace("#24-26: shear strain", "#24-27: shear strain")
    path = tmp_path / "data_old.dat"
    path.write_text(text)
    assert read_lfdem(path)["sigma_star"].values[0] == pytest.approx(2.0 / (6 * math.pi))


def test_lfdem_bad_files(tmp_path):
    with pytest.raises(DataFileError) as err:
        read_lfdem(DATA / "data_D3N500VF0.56Bidi1.4_0.5Cubic_1_badcell_stress2r.dat")
    assert "badcell_stress2r.dat, line 66, column 'viscosity': is '1.2.3', not a number" in str(err.value)
    with pytest.raises(DataFileError) as err:
        read_lfdem(LFDEM, columns={"n_fc": "contacts"})
    assert "header, lines 1-34: has no column 'contacts' for n_fc" in str(err.value) and "'frictional contact number'" in str(err.value)
    h_units = tmp_path / "data_h.dat"
    h_units.write_text(LFDEM.read_text().replace("# data in r units.", "# data in h units."))
    with pytest.raises(DataFileError, match="stress_scale"):
        read_lfdem(h_units)
    assert read_lfdem(h_units, stress_scale=1.0)["sigma_star"].values[0] == pytest.approx(2.0)


# -- joining and the command line -------------------------------------------------------------------

def test_concat_keeps_points_and_refuses_mixed_variables():
    a, b = read_table(WIDE), read_table(ANTON, phi=0.52)
    joined = concat_flow_curves([a, read_table(WIDE)])
    assert joined.sizes["point"] == 2 * a.sizes["point"]
    assert len(json.loads(joined.attrs["provenance"])) == 2
    with pytest.raises(ValueError, match="variables"):
        concat_flow_curves([a, b])


def test_cli_import_table(tmp_path, capsys):
    out = tmp_path / "osp.nc"
    code = main(["import", "table", str(OSP), str(OSP), "-o", str(out), "--perturbation-name", "osp_rate",
                 "--unit", "viscosity=mPa s"])
    assert code == 0
    ds = read_dataset(out, kind="flow_curves")
    assert ds.sizes["point"] == 24
    direct = read_table(OSP, perturbation_name="osp_rate")
    np.testing.assert_allclose(ds["eta"].values[:12], direct["eta"].values / 1000)
    assert "24 points" in capsys.readouterr().out


def test_cli_import_simulations(tmp_path, capsys):
    out = tmp_path / "lammps.nc"
    args = ["import", "lammps", str(LOG), str(LOG_JAMMED), "-o", str(out), "--phi-variable", "phi"]
    args += [f"--column={q}={c}" for q, c in LAMMPS_COLUMNS.items()]
    assert main(args) == 0
    assert list(read_dataset(out)["valid"].values) == [True, False]
    assert "1 of 2 points kept with valid=False" in capsys.readouterr().err
    out2 = tmp_path / "lfdem.nc"
    assert main(["import", "lfdem", str(LFDEM), "-o", str(out2), "--discard", "0.5"]) == 0
    assert read_dataset(out2)["phi"].values[0] == 0.56


def test_cli_reports_bad_files(tmp_path, capsys):
    code = main(["import", "table", str(DATA / "broken_cells.csv"), "-o", str(tmp_path / "x.nc")])
    assert code == 2
    err = capsys.readouterr().err
    assert "broken_cells.csv, line 3, column 'Shear Stress [Pa]'" in err
    assert not (tmp_path / "x.nc").exists()


# -- more table shapes --------------------------------------------------------------------------------

TA_STYLE = (
    "Filename\tcornstarch.tri\nInstrument serial number\t4010-1234\nrundate\t3/12/2024\n"
    "Geometry name\t40 mm parallel plate\nTemperature\t25.0\t°C\n[step]\nFlow ramp - 1\n"
    "Shear rate\tStress\tViscosity\tStep time\tTemperature\n1/s\tPa\tPa.s\ts\t°C\n"
    "0.1\t1.2\t12\t5\t25.01\n1\t3.4\t3.4\t10\t25.02\n"
    "\n[step]\nFlow ramp - 2\n"
    "Shear rate\tStress\tViscosity\tStep time\tTemperature\n1/s\tPa\tPa.s\ts\t°C\n"
    "0.1\t1.0\t10\t5\t25.0\n"
)


def test_ta_style_export_with_units_row_and_two_steps(tmp_path):
    path = tmp_path / "trios.txt"
    path.write_text(TA_STYLE, encoding="utf-8")
    with pytest.raises(DataFileError) as err:  # two steps and no choice: refused, listing the steps
        read_table(path, phi=0.45)
    text = str(err.value)
    assert "holds 2 tables (1: Flow ramp - 1, header at line 8, 2 rows; 2: Flow ramp - 2, header at line 15, 1 rows)" in text
    assert "interval=K" in text
    ds = read_table(path, phi=0.45, origin="TA DHR-3", interval=1)
    np.testing.assert_allclose(ds["eta"].values, [12.0, 3.4])
    np.testing.assert_allclose(ds["shear_rate"].values, [0.1, 1.0])
    assert list(ds["source"].values) == ["trios.txt:10", "trios.txt:11"]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        second = read_table(path, phi=0.45, skip_rows=14)
        both = read_table(path, phi=[0.45, 0.47])
    np.testing.assert_allclose(second["eta"].values, [10.0])
    np.testing.assert_allclose(both["phi"].values, [0.45, 0.45, 0.47])
    assert list(both["source"].values) == ["trios.txt:10", "trios.txt:11", "trios.txt:17"]


def test_wide_columns_given_and_constant_perturbation(tmp_path):
    path = tmp_path / "wide.csv"
    path.write_text("Stress [Pa];A [mPa s];B [Pa s]\n1;100;0,2\n2;110;\n", encoding="utf-8")
    ds = read_table(path, layout="wide", phi_columns={0.4: "A", 0.45: "B"},
                    perturbation=30.0, perturbation_name="acoustic_voltage", perturbation_units="V")
    assert list(ds["phi"].values) == [0.4, 0.45, 0.4]
    np.testing.assert_allclose(ds["eta"].values, [0.1, 0.2, 0.11])
    assert ds["perturbation"].attrs["units"] == "V" and ds.attrs["perturbation_name"] == "acoustic_voltage"
    np.testing.assert_allclose(ds["perturbation"].values, 30.0)


def test_phi_in_percent_and_phi_given_twice(tmp_path):
    path = tmp_path / "pct.csv"
    path.write_text("phi [%],Shear Stress [Pa],Viscosity [Pa s]\n52,1,2\n", encoding="utf-8")
    assert read_table(path)["phi"].values[0] == pytest.approx(0.52)
    with pytest.raises(ValueError, match="give one"):
        read_table(path, phi=0.5)


def test_german_export(tmp_path):
    path = tmp_path / "de.csv"
    text = "Probe:;Maisstärke\nMesspunkt;Scherrate [1/s];Schubspannung [Pa];Viskosität [mPa·s]\n1;0,5;1,5;3000\n2;1,0;2,5;2500\n"
    path.write_text(text, encoding="utf-8")
    ds = read_table(path, phi=0.44)
    np.testing.assert_allclose(ds["eta"].values, [3.0, 2.5])
    np.testing.assert_allclose(ds["shear_rate"].values, [0.5, 1.0])
    assert json.loads(ds.attrs["provenance"])["decimal"] == ","


def test_header_is_the_row_above_the_longest_run_of_numbers(tmp_path):
    # The preamble has a names line over one line of numbers; the table below has more rows.
    path = tmp_path / "pre.csv"
    path.write_text("Interval,Points,Of\n1,8,2\n\nphi,Shear Stress [Pa],Viscosity [Pa s]\n0.5,1,2\n0.5,2,3\n", encoding="utf-8")
    ds = read_table(path)
    assert list(ds["source"].values) == ["pre.csv:5", "pre.csv:6"]


def test_lammps_warning_after_header_and_run_cut_off(tmp_path):
    lines = ["Step Time v_eta_r v_sigma_star", "WARNING: Too many neighbors (src/npair.cpp:1)"]
    lines += [f"{k} {0.1 * k:.1f} {40 + k % 3} 2.5" for k in range(30)] + ["30 3.0 41"]  # killed mid-row
    log = tmp_path / "log.cut"
    log.write_text("\n".join(lines) + "\n")
    blocks, _, _ = parse_log(log)
    assert len(blocks) == 1 and not blocks[0].complete and len(blocks[0].lines) == 30
    ds = read_lammps_logs(log, phi=0.5, discard=0.0)
    assert ds["eta_r"].values[0] == pytest.approx(np.mean([40 + k % 3 for k in range(30)]))
    assert json.loads(ds.attrs["provenance"])["runs"][str(log)]["incomplete_blocks"] == [1]


def test_problems_of_several_files_are_reported_together(tmp_path, capsys):
    bad = [DATA / "broken_cells.csv", DATA / "broken_units.csv"]
    code = main(["import", "table", *map(str, bad), str(REDUCED), "-o", str(tmp_path / "x.nc")])
    err = capsys.readouterr().err
    assert code == 2 and "2 files cannot be imported" in err
    assert "broken_cells.csv, line 3" in err and "broken_units.csv, line 1" in err
    with pytest.raises(DataFilesError) as many:
        read_lfdem([DATA / "data_D3N500VF0.56Bidi1.4_0.5Cubic_1_badcell_stress2r.dat", LFDEM], columns={"n_fc": "nope"})
    assert len(many.value.errors) == 2


def test_missing_phi_is_an_error_for_simulations(tmp_path):
    no_vf = tmp_path / "data_run7.dat"
    no_vf.write_text(LFDEM_NO_VF.read_text())
    with pytest.raises(DataFileError) as err:
        read_lfdem(no_vf)
    assert "data_run7.dat, header, lines 1-33" in str(err.value) and "phi= given" in str(err.value)
    with pytest.raises(DataFileError) as err:
        read_lammps_logs(LOG, columns=LAMMPS_COLUMNS)
    assert "log_phi0.56.lammps, phi: is not given" in str(err.value)
    with pytest.raises(DataFileError, match="define no variable 'volfrac'"):
        read_lammps_logs(LOG, columns=LAMMPS_COLUMNS, phi_variable="volfrac")


# -- exports as they come: several intervals, label cells, other instruments ------------------------

RHEOCOMPASS = DATA / "rheocompass_four_intervals.txt"
TRIOS = DATA / "trios_steps.txt"
KINEXUS = DATA / "kinexus_rspace.csv"
PLAIN = DATA / "plain_long.csv"
# The importer multiplies by the unit's factor (1e-3, itself rounded) where this file divides by
# 1000: the two differ by at most two roundings.
TWO_ROUNDINGS = 2 * np.finfo(float).eps


def _rheocompass_intervals():
    # Independent reading: UTF-16, tab separated; an interval's rows follow the line starting with
    # "Interval data:" (its header), a tab-only line and a units row; they end at a blank line.
    lines = RHEOCOMPASS.read_bytes().decode("utf-16").splitlines()
    header = [i for i, line in enumerate(lines) if line.startswith("Interval data:")]
    names = lines[header[0]].split("\t")
    intervals = []
    for h in header:
        assert lines[h + 1].strip("\t") == "" and lines[h + 2].startswith("\t\t[s]")
        rows, i = [], h + 3
        while i < len(lines) and lines[i].strip():
            rows.append((i + 1, lines[i].split("\t")))
            i += 1
        intervals.append(rows)
    col = {name: k for k, name in enumerate(names)}
    return intervals, col


def test_rheocompass_multi_interval_export_needs_a_choice():
    intervals, _ = _rheocompass_intervals()
    assert [len(rows) for rows in intervals] == [380, 97, 88, 380]
    with pytest.raises(DataFileError) as err:
        read_table(RHEOCOMPASS, phi=0.52)
    text = str(err.value)
    assert "holds 4 tables" in text and "380 rows" in text and "97 rows" in text and "88 rows" in text
    assert "interval=K" in text and "phi=[...]" in text


def test_rheocompass_one_interval_by_name_not_by_unit():
    intervals, col = _rheocompass_intervals()
    ds = read_table(RHEOCOMPASS, interval=2, phi=0.52)
    rows = intervals[1]
    assert list(ds["source"].values) == [f"{RHEOCOMPASS.name}:{line}" for line, _ in rows]
    visc = np.array([float(cells[col["Viscosity"]]) for _, cells in rows]) / 1000.0
    complex_visc = np.array([float(cells[col["Complex Viscosity"]]) for _, cells in rows]) / 1000.0
    stress = np.array([float(cells[col["Shear Stress"]]) for _, cells in rows])
    np.testing.assert_allclose(ds["eta"].values, visc, rtol=TWO_ROUNDINGS)
    assert not np.allclose(ds["eta"].values, complex_visc)  # the other mPa·s column was not taken
    np.testing.assert_array_equal(ds["sigma"].values, stress)
    assert ds["eta"].attrs["reported_units"] == "mPa s" and ds["eta"].attrs["units"] == "Pa s"
    prov = json.loads(ds.attrs["provenance"])
    assert prov["tables"] == [{"interval": 2, "name": "", "header_line": 394, "rows": 97, "phi": 0.52}]
    assert prov["columns"]["viscosity"] == "Viscosity [mPa·s]"


def test_rheocompass_all_intervals_one_phi_each(tmp_path):
    intervals, col = _rheocompass_intervals()
    phis = [0.50, 0.52, 0.54, 0.56]
    ds = read_table(RHEOCOMPASS, phi=phis)
    assert ds.sizes["point"] == 945
    expected_phi = np.concatenate([np.full(len(rows), p) for rows, p in zip(intervals, phis)])
    np.testing.assert_array_equal(ds["phi"].values, expected_phi)
    visc = np.array([float(cells[col["Viscosity"]]) for rows in intervals for _, cells in rows]) / 1000.0
    np.testing.assert_allclose(ds["eta"].values, visc, rtol=TWO_ROUNDINGS)
    _round_trip(ds, tmp_path)
    with pytest.raises(ValueError, match="phi has 3 values for 4 table"):
        read_table(RHEOCOMPASS, phi=phis[:3])
    with pytest.raises(ValueError, match="holds 4 table"):
        read_table(RHEOCOMPASS, interval=5, phi=0.5)
    two = read_table(RHEOCOMPASS, interval=[1, 3], phi=[0.5, 0.54])
    assert two.sizes["point"] == 380 + 88


def test_geometry_factor_scales_stress_and_viscosity():
    factor = (50 / 19) ** 3
    plain = read_table(RHEOCOMPASS, interval=3, phi=0.54)
    scaled = read_table(RHEOCOMPASS, interval=3, phi=0.54, geometry_factor="(50/19)^3")
    # real = factor x reported: the same products up to one rounding of the factor itself
    np.testing.assert_allclose(scaled["sigma"].values, factor * plain["sigma"].values, rtol=4e-16)
    np.testing.assert_allclose(scaled["eta"].values, factor * plain["eta"].values, rtol=4e-16)
    np.testing.assert_array_equal(scaled["shear_rate"].values, plain["shear_rate"].values)
    assert scaled.attrs["geometry_factor"] == pytest.approx(factor, rel=1e-15)
    assert scaled["sigma"].attrs["geometry_factor"] == scaled.attrs["geometry_factor"]
    assert "geometry_factor" not in plain.attrs
    for bad in ("-2", "zero", 0.0, "1/0"):
        with pytest.raises(ValueError, match="geometry_factor"):
            read_table(RHEOCOMPASS, interval=3, phi=0.54, geometry_factor=bad)
    with pytest.raises(DataFileError, match="geometry factor cannot apply"):
        read_table(REDUCED, geometry_factor=2.0)


def test_cli_multi_interval_export(tmp_path, capsys):
    out = tmp_path / "all.nc"
    assert main(["import", "table", str(RHEOCOMPASS), "--phi", "0.50,0.52,0.54,0.56", "-o", str(out)]) == 0
    assert read_dataset(out, kind="flow_curves").sizes["point"] == 945
    capsys.readouterr()
    one = tmp_path / "one.nc"
    assert main(["import", "table", str(RHEOCOMPASS), "--interval", "4", "--phi", "0.56",
                 "--geometry-factor", "(50/19)^3", "-o", str(one)]) == 0
    back = read_dataset(one, kind="flow_curves")
    assert back.sizes["point"] == 380 and back.attrs["geometry_factor"] == pytest.approx((50 / 19) ** 3, rel=1e-15)
    capsys.readouterr()
    code = main(["import", "table", str(RHEOCOMPASS), "--phi", "0.5", "-o", str(tmp_path / "x.nc")])
    err = capsys.readouterr().err
    assert code == 2 and "holds 4 tables" in err and "Traceback" not in err
    assert not (tmp_path / "x.nc").exists()


def test_trios_steps_named_and_chosen():
    with pytest.raises(DataFileError) as err:
        read_table(TRIOS, phi=0.44)
    assert "1: Peak hold - 1, header at line 18, 5 rows; 2: Flow ramp - 2" in str(err.value)
    ds = read_table(TRIOS, interval=[2, 3], phi=[0.44, 0.45])
    # Independent reading: the rows of numbers after each "Flow ramp" step's units row.
    lines = TRIOS.read_text(encoding="utf-8").splitlines()
    expected = []
    for i, line in enumerate(lines):
        if line.startswith("Flow ramp"):
            assert lines[i + 2] == "1/s\tPa\tPa.s\ts\t°C"
            k = i + 3
            while k < len(lines) and not lines[k].startswith("["):
                expected.append([float(c) for c in lines[k].split("\t")])
                k += 1
    expected = np.array(expected)
    np.testing.assert_array_equal(ds["shear_rate"].values, expected[:, 0])
    np.testing.assert_array_equal(ds["sigma"].values, expected[:, 1])
    np.testing.assert_array_equal(ds["eta"].values, expected[:, 2])
    assert ds.attrs["origin"] == "TA Instruments TRIOS"
    np.testing.assert_array_equal(ds["phi"].values, [0.44] * 6 + [0.45] * 6)


def test_trios_variables_label_and_data_point_cells(tmp_path):
    # The layout as the TRIOS "Export to LIMS" description gives it: "Number of points", a header
    # whose first cell is the label "Variables", a units row under the names, "Data point" cells.
    path = tmp_path / "lims.txt"
    path.write_text(
        "Filename\tx.tri\nInstrument name\tDiscovery HR-2\n\n[step]\nStep name\tFlow curve (25.0 °C)\nNumber of points\t3\n"
        "Variables\tShear rate\tViscosity\tShear stress\n\t1/s\tPa·s\tPa\n"
        "Data point\t0.01\t1500.2\t15.002\nData point\t0.1\t1200.5\t120.05\nData point\t1\t900\t900\n",
        encoding="utf-8")
    ds = read_table(path, phi=0.5)
    np.testing.assert_array_equal(ds["eta"].values, [1500.2, 1200.5, 900.0])
    np.testing.assert_array_equal(ds["sigma"].values, [15.002, 120.05, 900.0])


def test_kinexus_rspace_actions_decimal_commas_and_glued_units():
    with pytest.raises(DataFileError) as err:
        read_table(KINEXUS, phi=0.3)
    assert "1: Pre Shear Initial, header at line 1, 4 rows; 2: Up table viscometry" in str(err.value)
    ds = read_table(KINEXUS, interval=2, phi=0.3)
    # Independent reading: semicolons, decimal commas, the "Up table viscometry" rows.
    lines = KINEXUS.read_text(encoding="utf-8").splitlines()
    header = lines[0].split(";")
    rows = [(i + 1, line.split(";")) for i, line in enumerate(lines) if line.startswith("Up table viscometry;")]
    value = lambda cells, name: float(cells[header.index(name)].replace(",", "."))
    assert list(ds["source"].values) == [f"{KINEXUS.name}:{line}" for line, _ in rows]
    np.testing.assert_array_equal(ds["sigma"].values, [value(c, "Shear stress(Pa)") for _, c in rows])
    np.testing.assert_array_equal(ds["eta"].values, [value(c, "Shear viscosity(Pa s)") for _, c in rows])
    np.testing.assert_array_equal(ds["shear_rate"].values, [value(c, "Shear rate(s-¹)") for _, c in rows])
    assert ds["shear_rate"].attrs["reported_units"] == "1/s"
    assert json.loads(ds.attrs["provenance"])["decimal"] == ","


def test_plain_long_csv_with_perturbation_and_axis_labels():
    ds = read_table(PLAIN, perturbation_name="acoustic_voltage", perturbation_units="V")
    expected = np.loadtxt(PLAIN, delimiter=",", skiprows=1)
    np.testing.assert_array_equal(ds["phi"].values, expected[:, 0])
    np.testing.assert_array_equal(ds["sigma"].values, expected[:, 1])
    np.testing.assert_array_equal(ds["eta"].values, expected[:, 2])
    np.testing.assert_array_equal(ds["perturbation"].values, expected[:, 3])
    assert axis_label(ds, "sigma") == "σ [Pa]" and axis_label(ds, "eta") == "η [Pa s]"
    assert axis_label(ds, "perturbation") == "acoustic_voltage [V]"
    reduced = read_table(REDUCED)
    assert axis_label(reduced, "sigma_star") == "σ*" and axis_label(reduced, "eta_r") == "η_r"
    assert axis_label(reduced, "sigma_a_star") == "σ_a*"
    with pytest.raises(KeyError, match="no variable 'sigma'"):
        axis_label(reduced, "sigma")
    with pytest.raises(ValueError, match="perturbation_units"):
        read_table(PLAIN, perturbation_name="acoustic_voltage", perturbation_units="blorps")
    intensity = read_table(PLAIN, perturbation_name="acoustic_intensity", perturbation_units="W/cm^2")
    assert axis_label(intensity, "perturbation") == "acoustic_intensity [W/cm^2]"
    same = read_table(PLAIN, perturbation_name="acoustic_intensity", units={"perturbation": "W/cm^2"})
    assert same["perturbation"].attrs["units"] == "W/cm^2"


# -- no silent garbage ---------------------------------------------------------------------------------

@pytest.mark.parametrize("text, dimension, factor", [
    ("mPa*s", "viscosity", 1e-3), ("mPa·s", "viscosity", 1e-3), ("cP", "viscosity", 1e-3), ("P", "viscosity", 0.1),
    ("kPa", "stress", 1e3), ("MPa", "stress", 1e6), ("mPa", "stress", 1e-3), ("dyn/cm^2", "stress", 0.1),
    ("1/s", "rate", 1.0), ("1/min", "rate", 1 / 60), ("s-¹", "rate", 1.0), ("V", "other", 1.0), ("W/cm^2", "other", 1.0),
])
def test_pint_units(text, dimension, factor):
    unit = parse_unit(text)
    # pint scales by decimal prefixes and defined ratios: equal to the exact factor up to a rounding or two
    assert unit.dimension == dimension and unit.factor == pytest.approx(factor, rel=1e-12)


@pytest.mark.parametrize("text", ["mpa", "MPA", "Mpa", "mpa*s", "cps"])
def test_unit_spellings_that_mean_two_things_are_refused(text):
    with pytest.raises(AmbiguousUnitError, match="ambiguous unit"):
        parse_unit(text)


def test_megapascal_is_megapascal_and_lowercase_is_refused():
    ds = read_table(DATA / "stress_in_megapascal.csv")
    np.testing.assert_allclose(ds["sigma"].values, [1.0, 2.0], rtol=1e-15)  # 1e-6 MPa and 2e-6 MPa, one rounding
    assert ds["sigma"].attrs["reported_units"] == "MPa"
    with pytest.raises(DataFileError) as err:
        read_table(DATA / "stress_unit_mpa_lowercase.csv")
    text = str(err.value)
    assert "line 1, column 'Shear Stress [mpa]'" in text and "millipascal ('mPa') or megapascal ('MPa')" in text
    assert read_table(DATA / "stress_unit_mpa_lowercase.csv", units={"stress": "mPa"})["sigma"].values[0] == pytest.approx(1e-3, rel=1e-15)


def test_angular_speed_is_not_a_shear_rate_unless_declared():
    with pytest.raises(DataFileError, match="'rad/s', an angular or rotational speed, not a shear rate"):
        read_table(DATA / "angular_rate.csv")
    ds = read_table(DATA / "angular_rate.csv", units={"shear_rate": "rad/s"})
    np.testing.assert_allclose(ds["eta"].values, [1 / 2, 2 / 3], rtol=1e-15)


def test_thousands_separators_are_refused_or_declared():
    path = DATA / "us_thousands.csv"
    with pytest.raises(DataFileError) as err:
        read_table(path)
    text = str(err.value)
    assert "line 2, cell 3: is '1,000': 1 with a decimal comma, or 1000 with a thousands separator" in text
    np.testing.assert_allclose(read_table(path, thousands=",")["eta"].values, [1.0, 1.25, 2.5], rtol=1e-15)
    np.testing.assert_allclose(read_table(path, decimal=",")["eta"].values, [1e-3, 1.25e-3, 2.5e-3], rtol=1e-15)
    quoted = DATA / "us_thousands_quoted.csv"
    with pytest.raises(DataFileError) as err:
        read_table(quoted)
    assert "line 2, column 'Viscosity [mPa s]': is '1,000', not a number; this is a thousands separator" in str(err.value)
    np.testing.assert_allclose(read_table(quoted, thousands=",")["eta"].values, [1.0, 12.5005], rtol=1e-15)
    with pytest.raises(ValueError, match="thousands="):
        read_table(quoted, thousands="x")


def test_dot_in_a_decimal_comma_file_is_refused_or_declared(tmp_path):
    path = tmp_path / "de.csv"
    path.write_text("phi;Schubspannung [Pa];Viskosität [mPa·s]\n0,5;1,5;1.000,5\n0,5;2,5;2.000\n", encoding="utf-8")
    assert "line 3, column 'Viskosität [mPa·s]': is '2.000', not a number; a '.' in a file with decimal commas" in _refusal(path)
    np.testing.assert_allclose(read_table(path, thousands=".")["eta"].values, [1.0005, 2.0], rtol=1e-15)


def test_table_cut_mid_line_drops_the_last_line_with_a_warning(tmp_path, capsys):
    path = DATA / "table_cut_mid_line.csv"
    assert not path.read_bytes().endswith(b"\n")
    with pytest.warns(TruncatedLineWarning, match="line 4 does not end with a line break"):
        ds = read_table(path)
    np.testing.assert_array_equal(ds["eta"].values, [40.5, 40.25])
    assert main(["import", "table", str(path), "-o", str(tmp_path / "cut.nc")]) == 0
    assert "warning: " in capsys.readouterr().err


def test_lammps_log_cut_inside_its_last_number_is_not_averaged_in():
    log = DATA / "log_cut_in_number.lammps"
    rows = [line.split() for line in log.read_text().splitlines()[3:]]
    assert rows[-1] == ["3000", "3.0", "2.5", "4"]  # "40.125" cut to "4", as many cells as a whole row
    with pytest.warns(TruncatedLineWarning, match="line 34, the last, does not end with a line break"):
        ds = read_lammps_logs(log, phi_variable="phi", discard=0.0)
    whole = [float(r[3]) for r in rows[:-1]]
    assert ds["eta_r"].values[0] == pytest.approx(np.mean(whole), rel=1e-12)  # a mean of 30 values, a few roundings


def test_negative_stress_is_an_error_naming_the_cell():
    with pytest.raises(DataFileError) as err:
        read_table(DATA / "negative_stress.csv")
    assert "negative_stress.csv, line 3, column 'Shear Stress [Pa]': sigma <= 0 (-2)" in str(err.value)


@pytest.mark.parametrize("option, message", [
    (["--encoding", "bogus"], "'bogus' is not a known text encoding"),
    (["--encoding", "hex"], "encoding='hex' is not a text encoding"),
    (["--delimiter", ";;"], "';;' is not one character"),
    (["--thousands", "x"], "thousands='x'"),
    (["--geometry-factor", "-3"], "geometry_factor='-3'"),
    (["--interval", "9"], "holds 1 table(s)"),
])
def test_cli_bad_table_options_get_one_line(option, message, tmp_path, capsys):
    code = main(["import", "table", str(OSP), "--perturbation-name", "osp_rate", *option, "-o", str(tmp_path / "x.nc")])
    err = capsys.readouterr().err
    assert code == 2 and message in err and "Traceback" not in err
    assert len([line for line in err.splitlines() if line.strip()]) == 1
    assert not (tmp_path / "x.nc").exists()


def test_lfdem_file_cut_inside_its_last_number(tmp_path):
    text = LFDEM.read_text()
    assert text.endswith("\n")
    cut = tmp_path / LFDEM.name
    cut.write_text(text.rstrip("\n")[:-3])  # the last row loses its line break and the end of its last number
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ShortRunWarning)  # a short fixture run; not what this test is about
        with pytest.warns(TruncatedLineWarning, match="does not end with a line break"):
            short = read_lfdem(cut, discard=0.0)
        whole = read_lfdem(LFDEM, discard=0.0)
    rows = [line for line in text.splitlines() if line.strip() and not line.startswith("#")]
    assert json.loads(short.attrs["provenance"])["runs"][str(cut)]["rows"] == len(rows) - 1
    assert json.loads(whole.attrs["provenance"])["runs"][str(LFDEM)]["rows"] == len(rows)


def test_rheocompass_export_in_a_german_locale(tmp_path):
    # The same export with decimal commas, as a German installation writes it.
    text = RHEOCOMPASS.read_bytes().decode("utf-16")
    german = tmp_path / "de.txt"
    german.write_bytes(text.replace(".", ",").encode("utf-16"))
    ds = read_table(german, interval=2, phi=0.52)
    np.testing.assert_array_equal(ds["eta"].values, read_table(RHEOCOMPASS, interval=2, phi=0.52)["eta"].values)
    assert json.loads(ds.attrs["provenance"])["decimal"] == ","


def test_rows_of_numbers_under_no_header_warn(tmp_path):
    path = tmp_path / "two.csv"
    path.write_text("phi,Shear Stress [Pa],Viscosity [Pa s]\n0.5,1,2\n0.5,2,3\n\n0.5,3,4\n0.5,4,5\n", encoding="utf-8")
    with pytest.warns(IgnoredRowsWarning, match="line 5 is a row of numbers under no header row"):
        ds = read_table(path)
    assert list(ds["source"].values) == ["two.csv:2", "two.csv:3"]


def test_joined_sets_list_differing_geometry_factors():
    a = read_table(RHEOCOMPASS, interval=1, phi=0.50, geometry_factor=2.0)
    b = read_table(RHEOCOMPASS, interval=2, phi=0.52)
    joined = concat_flow_curves([a, b])
    assert joined.attrs["geometry_factor"] == "2.0; none"
    assert joined["sigma"].attrs["geometry_factor"] == "2.0; none"


def test_the_command_line_does_not_import_pint_until_a_table_is_read():
    import subprocess
    import sys

    code = ("import sys; import scalingrheo.cli.importing, scalingrheo.importers; print('pint' in sys.modules); "
            "scalingrheo.importers.parse_unit('mPa s'); print('pint' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["False", "True"]


def test_haake_rheowin_segments_units_in_words_and_code_page():
    path = DATA / "haake_rheowin.txt"
    assert "not valid utf-8" in _refusal(path) and "encoding='cp1252'" in _refusal(path)
    assert "1: segment 1, header at line 7, 3 rows; 2: segment 2" in _refusal(path, encoding="cp1252")
    ds = read_table(path, encoding="cp1252", interval=2, phi=0.46)
    # Independent reading: cp1252, semicolons, the rows whose "Nr-Seg" cell starts with "2|".
    lines = path.read_bytes().decode("cp1252").splitlines()
    header = lines[6].split(";")
    rows = [(i + 1, line.split(";")) for i, line in enumerate(lines) if line.startswith("2|")]
    assert list(ds["source"].values) == [f"{path.name}:{line}" for line, _ in rows]
    np.testing.assert_array_equal(ds["sigma"].values, [float(c[header.index("Tau en Pa")]) for _, c in rows])
    np.testing.assert_array_equal(ds["eta"].values, [float(c[header.index("Eta en Pas")]) for _, c in rows])
    np.testing.assert_array_equal(ds["shear_rate"].values, [float(c[header.index("GP en 1/s")]) for _, c in rows])
    assert ds["eta"].attrs["reported_units"] == "Pa s" and ds.attrs["origin"] == "Thermo HAAKE"


@pytest.mark.parametrize("kind", ["table", "lammps", "lfdem"])
def test_cli_directory_given_as_a_file(kind, tmp_path, capsys):
    folder = tmp_path / "runs"
    folder.mkdir()
    code = main(["import", kind, str(folder), "--phi", "0.5", "-o", str(tmp_path / "x.nc")])
    err = capsys.readouterr().err
    assert code == 2 and "is a directory or a special file, not a data file" in err and "Traceback" not in err


def test_rheocompass_one_perturbation_level_per_interval(tmp_path):
    intervals, _ = _rheocompass_intervals()
    volts = [0.0, 10.0, 20.0, 30.0]
    ds = read_table(RHEOCOMPASS, phi=[0.52] * 4, perturbation=volts, perturbation_name="acoustic_voltage",
                    perturbation_units="V")
    expected = np.concatenate([np.full(len(rows), v) for rows, v in zip(intervals, volts)])
    np.testing.assert_array_equal(ds["perturbation"].values, expected)
    assert ds.attrs["perturbation_name"] == "acoustic_voltage" and ds["perturbation"].attrs["units"] == "V"
    prov = json.loads(ds.attrs["provenance"])
    assert [t["perturbation"] for t in prov["tables"]] == volts
    # a chosen subset: one level per table read, in the order of interval=
    two = read_table(RHEOCOMPASS, interval=[3, 1], phi=[0.54, 0.50], perturbation=[5.0, 0.0],
                     perturbation_name="acoustic_voltage", perturbation_units="V")
    assert two["perturbation"].values.tolist() == [5.0] * len(intervals[2]) + [0.0] * len(intervals[0])
    # one number is the level of every table read
    one = read_table(RHEOCOMPASS, phi=[0.5] * 4, perturbation=7.5, perturbation_name="acoustic_voltage", perturbation_units="V")
    assert set(one["perturbation"].values.tolist()) == {7.5}
    _round_trip(ds, tmp_path)


@pytest.mark.parametrize("levels, message", [
    ([0.0, 10.0, 20.0], "perturbation has 3 values for 4 table"),
    ([0.0, 10.0, -20.0, 30.0], "-20.0 is not a finite number >= 0"),
    ([0.0, 10.0, float("nan"), 30.0], "nan is not a finite number >= 0"),
    ("0,10,20,30", "expected a number, or a list with one number per table"),
])
def test_per_interval_perturbation_levels_are_checked(levels, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        read_table(RHEOCOMPASS, phi=[0.52] * 4, perturbation=levels, perturbation_name="acoustic_voltage", perturbation_units="V")
    with pytest.raises(ValueError, match="needs perturbation_name"):
        read_table(RHEOCOMPASS, phi=[0.52] * 4, perturbation=[0.0, 1.0, 2.0, 3.0])


def test_cli_per_interval_perturbation_values(tmp_path, capsys):
    out = tmp_path / "acoustic.nc"
    assert main(["import", "table", str(RHEOCOMPASS), "--phi", "0.52,0.52,0.52,0.52", "--perturbation-name",
                 "acoustic_voltage", "--perturbation-units", "V", "--perturbation-values", "0,10,20,30", "-o", str(out)]) == 0
    back = read_dataset(out, kind="flow_curves")
    assert sorted(set(back["perturbation"].values.tolist())) == [0.0, 10.0, 20.0, 30.0]
    capsys.readouterr()
    code = main(["import", "table", str(RHEOCOMPASS), "--phi", "0.52,0.52,0.52,0.52", "--perturbation-name",
                 "acoustic_voltage", "--perturbation-units", "V", "--perturbation-values", "0,10", "-o", str(tmp_path / "x.nc")])
    err = capsys.readouterr().err
    assert code == 2 and "perturbation has 2 values for 4 table(s)" in err and "Traceback" not in err
    assert len([line for line in err.splitlines() if line.strip()]) == 1
    code = main(["import", "table", str(RHEOCOMPASS), "--phi", "0.52,0.52,0.52,0.52", "--perturbation-name",
                 "acoustic_voltage", "--perturbation-units", "V", "--perturbation-values", "0,-1,2,3", "-o", str(tmp_path / "x.nc")])
    err = capsys.readouterr().err
    assert code == 2 and "--perturbation-values" in err and "Traceback" not in err
    assert not (tmp_path / "x.nc").exists()
