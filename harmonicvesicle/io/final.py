"""The final file of a run: the summary variables checked, and the tidy netCDF4/HDF5 file assembled from the
partial file's records and the summary.

The final file has zlib compression, dimensions ordered ``(realization, time, ...)``, the summary variables
added and ``complete = 1``; :meth:`RunWriter.finish` writes it under a temporary name and renames it into
place. Stage: io. Imports :mod:`harmonicvesicle.errors` and :mod:`harmonicvesicle.io.schema`.
"""

from __future__ import annotations

from pathlib import Path

import netCDF4
import numpy as np

from harmonicvesicle.errors import ParameterError
from harmonicvesicle.io.schema import COMPLEVEL, INT32_MAX, INT32_MIN, SUMMARY_DIMS, check_attr_value

__all__ = ["validate_summary", "write_final"]

_COPY_BLOCK_ELEMENTS = 1 << 21  # values copied per block when writing the final file


def _validate_summary_item(name, item, sizes, extra, nc):
    field = f"summary[{name!r}]"
    if not isinstance(name, str) or not name or name.startswith("_") or name in nc.variables \
            or name in nc.dimensions:
        raise ParameterError(field, name, "a new variable name (not an existing variable or dimension, "
                             "not starting with '_')")
    if not (isinstance(item, tuple) and len(item) == 3):
        raise ParameterError(field, type(item).__name__, "a tuple (dims, values, attrs)")
    dims, values, attrs = item
    dims = (dims,) if isinstance(dims, str) else tuple(dims)
    if any(d not in SUMMARY_DIMS for d in dims) or len(set(dims)) != len(dims):
        raise ParameterError(f"{field} dims", dims, "distinct names among " + ", ".join(SUMMARY_DIMS))
    values = np.asarray(values)
    for d, n in zip(dims, values.shape):
        if d not in sizes:
            extra.setdefault(d, n)
    shape = tuple(sizes.get(d, extra.get(d)) for d in dims)
    if values.shape != shape:
        raise ParameterError(f"{field} values", f"array of shape {values.shape}",
                             f"shape {shape} for dims {dims}")
    if values.dtype.kind == "O":
        if not all(isinstance(v, str) for v in values.ravel()):
            raise ParameterError(f"{field} values", values.dtype, "numbers, booleans or strings")
        values = values.astype(str)
    if values.dtype.kind not in "biufU":
        raise ParameterError(f"{field} values", values.dtype, "numbers, booleans or strings")
    if not isinstance(attrs, dict) or not isinstance(attrs.get("units"), str) \
            or not isinstance(attrs.get("long_name"), str):
        raise ParameterError(f"{field} attrs", attrs, "a dict with str 'units' and 'long_name'")
    checked = {}
    for key, value in attrs.items():
        if key == "_FillValue":
            raise ParameterError(f"{field} attrs", key, "attributes other than _FillValue")
        checked[key] = check_attr_value(f"{name}.{key}", value)
    return dims, values, checked


def validate_summary(summary, *, nc, n_realizations: int, n_segments: int, q_obs: int) -> dict:
    """Check the summary ``{name: (dims, values, attrs)}`` against the partial file ``nc``; returns it with
    dims as tuples, values as arrays and attribute values as they are stored."""
    if not isinstance(summary, dict):
        raise ParameterError("summary", type(summary).__name__, "a dict name -> (dims, values, attrs)")
    sizes = {"realization": n_realizations, "segment": n_segments, "q": q_obs + 1}
    extra = {}            # summary-only dimensions (snapshot, phi, ...): sized by the first variable using them
    out = {}
    for name, item in summary.items():
        out[name] = _validate_summary_item(name, item, sizes, extra, nc)
    return out


def _kept_variables(src, drop):
    kept = [v for n, v in src.variables.items() if n not in drop]
    used = {d for v in kept for d in v.dimensions}
    if "mode" in used and not any("mode" in v.dimensions and v.dimensions[:1] == ("time",) for v in kept):
        used.discard("mode")       # only the mode labels are left: drop them with the modes
        kept = [v for v in kept if "mode" not in v.dimensions]
    return {v.name for v in kept}, used


def _copy_variable(src, dst, var, n_rec):
    compress = dict(zlib=True, complevel=COMPLEVEL, shuffle=True)
    dims = var.dimensions
    record = dims[:1] == ("time",)
    out_dims = ("realization", "time") + dims[2:] if record and len(dims) >= 2 else dims
    attrs = {a: var.getncattr(a) for a in var.ncattrs()}
    fill = attrs.pop("_FillValue", None)
    big = record and len(dims) >= 2
    ov = dst.createVariable(var.name, var.dtype, out_dims, fill_value=fill, **(compress if big else {}))
    for key, value in attrs.items():
        ov.setncattr(key, value)
    if not record:
        ov[...] = var[...]
        return
    per_record = int(np.prod([len(src.dimensions[d]) for d in dims[1:]], dtype=np.int64)) or 1
    block = max(1, _COPY_BLOCK_ELEMENTS // per_record)
    for t0 in range(0, n_rec, block):
        t1 = min(n_rec, t0 + block)
        data = np.asarray(var[t0:t1])
        if len(dims) == 1:
            ov[t0:t1] = data
        else:
            ov[:, t0:t1, ...] = np.swapaxes(data, 0, 1)


def _write_summary_variable(dst, name, dims, values, attrs):
    if values.dtype.kind == "U":
        ov = dst.createVariable(name, str, dims)
        ov[...] = values.astype(object)
    else:
        if values.dtype.kind == "b":
            values = values.astype(np.int8)
            attrs = {**attrs}
            attrs.setdefault("flag_values", np.array([0, 1], dtype=np.int8))
            attrs.setdefault("flag_meanings", "false true")
        elif values.dtype.kind in "iu":
            values = values.astype(np.int32 if values.size == 0 or (
                values.min() >= INT32_MIN and values.max() <= INT32_MAX) else np.int64)
        ov = dst.createVariable(name, values.dtype, dims)
        ov[...] = values
    for key, value in attrs.items():
        ov.setncattr(key, value)


def write_final(src: netCDF4.Dataset, tmp: Path, summary: dict, drop: tuple, *, n_rec: int,
                n_realizations: int) -> None:
    """Write the final file ``tmp`` from the partial file ``src`` (its first ``n_rec`` records, less the
    variables in ``drop``) and the checked ``summary``."""
    src.set_auto_mask(False)
    dst = netCDF4.Dataset(tmp, "w", format="NETCDF4", clobber=False)
    try:
        dst.set_fill_off()
        for name in src.ncattrs():
            dst.setncattr(name, src.getncattr(name))
        dst.setncattr("complete", np.int32(1))
        dst.setncattr("status", f"complete: {n_rec} records of {n_realizations} realisations")
        kept_names, used = _kept_variables(src, drop)
        for dim in ("realization", "time", "q", "mode", "segment"):
            if dim in src.dimensions and dim in used:
                dst.createDimension(dim, n_rec if dim == "time" else len(src.dimensions[dim]))
        for name, (dims, values, _) in summary.items():
            for d, n in zip(dims, values.shape):
                if d not in dst.dimensions:
                    dst.createDimension(d, n)
        for name, var in src.variables.items():
            if name in kept_names:
                _copy_variable(src, dst, var, n_rec)
        for name, (dims, values, attrs) in summary.items():
            _write_summary_variable(dst, name, dims, values, attrs)
        dst.sync()
    finally:
        dst.close()
