"""HDF5 files of simulation results (h5py), written atomically; see docs/file-format.md.

:func:`write_result` writes to a temporary file beside the target and renames it into
place only when complete, so a failed or interrupted run never leaves a file at the output
path. Coordinates are HDF5 dimension scales, so ``xarray.open_dataset(path,
engine="h5netcdf")`` shows named dimensions. :func:`read_result` reads a file back into a
:class:`~scatterlib.tally.Result`.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from pathlib import Path

import h5py
import numpy as np

from scatterlib.errors import ScatterlibError
from scatterlib.grid import ORDER_AXIS, Axis
from scatterlib.tally import Result, Tally

FORMAT = "scatterlib-simulation"
FORMAT_VERSION = 1


def check_writable(path: str | Path) -> Path:
    """Fail early, before any work, when the output cannot be created."""
    p = Path(path)
    parent = p.parent if str(p.parent) else Path(".")
    if p.is_dir():
        raise ScatterlibError(f"output {p} is a directory")
    if not parent.is_dir():
        raise ScatterlibError(f"cannot write {p}: directory {parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise ScatterlibError(f"cannot write {p}: directory {parent} is not writable")
    if p.exists() and not os.access(p, os.W_OK):
        raise ScatterlibError(f"cannot write {p}: file is not writable")
    return p


@contextlib.contextmanager
def atomic_h5(path: str | Path):
    """Yield an open h5py.File on a temporary path; rename onto ``path`` on success only."""
    p = check_writable(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent or ".")
    os.close(fd)
    try:
        with h5py.File(tmp, "w") as f:
            yield f
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the usual permissions
        os.replace(tmp, p)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


@contextlib.contextmanager
def atomic_dir(path: str | Path):
    """Yield a new hidden folder beside ``path``; on success it replaces ``path`` (a folder
    there is removed first), on failure or interrupt it is removed: no half-written folder.

    Raises:
        ScatterlibError: the folder's parent cannot be created or written.
    """
    final = os.path.abspath(str(path))
    parent = os.path.dirname(final)
    try:
        os.makedirs(parent, exist_ok=True)
        tmp = tempfile.mkdtemp(prefix=f".{os.path.basename(final)}.tmp", dir=parent)
    except OSError as exc:
        raise ScatterlibError(f"cannot write {path}: {exc.strerror}") from None
    try:
        yield tmp
        os.chmod(tmp, 0o755)  # mkdtemp makes 0700
        if os.path.isdir(final):
            shutil.rmtree(final)
        os.replace(tmp, final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _scale(f: h5py.File, axis: Axis) -> None:
    if axis.name == ORDER_AXIS:  # a count (scattering order 1, ..., K): integers, no edges
        scales = ((axis.name, np.rint(axis.centres).astype(np.int64), axis.long_name),)
    else:
        scales = ((axis.name, axis.centres, f"{axis.long_name} (bin centre)"),
                  (f"{axis.name}_edges", axis.edges, f"{axis.long_name} (bin edges)"))
    for name, values, long_name in scales:
        ds = f.create_dataset(name, data=values)
        ds.make_scale(name)
        ds.attrs["units"] = axis.units
        ds.attrs["long_name"] = long_name
        for k, v in axis.attrs.items():
            ds.attrs[k] = v


def write_result(path: str | Path, result: Result) -> Path:
    """Write ``result`` to ``path`` atomically and return the path."""
    bad = [name for name, t in result.tallies.items()
           if not (np.all(np.isfinite(t.values)) and np.all(np.isfinite(t.errors)))]
    if bad:
        raise ScatterlibError(f"non-finite values in tally {bad[0]}; nothing written")
    with atomic_h5(path) as f:
        f.attrs["format"] = FORMAT
        f.attrs["format_version"] = FORMAT_VERSION
        for k, v in result.attrs.items():
            f.attrs[k] = int(v) if isinstance(v, bool) else v
        for axis in result.axes.values():
            _scale(f, axis)
        for name, t in result.tallies.items():
            for suffix, data, what in (("", t.values, t.long_name),
                                       ("_err", t.errors, f"standard error of {name}")):
                ds = f.create_dataset(name + suffix, data=data, compression="gzip",
                                      compression_opts=1, shuffle=True)
                for i, dim in enumerate(t.dims):
                    ds.dims[i].attach_scale(f[dim])
                ds.attrs["units"] = t.units
                ds.attrs["long_name"] = what
    return Path(path)


def _decode(v):
    if isinstance(v, bytes):
        return v.decode()
    if isinstance(v, np.generic):
        return v.item()
    return v


def _extra_attrs(ds) -> dict:
    """A scale's attributes beyond units and long_name (and HDF5's own bookkeeping)."""
    skip = {"units", "long_name", "CLASS", "NAME", "REFERENCE_LIST", "DIMENSION_LIST"}
    return {k: _decode(v) for k, v in ds.attrs.items() if k not in skip}


def read_result(path: str | Path) -> Result:
    """Read a simulation file; a one-line ScatterlibError for anything else.

    Raises:
        ScatterlibError: the file is missing, not HDF5, not a scatterlib simulation file, or
            incomplete (an axis without its edges, a tally without its error, units,
            long name or dimension scales, or of a shape that does not match its axes).
    """
    p = Path(path)
    if not p.is_file():
        raise ScatterlibError(f"no such file: {p}")
    try:
        f = h5py.File(p, "r")
    except OSError:
        raise ScatterlibError(f"{p} is not an HDF5 file") from None
    with f:
        if _decode(f.attrs.get("format")) != FORMAT:
            raise ScatterlibError(f"{p} is not a scatterlib simulation file")

        def incomplete(what):
            return ScatterlibError(f"{p} is an incomplete scatterlib simulation file: {what}")

        attrs = {k: _decode(v) for k, v in f.attrs.items()}
        axis_names = [n for n in ("rho", "z", "theta", "phi", "r") if n in f]
        axes = {}
        for n in axis_names:
            if f"{n}_edges" not in f:
                raise incomplete(f"no {n}_edges")
            missing = [k for k in ("units", "long_name") if k not in f[n].attrs]
            if missing:
                raise incomplete(f"coordinate {n} has no {missing[0]}")
            axes[n] = Axis(n, f[f"{n}_edges"][()], _decode(f[n].attrs["units"]),
                           _decode(f[n].attrs["long_name"]).replace(" (bin centre)", ""),
                           _extra_attrs(f[n]))
        if ORDER_AXIS in f:
            k = len(f[ORDER_AXIS])
            axes[ORDER_AXIS] = Axis(ORDER_AXIS, np.arange(k + 1) + 0.5,
                                    _decode(f[ORDER_AXIS].attrs["units"]),
                                    _decode(f[ORDER_AXIS].attrs["long_name"]),
                                    _extra_attrs(f[ORDER_AXIS]))
        tallies = {}
        for name, ds in f.items():
            if name in axes or name.endswith("_edges") or name.endswith("_err"):
                continue
            if name + "_err" not in f:
                raise incomplete(f"data set {name} has no {name}_err")
            missing = [k for k in ("units", "long_name") if k not in ds.attrs]
            if missing:
                raise incomplete(f"data set {name} has no {missing[0]}")
            if any(len(ds.dims[i]) == 0 for i in range(ds.ndim)):
                raise incomplete(f"data set {name} has a dimension without a coordinate")
            dims = tuple(ds.dims[i][0].name.lstrip("/") for i in range(ds.ndim))
            shape = tuple(axes[d].size if d in axes else -1 for d in dims)
            err = f[name + "_err"]
            if shape != ds.shape or err.shape != ds.shape:
                raise incomplete(f"data set {name} has shape {ds.shape} (error {err.shape}), "
                                 f"its coordinates {dims} have {shape}")
            tallies[name] = Tally(ds[()], err[()], dims,
                                  _decode(ds.attrs["units"]), _decode(ds.attrs["long_name"]))
    return Result(tallies=tallies, axes=axes, attrs=attrs)
