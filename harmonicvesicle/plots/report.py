"""Report of a finished run: figures as in the experiments and a short text summary.

Stage: report (reads the netCDF file the run wrote; knows nothing of the integrator).

The input is checked first (:func:`check_run_file`): a sweep file, a scene or sweep TOML, a partial
(interrupted) run, a corrupt file or a netCDF file without the run variables is refused with a
one-line :class:`~harmonicvesicle.errors.ParameterError` before any folder is made.

Figures (PNG, in the output directory):

* ``timeline.png``: theta(t) and A_2, A_3, A_4 (t) of realisation 0, flow segments shaded and labelled
  with their regime by the experiments' rule;
* ``spectra.png``: per segment (one column each), two rows that each compare one quantity, one series
  per regime present among the realisations (the realisations of one regime averaged together, never
  pooled across regimes; the legend gives the regime and the number of realisations):

  - top, the second moment ``<|r_q|^2>`` of the complex contour harmonic about the centroid: the
    simulated ``<A_q^2>`` (A_q = |r_q|, computed here from the records ``A`` over the segment's
    analysis window, :func:`mean_square_amplitude`) beside the thermal prediction eps(q) with the
    regime's mean tension (``ensemble_eps_thermal``) and the exact projection of the truncation's
    thermal 3D spectrum (``ensemble_eps_projected``; both are <|r_q|^2> of fluctuations about a sphere,
    whose mean is 0), the steady part ``<A_q>^2`` and, when the file holds the modes, the projection
    of the simulated 3D second moments (:func:`projected_mean_square`, the same quantity as <A_q^2>
    computed from the modes instead of the contours);
  - bottom, fluctuations about the mean: the experiments' fluctuation spectrum
    ``<(A_q - <A_q>)^2>`` (var |r_q|, ``ensemble_A_fluctuation``) and the projection of the simulated 3D
    mode variances (``ensemble_eps_projected_simulated``, var r_q = <|r_q - <r_q>|^2> with the modes
    taken independent). var |r_q| <= var r_q; the difference is the fluctuation of the phase of r_q
    (for q = 2 the orientation of the vesicle), large where the mean amplitude is large (A_2 in TT);
* ``contours.png``: equatorial contours of realisation 0 at the snapshot times of each segment
  (``contour_time``, in the legend), x and y in um (flow along x).

Text: ``summary.txt`` with, per segment and realisation, the regime (and the steady-negative-inclination
flag), mean and rms theta, the period with its spread, method and reason, the fractions of time in
TT/TR/TU from the windows and the number of switches; then per segment and regime the ensemble
summaries (number of realisations, mean theta, rms, period and its spread across realisations, mean
dwell time).
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np

from harmonicvesicle.analysis import segment_window
from harmonicvesicle.errors import ParameterError
from harmonicvesicle.io import atomic_write, atomic_write_bytes
from harmonicvesicle.observe import REGIME_COLORS, REGIME_NAMES

SEGMENT_COLORS = ["#4477aa22", "#ee773322", "#22883322", "#aa337722", "#66ccee22"]
DEFAULT_SKIP_FRACTION = 0.2          # Scene's run.analysis_skip_fraction, where the file does not say

# what a finished run file holds: records and per-segment summary variables (harmonicvesicle.analysis.analyse)
RUN_VARIABLES = ("time", "theta", "A", "tension", "segment_start_s", "segment_end_s", "segment_S",
                 "segment_Lambda", "regime", "theta_mean", "theta_rms", "period", "period_spread", "period_method",
                 "period_reason", "tension_mean", "A_mean", "A_fluctuation", "regime_fraction", "regime_switches",
                 "ensemble_count", "ensemble_A_fluctuation")
RECORD_DIMS = {"theta": ("realization", "time"), "A": ("realization", "time", "q"),
               "A_fluctuation": ("realization", "segment", "q"), "regime_fraction": ("realization", "segment",
                                                                                     "regime_class")}
_HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"
_MAX_TEXT_SNIFF = 4 << 20


# ------------------------------------------------------------------ input check
def _refuse(path: Path, cause: str) -> ParameterError:
    return ParameterError("run_file", str(path), None, f"{path}: {cause}")


def _not_netcdf_cause(path: Path, head: bytes) -> str:
    """Why a file that netCDF cannot open is not a run file (TOML scene/sweep, corrupt netCDF, other)."""
    if head.startswith(b"CDF") or head.startswith(_HDF5_SIGNATURE):
        return None
    try:
        with open(path, "rb") as f:
            raw = f.read(_MAX_TEXT_SNIFF + 1)
        text = raw.decode("utf-8") if len(raw) <= _MAX_TEXT_SNIFF else None
    except (OSError, UnicodeDecodeError):
        text = None
    if text is not None:
        from harmonicvesicle.config import tomllib

        try:
            d = tomllib.loads(text)
        except tomllib.TOMLDecodeError:
            d = None
        if isinstance(d, dict) and d:
            if "axes" in d:
                return ("is a sweep file (TOML), not a run file: compute it with `harmonicvesicle sweep "
                        f"{path.name} -o SWEEP.nc --plot SWEEP.png`")
            if {"vesicle", "flow", "medium", "run", "output"} & set(d):
                return (f"is a scene file (TOML), not a run file: run it first (`harmonicvesicle run {path.name} "
                        "-o RUN.nc`) and report RUN.nc")
            return "is a TOML file, not a netCDF run file"
    return "is not a netCDF file (a run file is the netCDF file written by `harmonicvesicle run`)"


def check_run_file(path: str | os.PathLike) -> Path:
    """Check that ``path`` is a finished harmonicvesicle run file; else a one-line ParameterError.

    Refused with a specific cause: a missing file or a directory, a scene or sweep file (TOML), any
    other non-netCDF file, a corrupt or truncated netCDF file, a sweep result, a netCDF file of
    another origin, a partial run (``complete`` = 0) and a file without the run variables.
    """
    import netCDF4

    path = Path(path)
    if not path.exists():
        raise _refuse(path, "no such file")
    if path.is_dir():
        raise _refuse(path, "is a directory, not a run file")
    try:
        with open(path, "rb") as f:
            head = f.read(8)
    except OSError as e:
        raise _refuse(path, f"cannot be read ({e.strerror})") from None
    if not head:
        raise _refuse(path, "is empty, not a run file")
    try:
        nc = netCDF4.Dataset(path, "r")
    except Exception as e:      # netCDF4 raises OSError/RuntimeError/... for unreadable files
        cause = _not_netcdf_cause(path, head)
        if cause is None:
            cause = f"is a corrupt or truncated netCDF file ({' '.join(str(e).split())})"
        raise _refuse(path, cause) from None
    try:
        attrs = set(nc.ncattrs())
        title = str(nc.getncattr("title")) if "title" in attrs else ""
        if "harmonicvesicle sweep" in title or {"axes", "model", "sweep_file"} <= attrs:
            raise _refuse(path, "is a sweep result (written by `harmonicvesicle sweep`), not a run file; its "
                                "phase diagram comes from `harmonicvesicle sweep SWEEP.toml -o OUT.nc --plot OUT.png`")
        if "complete" not in attrs:
            raise _refuse(path, "is a netCDF file but not a harmonicvesicle run file (no 'complete' attribute)")
        try:
            complete = int(np.asarray(nc.getncattr("complete")).ravel()[0])
        except (TypeError, ValueError, IndexError):
            complete = -1
        if complete != 1:
            shown = complete if complete >= 0 else repr(nc.getncattr("complete"))
            raise _refuse(path, f"is a partial run file (complete = {shown}): the run was "
                                "interrupted or is still going; finish it with `harmonicvesicle run SCENE -o "
                                "RUN.nc --resume` and report RUN.nc")
        missing = [v for v in RUN_VARIABLES if v not in nc.variables]
        if missing:
            raise _refuse(path, f"is marked complete but lacks the run variable(s) {', '.join(missing)} "
                                "(not a finished run of this harmonicvesicle)")
        for name, dims in RECORD_DIMS.items():
            if tuple(nc.variables[name].dimensions) != dims:
                raise _refuse(path, f"variable {name} has dimensions {tuple(nc.variables[name].dimensions)}, "
                                    f"a run file of this harmonicvesicle has {dims} (an older file: run it again)")
        if "time" not in nc.dimensions or len(nc.dimensions["time"]) < 1:
            raise _refuse(path, "holds no records")
    finally:
        nc.close()
    return path


def load_run(path: str | os.PathLike):
    """The checked run file ``path`` as an in-memory xarray.Dataset (ParameterError if unreadable)."""
    import xarray as xr

    path = check_run_file(path)
    try:
        with xr.open_dataset(path, decode_times=False, decode_timedelta=False) as ds:
            ds = ds.load()
    except Exception as e:      # bad encodings, unreadable chunks, ...
        raise _refuse(path, f"is a corrupt run file: reading its data failed ({' '.join(str(e).split())})") \
            from None
    # a classic-format file cut short reads without error, the missing records as fill values (0)
    t = np.asarray(ds["time"].values, dtype=float)
    if not (np.all(np.isfinite(t)) and np.all(np.diff(t) > 0) and t[0] >= 0):
        raise _refuse(path, "is a corrupt or truncated run file (its record times are not finite, >= 0 and "
                            "increasing)")
    a, b = (np.asarray(ds[v].values, dtype=float) for v in ("segment_start_s", "segment_end_s"))
    if a.size < 1 or not (np.all(np.isfinite(a)) and np.all(np.isfinite(b)) and np.all(b > a)):
        raise _refuse(path, "is a corrupt run file (its flow segments have no finite start < end)")
    return ds


# ------------------------------------------------------------------ spectra from the records
def _segments(ds):
    starts = ds["segment_start_s"].values
    ends = ds["segment_end_s"].values
    return list(zip(starts, ends))


def _skip_fraction(ds) -> float:
    try:
        f = float(json.loads(ds.attrs.get("scene", "{}"))["run"]["analysis_skip_fraction"])
    except (KeyError, TypeError, ValueError):
        return DEFAULT_SKIP_FRACTION
    return f if math.isfinite(f) and 0.0 <= f < 1.0 else DEFAULT_SKIP_FRACTION


#: the records of one segment that its statistics use, after ``skip_fraction`` of it, to its end: the
#: run's own window rule (:func:`harmonicvesicle.analysis.segment_window`), under the report's name
analysis_window = segment_window


def mean_square_amplitude(ds) -> np.ndarray:
    """Simulated ``<A_q^2>`` = ``<|r_q|^2>`` per realisation and segment, shape (realization, segment, q),
    from the records ``A``.

    Averaged over the segment's analysis window (the segment attributes ``segment_start_s``,
    ``segment_end_s`` and the scene's ``run.analysis_skip_fraction``), as the run's ``A_fluctuation``;
    NaN where the window has fewer than 4 records or the realisation's A is not finite throughout it.
    The mean square of the modulus, not its variance: ``<A_q^2> = <A_q>^2 + <(A_q - <A_q>)^2>``.
    """
    t = np.asarray(ds["time"].values, dtype=float)
    A = np.asarray(ds["A"].transpose("realization", "time", "q").values, dtype=float)
    frac = _skip_fraction(ds)
    out = np.full((A.shape[0], len(ds["segment_start_s"]), A.shape[2]), np.nan)
    for j, (a, b) in enumerate(_segments(ds)):
        sel = analysis_window(t, float(a), float(b), frac)
        if sel.sum() < 4:
            continue
        seg = A[:, sel, :]
        good = np.all(np.isfinite(seg), axis=(1, 2))
        out[good, j] = (seg[good] ** 2).mean(axis=1)
    return out


def projected_mean_square(ds) -> np.ndarray | None:
    """``<|r_q|^2>`` per realisation and segment (realization, segment, q) from the simulated modes,
    projected exactly onto the section.

    The full second moments <u_i u_j> of the realisation's modes over each analysis window (finite
    throughout it) mapped with :func:`harmonicvesicle.analysis.projected_section_spectrum` (about the
    centroid: 0 at q = 1). The counterpart of :func:`mean_square_amplitude` computed from the 3D
    state instead of the contours. None when the file has no modes (``output.modes = false``).
    """
    if not all(v in ds for v in ("modes", "mode_l", "mode_m")):
        return None
    from harmonicvesicle.analysis import projected_section_spectrum

    t = np.asarray(ds["time"].values, dtype=float)
    u = np.asarray(ds["modes"].transpose("realization", "time", "mode").values, dtype=float)
    lm = np.stack([ds["mode_l"].values, ds["mode_m"].values], axis=1).astype(np.int64)
    r0 = float(ds.attrs.get("r0_um", np.nan))
    if not math.isfinite(r0):
        r0 = float(json.loads(ds.attrs.get("scene", "{}")).get("vesicle", {}).get("radius_um", np.nan))
    nq = ds.sizes["q"]
    frac = _skip_fraction(ds)
    out = np.full((u.shape[0], len(ds["segment_start_s"]), nq), np.nan)
    for j, (a, b) in enumerate(_segments(ds)):
        sel = analysis_window(t, float(a), float(b), frac)
        if sel.sum() < 4:
            continue
        for e in range(u.shape[0]):
            x = u[e, sel, :]
            if np.all(np.isfinite(x)):
                out[e, j] = projected_section_spectrum(lm, x.T @ x / x.shape[0], r0, nq - 1)
    return out


def regime_members(ds, j: int, code: int) -> np.ndarray:
    """Which realisations are in regime ``code`` in segment j (bool, (realization,))."""
    return np.asarray(ds["regime"].values[:, j]) == code


def regime_mean(values: np.ndarray, ds, j: int, code: int) -> np.ndarray:
    """Mean over the realisations in regime ``code`` in segment j of ``values`` (realization, segment, ...)
    (NaN where none): the per-regime ensemble mean, never pooled across regimes."""
    mem = regime_members(ds, j, code)
    v = np.asarray(values)[mem, j]
    if v.shape[0] == 0:
        return np.full(np.asarray(values).shape[2:], np.nan)
    return v.mean(axis=0)


def _classes(ds):
    return [int(c) for c in ds["regime_class"].values] if "regime_class" in ds else [0, 1, 2]


# ------------------------------------------------------------------ text
def _flag_names(var) -> dict:
    vals = np.atleast_1d(var.attrs.get("flag_values", []))
    names = str(var.attrs.get("flag_meanings", "")).split()
    return {int(v): n for v, n in zip(vals, names)}


#: what the report's tables print where a value is not known (NaN in the file); a legend below says why
NOT_KNOWN = "--"


def _num(x, spec: str, width: int) -> str:
    """A number of the report's tables, or NOT_KNOWN right-aligned where it is None or NaN."""
    try:
        v = float(x)
    except (TypeError, ValueError):
        return f"{NOT_KNOWN:>{width}}"
    return f"{v:{width}{spec}}" if math.isfinite(v) else f"{NOT_KNOWN:>{width}}"


def _given(value, unit: str = "") -> str:
    """A scene value of the report's header, or "not given" where the file does not say (None or NaN)."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "not given"
    return f"{value}{unit}"


def is_measured(ds) -> bool:
    """Whether the file is a measurement (``harmonicvesicle analyse``), not a run."""
    return ds.attrs.get("source") == "harmonicvesicle analyse"


def _flow_given(ds) -> bool:
    """Whether any segment has a finite S or Lambda (a measurement's are NaN: the flow is not known)."""
    return bool(np.any(np.isfinite(ds["segment_S"].values)) or np.any(np.isfinite(ds["segment_Lambda"].values)))


def _header(ds, scene: dict, n_real: int) -> list:
    """The report's opening lines: what was run (the scene) or what was measured (the analysis attributes),
    an unknown value said to be unknown, never printed as None or nan."""
    ves, run = scene.get("vesicle", {}), scene.get("run", {})
    name = scene.get('name') or ds.attrs.get('title', '')
    complete = f"complete: {'yes' if int(ds.attrs.get('complete', 0)) else 'NO (partial file)'}"
    if not is_measured(ds):
        model = scene.get("model", {})
        return [f"harmonicvesicle run report: {name}", complete,
                f"vesicle: r0 = {_given(ves.get('radius_um'), ' um')}, excess area {_given(ves.get('excess_area'))}, "
                f"lambda = {_given(ves.get('viscosity_contrast'))}, "
                f"kappa = {_given(ves.get('bending_rigidity_kT'), ' kT')}; q_max = {_given(model.get('q_max'))}, "
                f"noise = {_given(model.get('noise'))}, hydrodynamics {model.get('hydrodynamics', 'leading')}, "
                f"{n_real} realisation(s); sample interval {_given(run.get('sample_interval_s'), ' s')}"]
    px = ds.attrs.get("pixel_size_um")
    lines = [f"harmonicvesicle measured report: {name}", complete,
             f"measured: {ds.attrs.get('measured_input', '?')} ({ds.attrs.get('measured_kind', '?')}), "
             f"{_given(ds.attrs.get('frames'))} frame(s), {_given(ds.attrs.get('frames_missing'))} missing "
             f"({ds.attrs.get('frame_status_counts', 'status not given')}); frame interval "
             f"{_given(run.get('sample_interval_s'), ' s')}"
             + (f", pixel size {float(px):.4g} um" if px is not None else ""),
             f"vesicle: equivalent radius {_given(ves.get('radius_um'), ' um')}; excess area, viscosity contrast "
             "and bending rigidity: not measured"]
    if not _flow_given(ds):
        lines.append("flow: not given (the strain rate, vorticity, S and Lambda of each segment are unknown)")
    return lines


def _legend(unknown: dict) -> list:
    """The line that says why a table printed NOT_KNOWN: {column: reason} of the columns that did."""
    if not unknown:
        return []
    return [f"({NOT_KNOWN}: not known: " + "; ".join(f"{k}: {v}" for k, v in unknown.items()) + ")"]


def _realisation_rows(ds, n_real: int, unknown: dict) -> list:
    """The per-realisation table of :func:`summary_text` (its rows; the columns that printed NOT_KNOWN noted
    in ``unknown``)."""
    reasons = _flag_names(ds["period_reason"])
    methods = _flag_names(ds["period_method"])
    lines = []
    neg = ds["steady_negative_inclination"].values if "steady_negative_inclination" in ds else None
    fr = ds["regime_fraction"].values
    for j, (a, b) in enumerate(_segments(ds)):
        S, Lam = float(ds['segment_S'].values[j]), float(ds['segment_Lambda'].values[j])
        if not (math.isfinite(S) and math.isfinite(Lam)):
            unknown["S, Lambda"] = "the flow was not given"
        for e in range(n_real):
            reg = int(ds["regime"].values[e, j])
            name = REGIME_NAMES.get(reg, str(reg)) + ("-" if neg is not None and neg[e, j] else "")
            rc, mc = int(ds["period_reason"].values[e, j]), int(ds["period_method"].values[e, j])
            how = methods.get(mc, "?") if rc == 0 else reasons.get(rc, "?")
            f = fr[e, j]
            fr_txt = "/".join(NOT_KNOWN if not math.isfinite(x) else f"{x:.2f}" for x in f)
            th, rms = float(ds['theta_mean'].values[e, j]), float(ds['theta_rms'].values[e, j])
            per, spread = float(ds['period'].values[e, j]), float(ds['period_spread'].values[e, j])
            if not (math.isfinite(th) and math.isfinite(rms)):
                unknown["<theta>, rms"] = "not determined (see how / why)"
            if not (math.isfinite(per) and math.isfinite(spread)):
                unknown["period, spread"] = "no period (see how / why; a steady TT or TR has none)"
            if not np.all(np.isfinite(f)):
                unknown["TT/TR/TU"] = "the segment is shorter than one regime window"
            lines.append(f"{j:>7} {a:7.1f}-{b:<7.1f} {_num(S, '.3g', 8)} {_num(Lam, '.3g', 7)} {e:>5} {name:>12} "
                         f"{_num(th, '.3f', 8)} {_num(rms, '.3f', 7)} {_num(per, '.4g', 11)} "
                         f"{_num(spread, '.3g', 8)} {how:>20} {fr_txt:>14} "
                         f"{int(ds['regime_switches'].values[e, j]):>8}")
    if neg is not None and np.any(neg):
        lines.append("(a '-' after TR: steady negative inclination, mean < -rms and no significant oscillation)")
    return lines


def _regime_rows(ds, unknown: dict) -> list:
    """The per-regime table of :func:`summary_text` (its rows; the columns that printed NOT_KNOWN noted in
    ``unknown``)."""
    lines = []
    classes = _classes(ds)
    for j in range(len(_segments(ds))):
        for k, c in enumerate(classes):
            n = int(ds["ensemble_count"].values[j, k])
            frac = float(ds["ensemble_regime_fraction"].values[j, k]) if "ensemble_regime_fraction" in ds else math.nan
            if n == 0 and not frac > 0:
                continue
            dwell = float(ds["ensemble_dwell_mean"].values[j, k]) if "ensemble_dwell_mean" in ds else math.nan
            vals = [float(ds[v].values[j, k]) for v in ("ensemble_theta_mean", "ensemble_theta_rms",
                                                        "ensemble_period", "ensemble_period_std")]
            if not math.isfinite(vals[2]):
                unknown["period"] = "no realisation of the regime has one"
            if not math.isfinite(vals[3]):
                unknown["std"] = "fewer than two periods"
            if not math.isfinite(dwell):
                unknown["dwell"] = "no completed stay in the regime (a stay must start and end within the segment)"
            if not math.isfinite(frac):
                unknown["time frac."] = "the segment is shorter than one regime window"
            lines.append(f"{j:>7} {REGIME_NAMES.get(c, c):>8} {n:>3} {_num(vals[0], '.3f', 8)} "
                         f"{_num(vals[1], '.3f', 7)} {_num(vals[2], '.4g', 11)} {_num(vals[3], '.3g', 8)} "
                         f"{_num(frac, '.2f', 10)} {_num(dwell, '.4g', 10)}")
    return lines


def summary_text(ds) -> str:
    """The text summary of a run or measured file: what was run or measured, then per realisation and per
    regime tables; a value the file does not know is printed NOT_KNOWN ("--") with a legend saying why, a
    header field it does not have as "not given" (never None or nan)."""
    scene = json.loads(ds.attrs.get("scene", "{}"))
    n_real = ds.sizes.get("realization", 1)
    lines = _header(ds, scene, n_real) + [
        "", "per realisation (period: TU one revolution from the winding of theta, TR the significant spectral "
        "peak; fractions of time in TT/TR/TU from the rule on windows of "
        f"{scene.get('run', {}).get('regime_window_periods', 2)} flow periods)"]
    header = f"{'segment':>7} {'t [s]':>15} {'S':>8} {'Lambda':>7} {'real.':>5} {'regime':>12} " \
             f"{'<theta>':>8} {'rms':>7} {'period [s]':>11} {'spread':>8} {'how / why':>20} " \
             f"{'TT/TR/TU':>14} {'switches':>8}"
    lines.append(header)
    unknown: dict = {}
    lines += _realisation_rows(ds, n_real, unknown)
    lines += _legend(unknown)
    lines += ["", "per regime (means over the realisations in that regime; never pooled across regimes)",
              f"{'segment':>7} {'regime':>8} {'n':>3} {'<theta>':>8} {'rms':>7} {'period [s]':>11} "
              f"{'std':>8} {'time frac.':>10} {'dwell [s]':>10}"]
    unknown = {}
    lines += _regime_rows(ds, unknown)
    lines += _legend(unknown)
    lines += _stopped_realisations(ds)
    return "\n".join(lines) + "\n"


def _stopped_realisations(ds) -> list:
    """The realisations that stopped early, in words (the status names of the file), and those retried."""
    lines = []
    if "realization_status" in ds:
        var = ds["realization_status"]
        st = var.values.astype(int)
        names = dict(zip([int(v) for v in np.atleast_1d(var.attrs.get("flag_values", []))],
                         str(var.attrs.get("flag_meanings", "")).split()))
        stopped = [(e, int(c)) for e, c in enumerate(st) if c != 0]
        if stopped:
            words = ", ".join(f"realisation {e}: {names.get(c, f'status {c}').replace('_', ' ')}" for e, c in stopped)
            lines += ["", f"{len(stopped)} of {st.size} realisations stopped early, the statistics rest on the "
                          f"others: {words}", ds.attrs.get("status", "")]
    if "step_halvings" in ds:
        h = ds["step_halvings"].transpose("realization", "time").values
        retried = [e for e in range(h.shape[0]) if np.nanmax(h[e], initial=0) > 0]
        if retried:
            lines += ["", f"{len(retried)} realisation(s) retried at a smaller step after a numerical failure: "
                          + ", ".join(f"{e} (step halved {int(np.nanmax(h[e]))} times)" for e in retried)]
    return lines


# ------------------------------------------------------------------ figures
def _figure(**kw):
    """A matplotlib Figure that belongs to no pyplot state (nothing to close, no backend switch)."""
    from matplotlib.figure import Figure

    return Figure(layout="constrained", **kw)


def _regime(ds, j: int, realization: int | None = None) -> str:
    """The segment's regime: of one realisation, or of all ("TT" if they agree, else "TT 3, TR 1")."""
    if "regime" not in ds:
        return "?"
    regs = np.asarray(ds["regime"].values[:, j]).astype(int)
    if realization is not None:
        return REGIME_NAMES.get(int(regs[realization]), "?")
    codes, counts = np.unique(regs, return_counts=True)
    if codes.size == 1:
        return REGIME_NAMES.get(int(codes[0]), "?")
    return ", ".join(f"{REGIME_NAMES.get(int(c), '?')} {int(n)}" for c, n in zip(codes, counts))


def _flow_label(ds, j: int, spec: str = ".3g", with_s: bool = True) -> str:
    """A segment's flow for a figure: "S = 30, Lambda = 0.57", or "flow not given" where they are NaN."""
    S, Lam = float(ds['segment_S'].values[j]), float(ds['segment_Lambda'].values[j])
    if not (math.isfinite(S) or math.isfinite(Lam)):
        return "flow not given"
    lam = f"Lambda = {_num(Lam, spec, 0).strip() if math.isfinite(Lam) else 'not given'}"
    if not with_s:
        return lam
    return f"S = {_num(S, '.3g', 0).strip() if math.isfinite(S) else 'not given'}, {lam}"


def _segment_title(ds, j: int, realization: int | None = None) -> str:
    return f"segment {j}: {_regime(ds, j, realization)} ({_flow_label(ds, j)})"


def timeline_figure(ds):
    """theta(t) and A_2, A_3, A_4 (t) of realisation 0 with the segments shaded and labelled."""
    fig = _figure(figsize=(11, 6.5))
    axs = fig.subplots(2, 1, sharex=True)
    t = ds["time"].values
    th = ds["theta"].transpose("realization", "time").values[0]
    A = ds["A"].transpose("realization", "time", "q").values[0]
    axs[0].plot(t, th, "k-", lw=0.7)
    axs[0].set_ylabel("inclination theta [rad]", fontsize=11)
    axs[0].set_ylim(-math.pi / 2, math.pi / 2 + 0.55)
    axs[0].set_yticks([-math.pi / 2, -math.pi / 4, 0, math.pi / 4, math.pi / 2],
                      ["-pi/2", "-pi/4", "0", "pi/4", "pi/2"])
    units = ds["A"].attrs.get("units", "um")
    for q, c in ((2, "C0"), (3, "C1"), (4, "C2")):
        if q < A.shape[1]:
            axs[1].plot(t, A[:, q], color=c, lw=0.8, label=f"A_{q}")
    axs[1].set_ylabel(f"contour harmonic A_q [{units}]", fontsize=11)
    axs[1].set_xlabel("time t [s]", fontsize=11)
    axs[1].legend(fontsize=10, loc="upper left", bbox_to_anchor=(1.005, 1.0), frameon=False)
    for j, (a, b) in enumerate(_segments(ds)):
        for ax in axs:
            ax.axvspan(a, b, color=SEGMENT_COLORS[j % len(SEGMENT_COLORS)], lw=0)
        axs[0].text(0.5 * (a + b), math.pi / 2 + 0.28,
                    f"{_regime(ds, j, 0)}  ({_flow_label(ds, j, '.2f', with_s=False)})",
                    ha="center", va="center", fontsize=10)
    for ax in axs:
        ax.tick_params(labelsize=10)
        if t.size > 1:
            ax.set_xlim(t[0] - (t[1] - t[0]), t[-1])
    fig.suptitle("theta(t) and A_q(t) of realisation 0 (segments shaded; its regime by the experiments' rule)",
                 fontsize=11)
    return fig


def _positive(y):
    y = np.asarray(y, dtype=float)
    return np.where(y > 0, y, np.nan)    # log axes; the projections are 0 beyond q_max and at q = 1


def spectra_figure(ds):
    """Per segment: <|r_q|^2> simulated vs thermal (top), fluctuations about the mean (bottom), one series
    per regime present (the realisations of that regime averaged)."""
    segs = _segments(ds)
    n_seg = len(segs)
    fig = _figure(figsize=(4.4 * n_seg + 4.2, 8.4))
    axs = fig.subplots(2, n_seg, squeeze=False, sharex=True)
    q = ds["q"].values
    sel = q >= 2
    msq = mean_square_amplitude(ds)
    proj_msq = projected_mean_square(ds)
    units = ds["A"].attrs.get("units", "um")
    u2 = "um^2" if units == "um" else f"({units})^2"
    classes = _classes(ds)
    for j in range(n_seg):
        top, bot = axs[0, j], axs[1, j]
        for k, c in enumerate(classes):
            n = int(ds["ensemble_count"].values[j, k])
            if n == 0:
                continue
            col, name = REGIME_COLORS.get(c, "k"), f"{REGIME_NAMES.get(c, c)} ({n} real.)"
            top.plot(q[sel], _positive(regime_mean(msq, ds, j, c)[sel]), "o", color=col, ms=5,
                     label=f"{name}: simulated <A_q^2> (records)")
            top.plot(q[sel], _positive(ds["ensemble_A_mean"].values[j, k, sel] ** 2), "x", color=col, ms=5,
                     alpha=0.6, label=f"{name}: simulated <A_q>^2 (steady part)")
            if "ensemble_eps_thermal" in ds:
                top.plot(q[sel], _positive(ds["ensemble_eps_thermal"].values[j, k, sel]), "-", color=col, lw=1.5,
                         label=f"{name}: thermal eps(q), mean tension")
            if "ensemble_eps_projected" in ds:
                top.plot(q[sel], _positive(ds["ensemble_eps_projected"].values[j, k, sel]), "--", color=col,
                         lw=1.5, label=f"{name}: thermal 3D spectrum projected")
            if proj_msq is not None:
                top.plot(q[sel], _positive(regime_mean(proj_msq, ds, j, c)[sel]), ":", color=col, lw=2,
                         label=f"{name}: simulated 3D modes projected")
            bot.plot(q[sel], _positive(ds["ensemble_A_fluctuation"].values[j, k, sel]), "s", color=col, ms=5,
                     label=f"{name}: simulated <(A_q - <A_q>)^2> = var|r_q|\n(records; the experiments' a_q^2)")
            if "ensemble_eps_projected_simulated" in ds:
                bot.plot(q[sel], _positive(ds["ensemble_eps_projected_simulated"].values[j, k, sel]), "-.",
                         color=col, lw=1.5,
                         label=f"{name}: simulated <|r_q - <r_q>|^2> = var r_q\n(3D mode variances projected)")
        sig = ", ".join(f"{REGIME_NAMES.get(c, c)} {float(ds['ensemble_tension_mean'].values[j, k]):.3g}"
                        for k, c in enumerate(classes) if int(ds["ensemble_count"].values[j, k]))
        top.set_title(f"{_segment_title(ds, j)}\nsigma r0^2/kappa: {sig}", fontsize=10)
        for ax in (top, bot):
            ax.set_yscale("log")
            ax.tick_params(labelsize=9)
            ax.grid(True, which="major", color="0.9", lw=0.6)
        bot.set_xlabel("azimuthal wavenumber q", fontsize=10)
        bot.set_xticks(q[sel][:: max(1, int(np.ceil(sel.sum() / 8)))])
        if j == 0:
            top.set_ylabel(f"<|r_q|^2> = <A_q^2>  [{u2}]", fontsize=10)
            bot.set_ylabel(f"fluctuation about the mean  [{u2}]", fontsize=10)
    for ax in (axs[0, -1], axs[1, -1]):          # beside the last column, clear of the data
        handles, labels = [], []
        for a_ in axs[0 if ax is axs[0, -1] else 1]:
            for h, l in zip(*a_.get_legend_handles_labels()):
                if l not in labels:
                    handles.append(h)
                    labels.append(l)
        ax.legend(handles, labels, fontsize=7.5, loc="upper left", bbox_to_anchor=(1.02, 1.0), frameon=False)
    fig.suptitle("equatorial contour spectra, per regime (realisations of one regime averaged). Top: one quantity, "
                 "the second moment <|r_q|^2> (A_q = |r_q|, about the centroid).\nBottom: fluctuations about the mean; "
                 "var|r_q| <= var r_q, the difference is the phase (orientation) fluctuation of r_q", fontsize=10)
    return fig


def contours_figure(ds):
    """Equatorial contours of realisation 0 at the snapshot times of each segment, x and y in um."""
    rad = ds["contour_radius"].values        # (segment, snapshot, phi), realisation 0
    phi = ds["contour_phi"].values
    times = ds["contour_time"].values if "contour_time" in ds else np.full(rad.shape[:2], np.nan)
    n_seg = rad.shape[0]
    fig = _figure(figsize=(4.0 * n_seg + 0.4, 4.6))
    axs = fig.subplots(1, n_seg, squeeze=False)
    import matplotlib

    cmap = matplotlib.colormaps["viridis"]
    lim = np.nanmax(rad) * 1.08 if np.any(np.isfinite(rad)) else 1.0
    for j in range(n_seg):
        ax = axs[0, j]
        n_snap = rad.shape[1]
        for k in range(n_snap):
            r = rad[j, k]
            if np.all(np.isfinite(r)):
                tk = times[j, k]
                label = f"t = {tk:.4g} s" if math.isfinite(tk) else f"snapshot {k}"
                ax.plot(np.append(r * np.cos(phi), r[0]), np.append(r * np.sin(phi), 0.0), lw=1.2,
                        color=cmap(k / max(1, n_snap - 1) * 0.85), label=label)
        ax.axhline(0, color="0.8", lw=0.5)
        ax.axvline(0, color="0.8", lw=0.5)
        ax.set_aspect("equal")
        ax.set_xlim(-lim, lim)
        ax.set_ylim(-lim, lim)
        ax.set_xlabel("x [um] (flow direction)", fontsize=10)
        ax.set_ylabel("y [um]", fontsize=10)
        ax.tick_params(labelsize=9)
        ax.set_title(_segment_title(ds, j, 0), fontsize=10)
        if ax.get_lines():
            ax.legend(fontsize=8, loc="center", title="time", title_fontsize=8, frameon=False)
    fig.suptitle("equatorial contours of realisation 0 (radius from the 3D origin)", fontsize=11)
    return fig


# ------------------------------------------------------------------ the report
def write_report(path: str | os.PathLike, out_dir: str | os.PathLike | None = None) -> list[Path]:
    """Write the figures and summary.txt for the run file ``path``; returns the files written.

    The input is checked before anything is made (:func:`check_run_file`, :func:`load_run`): anything
    but a finished run file raises a one-line ParameterError and no output folder is created.
    """
    path = Path(path)
    out = Path(out_dir) if out_dir else path.with_suffix("").parent / (path.stem + "_report")
    ds = load_run(path)
    if out.exists() and not out.is_dir():
        raise ParameterError("--out", str(out), None, f"{out} exists and is not a directory")
    created = not out.exists()
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ParameterError("--out", str(out), None, f"cannot create the report folder {out}: {e.strerror}") \
            from None
    written = []
    try:
        written.append(_save(timeline_figure(ds), out / "timeline.png"))
        written.append(_save(spectra_figure(ds), out / "spectra.png"))
        if "contour_radius" in ds and "contour_phi" in ds:
            written.append(_save(contours_figure(ds), out / "contours.png"))
        txt = out / "summary.txt"
        atomic_write_bytes(txt, summary_text(ds).encode(), fsync=False)
        written.append(txt)
    except BaseException:
        if created and not any(out.iterdir()):
            out.rmdir()
        raise
    return written


def _save(fig, path: Path) -> Path:
    return atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"), fsync=False)
