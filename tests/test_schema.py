"""The three dataset schemas: building, validation messages, round trips and atomic writes."""

from __future__ import annotations

import os

import numpy as np
import pytest
import xarray as xr

from data_schema import (COLLAPSE_RESULT, FLOW_CURVES, RUN, SCHEMAS, SchemaError, perturbation_label, read_dataset,
                         write_dataset)
from data_schema.flow_curves import axis_label
from data_schema import io as schema_io


@pytest.mark.parametrize("fixture", ["flow_curves", "run_dataset", "collapse_result"])
def test_round_trip_is_exact(fixture, request, tmp_path):
    ds = request.getfixturevalue(fixture)
    path = write_dataset(ds, tmp_path / "data.nc")
    back = read_dataset(path, kind=ds.attrs["schema"])
    assert set(back.variables) == set(ds.variables)
    for name, var in ds.variables.items():
        if var.dtype.kind in "fiub":
            np.testing.assert_array_equal(back[name].values, var.values, err_msg=name)
        else:
            assert list(back[name].values.astype(str)) == list(var.values.astype(str)), name
        assert back[name].attrs.get("units") == var.attrs.get("units"), name
        assert back[name].attrs["long_name"] == var.attrs["long_name"], name
    for key, value in ds.attrs.items():
        assert back.attrs[key] == value, key
    for name, var in ds.variables.items():
        if var.dtype.kind == "b":
            assert back[name].dtype.kind == "b", f"{name} came back as {back[name].dtype}"


def test_cf_attributes_come_from_the_schema(flow_curves):
    assert flow_curves["phi"].attrs == {"long_name": "solid volume fraction", "units": "1"}
    assert flow_curves.attrs["schema"] == "flow_curves"


def test_every_problem_is_listed_at_once():
    with pytest.raises(SchemaError) as info:
        FLOW_CURVES.build(
            {"phi": [0.5, 1.2], "sigma_star": [0.1, -1.0], "eta_r": [np.nan, 3.0], "valid": [True, True], "source": ["a", "b"]},
            {"origin": "tests"},
        )
    text = str(info.value)
    assert "4 problem(s)" in text
    assert "phi: has 1 value(s) out of range, the largest 1.2 (expected 0 < phi < 1)" in text
    assert "sigma_star: has 1 value(s) out of range, the smallest -1" in text
    assert "eta_r: has 1 NaN value(s), the first at index 0" in text
    assert "attribute 'created': is missing" in text
    assert {p.where for p in info.value.problems} == {"phi", "sigma_star", "eta_r", "attribute 'created'"}


def test_alternative_variables_need_exactly_one():
    base = {"phi": [0.5], "eta_r": [3.0], "valid": [True], "source": ["a"]}
    attrs = {"origin": "t", "created": "now"}
    with pytest.raises(SchemaError, match="sigma_star / sigma: 0 of these are present"):
        FLOW_CURVES.build(base, attrs)
    with pytest.raises(SchemaError, match="sigma_star / sigma: 2 of these are present"):
        FLOW_CURVES.build({**base, "sigma_star": [1.0], "sigma": [1.0]}, attrs)
    ds = FLOW_CURVES.build({**base, "sigma": [3.0]}, attrs)
    assert ds["sigma"].attrs["units"] == "Pa"


def test_masked_points_may_hold_meaningless_values(flow_curves):
    assert float(flow_curves["eta_r"][-1]) == -3.0
    flipped = flow_curves.copy(deep=True)
    flipped["valid"][:] = True
    with pytest.raises(SchemaError, match="eta_r: has 1 value"):
        FLOW_CURVES.validate(flipped)


def test_named_perturbation_needs_units_and_a_name():
    data = {"phi": [0.5], "sigma": [3.0], "eta": [1.0], "perturbation": [2.0], "valid": [True], "source": ["a"]}
    with pytest.raises(SchemaError) as info:
        FLOW_CURVES.build(data, {"origin": "t", "created": "now"})
    assert "perturbation: has no 'units' attribute" in str(info.value)
    ds = FLOW_CURVES.build(data, {"origin": "t", "created": "now", "perturbation_name": "osp_rate"},
                           variable_attrs={"perturbation": {"units": "1/s"}})
    assert ds["perturbation"].attrs["units"] == "1/s"
    no_name = ds.copy()
    no_name.attrs.pop("perturbation_name")
    with pytest.raises(SchemaError, match="perturbation_name"):
        FLOW_CURVES.validate(no_name)


def test_perturbation_label_names_the_perturbation_as_the_set_does(flow_curves):
    data = {"phi": [0.5], "sigma": [3.0], "eta": [1.0], "perturbation": [2.0], "valid": [True], "source": ["a"]}
    named = FLOW_CURVES.build(data, {"origin": "t", "created": "now", "perturbation_name": "acoustic_voltage"},
                              variable_attrs={"perturbation": {"units": "V"}})
    assert perturbation_label(named) == "acoustic_voltage"
    assert axis_label(named, "perturbation") == "acoustic_voltage [V]"      # the axis label says the same
    # a dataset with the variable but not its name (as a collapse result keeps it): the generic word
    unnamed = named.copy()
    unnamed.attrs.pop("perturbation_name")
    assert perturbation_label(unnamed) == "perturbation" and axis_label(unnamed, "perturbation") == "perturbation [V]"
    assert "sigma_a_star" in flow_curves and perturbation_label(flow_curves) == "sigma_a*"
    passive = flow_curves.drop_vars("sigma_a_star")
    assert perturbation_label(passive) is None and perturbation_label(passive, default="sigma_a*") == "sigma_a*"


def test_wrong_units_dims_and_dtype_are_named(flow_curves):
    bad = flow_curves.copy(deep=True)
    bad["phi"].attrs["units"] = "%"
    bad["source"] = ("point", np.arange(5.0))
    with pytest.raises(SchemaError) as info:
        FLOW_CURVES.validate(bad)
    text = str(info.value)
    assert "phi: has units '%' (expected '1')" in text
    assert "source: has dtype float64 (expected str)" in text


def test_unknown_variable_and_wrong_shape_are_refused():
    with pytest.raises(SchemaError) as info:
        FLOW_CURVES.build({"phi": [[0.5]], "viscosity": [1.0]}, {})
    text = str(info.value)
    assert "viscosity: is not a variable of this schema" in text
    assert "phi: has 2 dimension(s)" in text


def test_run_attributes_are_checked(run_dataset):
    bad = run_dataset.copy()
    bad.attrs.pop("seed")
    bad.attrs["phi"] = 1.5
    bad.attrs["integrator"] = 3
    with pytest.raises(SchemaError) as info:
        RUN.validate(bad)
    text = str(info.value)
    assert "attribute 'seed': is missing" in text
    assert "attribute 'phi': is 1.5 (expected <= 1)" in text
    assert "attribute 'integrator': is int 3 (expected a string)" in text


def test_run_consistency_checks(run_dataset):
    bad = run_dataset.copy(deep=True)
    bad["strain"] = ("time", bad["strain"].values[::-1].copy(), bad["strain"].attrs)
    with pytest.raises(SchemaError, match="strain: decreases"):
        RUN.validate(bad)
    bad = run_dataset.copy(deep=True)
    bad["bond_j"][0] = 7
    with pytest.raises(SchemaError, match="bond_j: has index 7"):
        RUN.validate(bad)


def test_collapse_result_correlation_must_be_symmetric(collapse_result):
    bad = collapse_result.copy(deep=True)
    bad["correlation"][0, 1] = 0.9
    with pytest.raises(SchemaError, match="correlation: is not symmetric"):
        COLLAPSE_RESULT.validate(bad)


def test_reading_checks_the_kind(flow_curves, tmp_path):
    path = write_dataset(flow_curves, tmp_path / "f.nc")
    with pytest.raises(ValueError, match="holds a 'flow_curves' dataset, expected 'run'"):
        read_dataset(path, kind="run")
    with pytest.raises(FileNotFoundError, match="no such file"):
        read_dataset(tmp_path / "missing.nc")


def test_invalid_dataset_is_not_written(flow_curves, tmp_path):
    bad = flow_curves.copy(deep=True)
    bad["phi"][0] = 2.0
    with pytest.raises(SchemaError):
        write_dataset(bad, tmp_path / "f.nc")
    assert list(tmp_path.iterdir()) == []


def test_failed_write_keeps_the_old_file(flow_curves, tmp_path, monkeypatch):
    path = write_dataset(flow_curves, tmp_path / "f.nc")
    before = path.read_bytes()

    def crash(self, *args, **kwargs):
        if args and args[0] is not None:  # given a path: half a file, then the crash
            with open(args[0], "wb") as fh:
                fh.write(b"\x89HDF partial")
        raise OSError("disk full")  # (write_dataset builds the file in memory: no path)

    monkeypatch.setattr(xr.Dataset, "to_netcdf", crash)
    changed = flow_curves.copy(deep=True)
    changed["eta_r"][0] = 99.0
    with pytest.raises(OSError, match="disk full"):
        write_dataset(changed, path)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["f.nc"]


def test_atomic_write_bytes_replaces_whole(tmp_path):
    target = tmp_path / "sub" / "blob.bin"
    schema_io.atomic_write_bytes(target, b"one")
    schema_io.atomic_write_bytes(target, b"two")
    assert target.read_bytes() == b"two"
    assert sorted(os.listdir(target.parent)) == ["blob.bin"]


def test_describe_documents_every_variable():
    for schema in SCHEMAS.values():
        text = schema.describe()
        for name in schema.variable_names:
            assert f"`{name}`" in text


def test_absurd_viscosity_at_a_valid_point_is_refused(flow_curves):
    # eta_r = 1e15 is a jammed run's number or a unit mistake, never a flow-curve point to fit
    ds = flow_curves.copy(deep=True)
    ds["eta_r"].values[2] = 1e15
    with pytest.raises(SchemaError, match=r"eta_r: exceeds 1e\+12 at 1 valid point\(s\) \(first: point 2, 1e\+15\)"):
        FLOW_CURVES.validate(ds)
    ds["valid"].values[2] = False  # kept as a flagged point, it is allowed
    FLOW_CURVES.validate(ds)
