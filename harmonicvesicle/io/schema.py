"""The run file's schema: dimensions, variable names, units and long names, the record layout and its size,
and the checks of what a run asks the writer to store (create arguments, attribute values, arrays).

:func:`define_partial` writes the header of the partial (classic netCDF) file: every dimension, variable and
attribute, once, at creation. Stage: io. Imports :mod:`harmonicvesicle.errors` only.
"""

from __future__ import annotations

import math
import numbers

import numpy as np

from harmonicvesicle.errors import ParameterError

__all__ = ["WRITER_FORMAT_VERSION", "PARTIAL_FORMAT", "COMPLEVEL", "SUMMARY_DIMS", "SEGMENT_KEYS",
           "OPTIONAL_SEGMENT_KEYS", "RESERVED_ATTRS", "N_STATUS_FIELDS", "INT32_MIN", "INT32_MAX", "RECORD_NAMES",
           "record_bytes", "check_attr_value", "as_float_array", "validate_create", "check_extra_records",
           "define_partial"]

WRITER_FORMAT_VERSION = 2
PARTIAL_FORMAT = "NETCDF3_64BIT_OFFSET"
COMPLEVEL = 4                  # zlib level of the final (netCDF4/HDF5) file
SUMMARY_DIMS = ("realization", "segment", "q", "snapshot", "phi", "regime_class", "window", "dwell")
SEGMENT_KEYS = ("start_s", "end_s", "strain_rate_per_s", "vorticity_per_s", "S", "Lambda")
OPTIONAL_SEGMENT_KEYS = ("S", "Lambda")      # NaN where the segment has no strain
RESERVED_ATTRS = ("Conventions", "complete", "status", "r0_um", "harmonicvesicle_writer_format")
N_STATUS_FIELDS = 3
INT32_MIN, INT32_MAX = -2 ** 31, 2 ** 31 - 1

RECORD_NAMES = ("time", "theta", "A", "tension", "flow_segment", "modes")

# units (UDUNITS-2) and long names of the per-segment table
SEGMENT_META = {"start_s": ("s", "start time of the flow segment"),
                "end_s": ("s", "end time of the flow segment"),
                "strain_rate_per_s": ("s-1", "strain rate of the planar linear flow"),
                "vorticity_per_s": ("s-1", "vorticity of the planar linear flow"),
                "S": ("1", "dimensionless strain rate S of the flow segment"),
                "Lambda": ("1", "dimensionless Lambda (vorticity over strain, viscosity contrast and "
                                "excess area combined) of the flow segment")}


def record_bytes(n_realizations: int, q_obs: int, n_modes: int, write_modes: bool, n_extra: int = 0) -> int:
    """Bytes of one time record in the partial file (the final file is at most as large, uncompressed)."""
    per = 8 + 4 + n_realizations * 8 * (1 + (q_obs + 1) + 1 + (n_modes if write_modes else 0) + n_extra)
    return per + (-per) % 4


# ----------------------------------------------------------------------------------------------------------------
# checks of values


def check_attr_value(name: str, value):
    """Global attribute values: str or numbers (netCDF3 has no 64-bit integers); returns the stored value."""
    if isinstance(value, (bool, np.bool_)):
        return int(value)
    if isinstance(value, str):
        return value
    if isinstance(value, numbers.Integral):
        value = int(value)
        if not INT32_MIN <= value <= INT32_MAX:
            raise ParameterError(f"attrs[{name!r}]", value, "integers within 32 bits (netCDF3 has no 64-bit "
                                 "integers); store larger integers as a string")
        return np.int32(value)
    if isinstance(value, numbers.Real):
        return float(value)
    if isinstance(value, np.ndarray) and value.ndim == 1 and value.dtype.kind in "iuf":
        # 1-d numeric arrays (CF flag_values); integers as int32 (netCDF3 has no 64-bit integers)
        if value.dtype.kind in "iu":
            if value.size and (value.min() < INT32_MIN or value.max() > INT32_MAX):
                raise ParameterError(f"attrs[{name!r}]", value, "integers within 32 bits")
            return value.astype(np.int32)
        return value.astype(np.float64)
    raise ParameterError(f"attrs[{name!r}]", value, "a str, a number or a 1-d numeric array; store nested "
                         "parameters as a JSON string (json.dumps)")


def as_float_array(name: str, value, shape) -> np.ndarray:
    """``value`` as a float64 array of exactly ``shape`` (:class:`ParameterError` otherwise)."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ParameterError(name, type(value).__name__, f"a float array of shape {shape}") from exc
    if arr.shape != tuple(shape):
        raise ParameterError(name, f"array of shape {arr.shape}", f"shape {tuple(shape)}")
    return arr


def _validate_mode_lm(mode_lm) -> np.ndarray:
    lm = np.asarray(mode_lm)
    if lm.ndim != 2 or lm.shape[1] != 2 or lm.shape[0] < 1 or not np.issubdtype(lm.dtype, np.integer):
        raise ParameterError("mode_lm", f"array of shape {lm.shape} and dtype {lm.dtype}",
                             "an integer array of shape (n_modes >= 1, 2) holding (l, m)")
    if np.any(lm[:, 0] < 0) or np.any(np.abs(lm[:, 1]) > lm[:, 0]):
        bad = lm[(lm[:, 0] < 0) | (np.abs(lm[:, 1]) > lm[:, 0])][0]
        raise ParameterError("mode_lm", tuple(int(v) for v in bad), "l >= 0 and -l <= m <= l")
    if len({(int(a), int(b)) for a, b in lm}) != len(lm):
        raise ParameterError("mode_lm", "repeated (l, m)", "each (l, m) once")
    return lm


def _validate_segments(segments) -> np.ndarray:
    if not isinstance(segments, (list, tuple)) or len(segments) < 1:
        raise ParameterError("segments", segments, "a non-empty list of dicts with keys " + ", ".join(SEGMENT_KEYS))
    seg_table = np.empty((len(segments), len(SEGMENT_KEYS)))
    for i, seg in enumerate(segments):
        if not isinstance(seg, dict):
            raise ParameterError(f"segments[{i}]", seg, "a dict with keys " + ", ".join(SEGMENT_KEYS))
        missing = [k for k in SEGMENT_KEYS if k not in seg]
        unknown = [k for k in seg if k not in SEGMENT_KEYS]
        if missing:
            raise ParameterError(f"segments[{i}].{missing[0]}", None, "a finite number (field is missing)")
        if unknown:
            raise ParameterError(f"segments[{i}].{unknown[0]}", seg[unknown[0]],
                                 "only the keys " + ", ".join(SEGMENT_KEYS))
        for j, key in enumerate(SEGMENT_KEYS):
            value = seg[key]
            missing_ok = key in OPTIONAL_SEGMENT_KEYS and isinstance(value, float) and math.isnan(value)
            if isinstance(value, bool) or not isinstance(value, numbers.Real) or \
                    not (math.isfinite(value) or missing_ok):
                raise ParameterError(f"segments[{i}].{key}", value, "a finite number"
                                     + (" (or NaN: no strain)" if key in OPTIONAL_SEGMENT_KEYS else ""))
            seg_table[i, j] = float(value)
        if not seg_table[i, 1] > seg_table[i, 0]:
            raise ParameterError(f"segments[{i}].end_s", seg_table[i, 1], f"> start_s = {seg_table[i, 0]!r}")
    return seg_table


def _validate_attrs(attrs) -> dict:
    if not isinstance(attrs, dict):
        raise ParameterError("attrs", attrs, "a dict of str or number values")
    stored_attrs = {}
    for name, value in attrs.items():
        if not isinstance(name, str) or not name or name.startswith("_"):
            raise ParameterError("attrs", name, "attribute names are non-empty str not starting with '_'")
        if name in RESERVED_ATTRS:
            raise ParameterError(f"attrs[{name!r}]", value, "any name except " + ", ".join(RESERVED_ATTRS)
                                 + " (set by the writer)")
        stored_attrs[name] = check_attr_value(name, value)
    return stored_attrs


def validate_create(n_realizations, mode_lm, q_obs, segments, attrs, r0_um):
    """Check the arguments of :meth:`RunWriter.create`; returns (n_real, lm, q_obs, seg_table, stored_attrs,
    r0_um) as the writer stores them."""
    if not isinstance(n_realizations, numbers.Integral) or isinstance(n_realizations, bool) \
            or n_realizations < 1:
        raise ParameterError("n_realizations", n_realizations, "an integer >= 1")
    lm = _validate_mode_lm(mode_lm)
    if not isinstance(q_obs, numbers.Integral) or isinstance(q_obs, bool) or q_obs < 0:
        raise ParameterError("q_obs", q_obs, "an integer >= 0")
    seg_table = _validate_segments(segments)
    stored_attrs = _validate_attrs(attrs)
    if isinstance(r0_um, bool) or not isinstance(r0_um, numbers.Real) or not (math.isfinite(r0_um) and r0_um > 0):
        raise ParameterError("r0_um", r0_um, "a finite number > 0")
    return int(n_realizations), lm.astype(np.int32), int(q_obs), seg_table, stored_attrs, float(r0_um)


def check_extra_records(extra_records) -> tuple:
    """The further record variables ``(name, units, long_name, comment)`` as a tuple of tuples, checked."""
    extra_records = tuple(tuple(x) for x in extra_records)
    for x in extra_records:
        if len(x) != 4 or not all(isinstance(v, str) for v in x) or not x[0].isidentifier() \
                or x[0] in RECORD_NAMES:
            raise ParameterError("extra_records", x, "(name, units, long_name, comment) strings with a new "
                                 "identifier as name")
    return extra_records


# ----------------------------------------------------------------------------------------------------------------
# the header of the partial file


def _define_global_attrs(nc, attrs, r0_um):
    # global attributes: written once, never changed while the file is partial (the header must not grow)
    nc.setncattr("Conventions", "CF-1.10")
    if "title" not in attrs:
        nc.setncattr("title", "harmonicvesicle run: observables of the equatorial contour")
    nc.setncattr("complete", np.int32(0))
    nc.setncattr("status", "incomplete: run in progress or interrupted (resume it to finish the file)")
    nc.setncattr("r0_um", r0_um)
    nc.setncattr("harmonicvesicle_writer_format", np.int32(WRITER_FORMAT_VERSION))
    for name, value in attrs.items():
        nc.setncattr(name, value)


def _variable_maker(nc):
    def var(name, dtype, dims, units, long_name, fill=None, **more):
        v = nc.createVariable(name, dtype, dims, fill_value=fill)
        v.setncattr("units", units)
        v.setncattr("long_name", long_name)
        for key, value in more.items():
            v.setncattr(key, value)
        return v
    return var


def _define_coordinates(var, *, n_real, lm, q_obs, write_modes, seg_table):
    n_modes = lm.shape[0]
    n_seg = seg_table.shape[0]
    nan = np.float64(np.nan)
    # elapsed time, no reference date: CF's standard_name "time" and axis "T" would ask for "s since <date>"
    # units (which readers decode to dates), so the coordinate has neither
    var("time", "f8", ("time",), "s", "time since the start of the run")
    var("realization", "i4", ("realization",), "1", "index of the realisation in the ensemble")[:] = \
        np.arange(n_real, dtype=np.int32)
    var("q", "i4", ("q",), "1", "azimuthal wavenumber of the equatorial contour")[:] = \
        np.arange(q_obs + 1, dtype=np.int32)
    var("segment", "i4", ("segment",), "1", "index of the flow segment")[:] = np.arange(n_seg, dtype=np.int32)
    for j, key in enumerate(SEGMENT_KEYS):
        units, long_name = SEGMENT_META[key]
        v = var(f"segment_{key}", "f8", ("segment",), units, long_name, fill=nan)
        if key in OPTIONAL_SEGMENT_KEYS:
            v.setncattr("comment", "missing (NaN) for a segment without strain")
        v[:] = seg_table[:, j]
    if write_modes:
        var("mode", "i4", ("mode",), "1", "index of the spherical-harmonic mode")[:] = \
            np.arange(n_modes, dtype=np.int32)
        var("mode_l", "i4", ("mode",), "1", "spherical-harmonic degree l of the mode")[:] = lm[:, 0]
        var("mode_m", "i4", ("mode",), "1", "spherical-harmonic order m of the real mode")[:] = lm[:, 1]


def _define_records(var, *, write_modes, r0_um, extra_records):
    nan = np.float64(np.nan)
    # record variables (netCDF3: the unlimited dimension comes first; the final file is (realization, time, ...))
    var("theta", "f8", ("time", "realization"), "rad",
        "inclination of the equatorial contour's inertia ellipse from the flow direction", fill=nan,
        valid_range=np.array([-np.pi / 2, np.pi / 2]))
    a_comment = ("modulus of the q-th Fourier coefficient of the contour radius measured from the centroid "
                 "of its area")
    var("A", "f8", ("time", "realization", "q"), "um",
        "Fourier amplitude A_q of the equatorial contour", fill=nan, comment=a_comment)
    var("tension", "f8", ("time", "realization"), "1",
        "dimensionless membrane tension sigma r0^2 / kappa", fill=nan)
    var("flow_segment", "i4", ("time",), "1", "index of the flow segment in force at the record",
        comment="index into the segment dimension")
    if write_modes:
        var("modes", "f8", ("time", "realization", "mode"), "1", "real spherical-harmonic shape amplitude u_lm",
            fill=nan, coordinates="mode_l mode_m", comment=f"in units of r0 = {r0_um!r} um")
    for name, units, long_name, comment in extra_records:
        var(name, "f8", ("time", "realization"), units, long_name, fill=nan, comment=comment)


def define_partial(nc, *, n_real, lm, q_obs, write_modes, seg_table, attrs, r0_um, extra_records=()):
    """Write the header of a new partial file: global attributes, dimensions, coordinates and record variables."""
    n_modes = lm.shape[0]
    n_seg = seg_table.shape[0]
    nc.set_fill_on()
    _define_global_attrs(nc, attrs, r0_um)

    nc.createDimension("time", None)
    nc.createDimension("realization", n_real)
    nc.createDimension("q", q_obs + 1)
    if write_modes:
        nc.createDimension("mode", n_modes)
    nc.createDimension("segment", n_seg)

    var = _variable_maker(nc)
    _define_coordinates(var, n_real=n_real, lm=lm, q_obs=q_obs, write_modes=write_modes, seg_table=seg_table)
    _define_records(var, write_modes=write_modes, r0_um=r0_um, extra_records=extra_records)


# ----------------------------------------------------------------------------------------------------------------
# the record layout of a classic netCDF file, read from its header


def record_layout(path) -> tuple[int, int]:
    """(offset of the first record, bytes per record) of a classic (CDF-1) or 64-bit-offset (CDF-2) netCDF file,
    from its header: the smallest ``begin`` of the record variables and the sum of their ``vsize`` (a lone
    record variable is not padded). The library may place the record section anywhere after the header and
    the fixed-size variables, so the writer reads it rather than assuming the file's length."""
    import struct

    with open(path, "rb") as fh:
        data = fh.read()
    if data[:3] != b"CDF" or data[3] not in (1, 2):
        raise ValueError(f"{path}: not a classic netCDF file")
    offset_size = 4 if data[3] == 1 else 8
    pos = 8

    def u32():
        nonlocal pos
        (v,) = struct.unpack(">I", data[pos:pos + 4])
        pos += 4
        return v

    def name():
        nonlocal pos
        n = u32()
        pos += n + (-n) % 4

    sizes = {1: 1, 2: 1, 3: 2, 4: 4, 5: 4, 6: 8, 7: 1, 8: 2, 9: 4, 10: 8, 11: 8}

    def attributes():
        nonlocal pos
        u32()
        for _ in range(u32()):
            name()
            t, n = u32(), u32()
            b = n * sizes[t]
            pos += b + (-b) % 4

    u32()
    dims = []
    for _ in range(u32()):
        name()
        dims.append(u32())
    attributes()
    u32()
    begins, vsizes = [], []
    for _ in range(u32()):
        name()
        ids = [u32() for _ in range(u32())]
        attributes()
        u32()
        vsize = u32()
        (begin,) = struct.unpack(">I" if offset_size == 4 else ">Q", data[pos:pos + offset_size])
        pos += offset_size
        if ids and dims[ids[0]] == 0:            # the unlimited dimension: a record variable
            begins.append(begin)
            vsizes.append(vsize)
    if not begins:
        raise ValueError(f"{path}: no record variable")
    return min(begins), sum(vsizes)
