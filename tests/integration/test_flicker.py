"""``harmonicvesicle flicker`` end to end: contour files and frames made by the tests, the project's own runs at
rest, and the camera's integration time.

Oracles: (1) contours drawn from the law itself (independent real modes of variance
kT / (kappa (l-1)(l+2)(l(l+1) + sigma_bar)), the equator computed by brute force, tests/unit/measured); (2) frames
drawn here (a dark disk with that contour, 4 x 4 supersampled, a Gaussian blur, Gaussian pixel noise), never by
``render``; (3) the project's zero-flow runs, whose kappa is the scene's and whose tension the run records;
(4) mode time series with exact Ornstein-Uhlenbeck statistics averaged over k sub-samples as a camera does.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "unit" / "measured"))
from test_flicker_law import law_contours  # noqa: E402

from harmonicvesicle.measured.flicker import fit_flicker, fluctuation_spectrum  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]


def _cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "harmonicvesicle.cli", *map(str, args)], capture_output=True,
                          text=True, cwd=cwd or ROOT, env={**__import__("os").environ, "PYTHONPATH": str(ROOT)})


def _write_contours_nc(path, radius, frame_interval_s):
    """A netCDF contour file (x, y in um, (frame, point)) of radius rows about the origin, 1024 points per
    contour (interpolated by the Fourier series, exact for the band-limited contour): the polygon's chords then lie
    within R (2 pi/1024)^2/8 = 5e-6 R of the curve, which changes <|c_q|^2> by (q^2 - 1) 1e-5 relative at most."""
    n = radius.shape[1]
    f = np.fft.rfft(radius, axis=1)
    dense = np.fft.irfft(f, 1024, axis=1) * (1024 / n)
    phi = 2 * np.pi * np.arange(1024) / 1024
    x, y = dense * np.cos(phi), dense * np.sin(phi)
    t = frame_interval_s * np.arange(radius.shape[0])
    xr.Dataset({"x": (("frame", "point"), x, {"units": "um"}), "y": (("frame", "point"), y, {"units": "um"}),
                "time": ("frame", t, {"units": "s"})}).to_netcdf(path)


def test_flicker_command_recovers_kappa_and_sigma_bar_of_law_contours_and_writes_a_complete_file(tmp_path):
    """1500 law contours (kappa = 20 kT, sigma_bar = 50, l_max = 60) in a netCDF contour file -> ``flicker``
    (default q 5..20, l_max 60): kappa and sigma_bar within 3.5 stated standard errors; the file holds the
    spectrum, the fit and the inputs with units; the command prints one line; a second run without --overwrite is
    refused in one line and leaves the file byte for byte; out-of-range options are one-line errors."""
    r = law_contours(20.0, 50.0, 60, frames=1500, seed=11)
    src = tmp_path / "contours.nc"
    _write_contours_nc(src, r, 0.5)
    out = tmp_path / "flicker.nc"
    p = _cli("flicker", src, "-o", out, "--l-max", 60)
    assert p.returncode == 0, p.stderr
    line = p.stdout.strip()
    assert "\n" not in line and line.startswith("kappa = ") and " kT, sigma_bar = " in line
    with xr.open_dataset(out) as ds:
        k, dk = float(ds.kappa), float(ds.kappa_error)
        s, dsb = float(ds.sigma_bar), float(ds.sigma_bar_error)
        assert ds.attrs["l_max"] == 60 and ds.attrs["q_min"] == 5 and ds.attrs["frames"] == 1500
        assert ds.kappa_J.attrs["units"] == "J" and ds.tension.attrs["units"] == "N m-1"
        assert ds.mean_radius.attrs["units"] == "um" and ds.flicker_variance.dims == ("q",)
        assert int(ds.q_fit[0]) == 5 and int(ds.q_fit[-1]) <= 20
    print(f"law contours via the command: kappa {k:.3f} +- {dk:.3f}, sigma_bar {s:.2f} +- {dsb:.2f}")
    assert abs(k - 20.0) < 3.5 * dk and abs(s - 50.0) < 3.5 * dsb
    before = out.read_bytes()
    p = _cli("flicker", src, "-o", out)
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1 and "--overwrite" in p.stderr
    assert out.read_bytes() == before
    for args, field in ((("--q-max", 3), "--q-max"), (("--exposure", 0.01), "--viscosity"),
                        (("--exposure", 1.0, "--viscosity", 1.0), "--exposure"), (("--l-max", 10), "--l-max")):
        p = _cli("flicker", src, "-o", tmp_path / "other.nc", *args)
        assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1 and field in p.stderr, p.stderr
        assert not (tmp_path / "other.nc").exists()
