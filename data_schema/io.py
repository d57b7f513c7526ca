"""netCDF input and output for the three dataset kinds, through h5netcdf, with atomic writes."""

from __future__ import annotations

import errno
import hashlib
import os
import secrets
from pathlib import Path

import xarray as xr

from data_schema.collapse_result import COLLAPSE_RESULT
from data_schema.flow_curves import FLOW_CURVES
from data_schema.run import RUN
from data_schema.spec import DatasetSchema

ENGINE = "h5netcdf"
SCHEMAS: dict[str, DatasetSchema] = {s.name: s for s in (RUN, FLOW_CURVES, COLLAPSE_RESULT)}


def schema_of(ds: xr.Dataset) -> DatasetSchema:
    """The schema a dataset says it follows (its ``schema`` attribute)."""
    name = ds.attrs.get("schema")
    if name not in SCHEMAS:
        raise ValueError(f"dataset has schema attribute {name!r}; expected one of {sorted(SCHEMAS)}")
    return SCHEMAS[name]


def atomic_write_bytes(path: str | os.PathLike, data: bytes | memoryview) -> Path:
    """Write ``data`` to ``path`` atomically: readers see the old file or the whole new one, never half.

    The bytes go to a temporary file beside ``path`` (``.NAME.<pid>.<random>.tmp``), which is
    flushed to disk, closed and renamed over ``path``; any error on the way (a full disk, an
    interrupt) removes the temporary and leaves ``path`` as it was. The file is created with mode
    0666 less the user's umask, as ``open()`` would make it (0644 under umask 022).

    Parameters
    ----------
    path : path-like
        Destination; its directory is created if needed.
    data : bytes or memoryview

    Returns
    -------
    pathlib.Path
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.parent / f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp"
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def file_sha256(path: str | os.PathLike) -> str:
    """The sha256 of a file's content in hex: how a sweep records, and later checks, the run.nc it wrote."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def write_dataset(ds: xr.Dataset, path: str | os.PathLike, *, validate: bool = True) -> Path:
    """Validate ``ds`` against its schema and write it to netCDF atomically.

    The netCDF (HDF5) file is built in memory and closed before anything touches the disk; its
    bytes are then written by :func:`atomic_write_bytes`. So a failed write (a full disk) never
    leaves a half-open HDF5 file behind to be finalised later, and readers see either the old
    file or the complete new one.

    Parameters
    ----------
    ds : xarray.Dataset
        A run, flow-curve set or collapse result (its ``schema`` attribute says which).
    path : path-like
        Destination (``.nc``).
    validate : bool
        Check the schema before writing (default True).

    Returns
    -------
    pathlib.Path
    """
    if validate:
        schema_of(ds).validate(ds)
    return atomic_write_bytes(path, ds.to_netcdf(engine=ENGINE, invalid_netcdf=False))


class NotNetCDFError(ValueError):
    """A file to read is not netCDF/HDF5, or is truncated: the message names the file on one line."""


def read_dataset(path: str | os.PathLike, kind: str | None = None, *, validate: bool = True) -> xr.Dataset:
    """Read a dataset written by :func:`write_dataset` into memory and validate it.

    A missing path raises FileNotFoundError, a directory IsADirectoryError, a file that is not
    netCDF (empty, truncated, text, another format) :class:`NotNetCDFError` with one line.

    Parameters
    ----------
    path : path-like
        A netCDF file.
    kind : {"run", "flow_curves", "collapse_result"}, optional
        Expected kind; a file of another kind raises ValueError.
    validate : bool
        Check the schema after reading (default True).
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no such file: {path}")
    if path.is_dir():
        raise IsADirectoryError(errno.EISDIR, "is a directory, not a netCDF file", str(path))
    try:
        with xr.open_dataset(path, engine=ENGINE) as opened:
            ds = opened.load()
    except OSError as err:
        if err.errno in (errno.EACCES, errno.EPERM):
            raise PermissionError(errno.EACCES, "permission denied", str(path)) from None
        # h5py's message for a truncated file or one of another format runs to tens of lines
        raise NotNetCDFError(f"{path} is not a readable netCDF file (truncated or another format)") from None
    if kind is not None and ds.attrs.get("schema") != kind:
        raise ValueError(f"{path} holds a {ds.attrs.get('schema')!r} dataset, expected {kind!r}")
    if validate:
        schema_of(ds).validate(ds)
    return ds
