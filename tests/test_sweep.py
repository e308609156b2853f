"""Sweeps: the TOML format, validation before computing, netCDF output, parallel backends."""

import json
import math
import os
import textwrap

import numpy as np
import pytest
import xarray as xr

from harmonicvesicle import ParameterError
from harmonicvesicle.cli import main
from harmonicvesicle.reduced.regimes import TT, TU, classify
from harmonicvesicle.sweep import load_sweep, run_sweep, sweep_from_dict, write_atomic

ISSUE_EXAMPLE = """
model = "kfm"
flow = "shear"
[fixed]
chi = 10.0
excess_area = 0.43
[axes]
Lambda = { start = 1.35, stop = 1.65, num = 4 }
"""


def _write(tmp_path, text, name="sweep.toml"):
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


def test_one_axis_sweep_writes_cf_netcdf(tmp_path):
    """The issue's example runs from the command line; the file has one coordinate per axis,
    CF flag attributes on the regimes, units and long names on every variable, and the grid values
    agree with classifying the same points one by one."""
    sw = _write(tmp_path, ISSUE_EXAMPLE)
    out = tmp_path / "out.nc"
    assert main(["sweep", str(sw), "-o", str(out), "--workers", "1", "-q"]) == 0
    ds = xr.open_dataset(out)
    assert list(ds["regime"].dims) == ["Lambda"]
    assert np.allclose(ds["Lambda"].values, np.linspace(1.35, 1.65, 4))
    assert list(ds["regime"].attrs["flag_values"]) == [-1, 0, 1, 2, 3]
    assert ds["regime"].attrs["flag_meanings"] == "undetermined TT TR TU TT_negative_psi"
    for v in ds.data_vars:
        assert "units" in ds[v].attrs and "long_name" in ds[v].attrs, v
    assert json.loads(ds.attrs["fixed_parameters"])["omega_over_s"] == 1.0
    # S follows from chi and excess area; each point equals a direct classification
    S = 7 * math.pi * 10.0 / (3 * math.sqrt(3) * 0.43)
    assert np.allclose(ds["S"].values, S, rtol=1e-12)
    for i, L in enumerate(ds["Lambda"].values):
        c = classify(np.array([S, L, ds["a1"].values[i], 0.0]))
        assert ds["regime"].values[i] == c.regime
        assert ds["psi_mean"].values[i] == c.psi_mean
    ds.close()


def test_two_axis_sweep_pool_equals_serial(tmp_path):
    """A process pool returns exactly what the serial loop returns (each point is deterministic)."""
    spec = sweep_from_dict({"model": "ltv", "axes": {"S": {"start": 0.5, "stop": 50.0, "num": 3, "spacing": "log"},
                                                     "Lambda": [0.6, 1.3, 2.2]}})
    a = run_sweep(spec, workers=1)
    b = run_sweep(spec, workers=2)
    assert a["regime"].dims == ("S", "Lambda")
    for v in ("regime", "regime_empirical", "psi_mean", "psi_rms", "period"):
        assert np.array_equal(a[v].values, b[v].values, equal_nan=True), v
    assert a["regime"].values[0, 0] == TT and a["regime"].values[-1, -1] == TU
    # the (S, Lambda) sweep carries the directly computed Hopf/saddle-node lines and the TT boundary
    assert a["hopf_line_S"].size > 0
    assert np.allclose(a["boundary_tt_Lambda"].values, 2 / math.sqrt(3), rtol=1e-11)


def test_dask_distributed_backend_matches_local(tmp_path):
    """With a scheduler address the grid chunks run on a dask.distributed cluster, same results."""
    distributed = pytest.importorskip("distributed")
    spec = sweep_from_dict({"model": "ltv", "axes": {"Lambda": [0.6, 1.3, 2.2]}, "fixed": {"S": 3.0}})
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        d = run_sweep(spec, scheduler=cluster.scheduler_address)
    loc = run_sweep(spec, workers=1)
    assert np.array_equal(d["regime"].values, loc["regime"].values)
    assert np.array_equal(d["psi_mean"].values, loc["psi_mean"].values)


def test_plot_is_written(tmp_path):
    pytest.importorskip("matplotlib")
    sw = _write(tmp_path, """
        model = "ltv"
        [axes]
        S = { start = 0.5, stop = 50.0, num = 3, spacing = "log" }
        Lambda = { start = 0.6, stop = 2.2, num = 3 }
    """)
    out, png = tmp_path / "o.nc", tmp_path / "o.png"
    assert main(["sweep", str(sw), "-o", str(out), "--plot", str(png), "--workers", "1", "-q"]) == 0
    assert png.stat().st_size > 10_000
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


BAD = [
    ("negative excess area", """
        model = "kfm"
        [fixed]
        S = 1.0
        excess_area = -0.4
        viscosity_contrast = 1.0
        [axes]
        Lambda = [1.0, 1.2]
     """, "excess_area"),
    ("viscosity contrast <= 0", """
        model = "dbpvm"
        [fixed]
        S = 1.0
        excess_area = 0.4
        [axes]
        viscosity_contrast = [0.0, 1.0]
        Lambda = [1.0]
     """, "viscosity_contrast"),
    ("NaN", """
        model = "ltv"
        [fixed]
        S = nan
        [axes]
        Lambda = [1.0]
     """, "S"),
    ("empty axis (list)", """
        model = "ltv"
        [fixed]
        S = 1.0
        [axes]
        Lambda = []
     """, "axes.Lambda"),
    ("empty axis (num = 0)", """
        model = "ltv"
        [fixed]
        S = 1.0
        [axes]
        Lambda = { start = 1.0, stop = 2.0, num = 0 }
     """, "axes.Lambda.num"),
    ("unknown parameter", """
        model = "ltv"
        [fixed]
        S = 1.0
        capillarity = 3.0
        [axes]
        Lambda = [1.0]
     """, "capillarity"),
    ("unknown axis", """
        model = "ltv"
        [fixed]
        S = 1.0
        [axes]
        Lamda = [1.0]
     """, "Lamda"),
    ("contradictory fixed parameters", """
        model = "ltv"
        [fixed]
        S = 1.0
        chi = 1.0
        excess_area = 0.5
        [axes]
        Lambda = [1.0]
     """, "contradictory"),
    ("underdetermined", """
        model = "kfm"
        [fixed]
        S = 1.0
        [axes]
        Lambda = [1.0]
     """, "do not determine"),
    ("axis also fixed", """
        model = "ltv"
        [fixed]
        S = 1.0
        Lambda = 1.0
        [axes]
        Lambda = [1.0]
     """, "both fixed and an axis"),
    ("unknown model", """
        model = "ltv2"
        [axes]
        Lambda = [1.0]
     """, "model"),
    ("three axes", """
        model = "ltv"
        [axes]
        Lambda = [1.0]
        S = [1.0]
        excess_area = [0.3]
     """, "axes"),
]


@pytest.mark.parametrize("label,text,needle", BAD, ids=[b[0] for b in BAD])
def test_bad_input_fails_before_computing_and_writes_nothing(tmp_path, capsys, label, text, needle):
    sw = _write(tmp_path, text)
    out = tmp_path / "out.nc"
    with pytest.raises(ParameterError, match=needle):
        load_sweep(sw)
    assert main(["sweep", str(sw), "-o", str(out), "--workers", "1", "-q"]) == 2
    err = capsys.readouterr().err
    assert needle in err
    assert not out.exists()
    assert os.listdir(tmp_path) == ["sweep.toml"]


def test_unwritable_output_fails_before_computing(tmp_path, capsys):
    sw = _write(tmp_path, ISSUE_EXAMPLE)
    assert main(["sweep", str(sw), "-o", str(tmp_path / "missing" / "x.nc"), "-q"]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_atomic_write_leaves_no_partial_file(tmp_path):
    """A failing write leaves neither the target nor a temporary file behind."""
    class Boom:
        def to_netcdf(self, *a, **k):
            open(a[0], "w").write("partial")
            raise RuntimeError("disk full")
    with pytest.raises(RuntimeError):
        write_atomic(Boom(), tmp_path / "x.nc")
    assert os.listdir(tmp_path) == []
