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
from harmonicvesicle.sweeps import load_sweep, run_sweep, sweep_from_dict, write_atomic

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


# ------------------------------------------------------------------ [numerics]
BAD_NUMERICS = [
    ("max_steps = 0.5", "numerics.max_steps = 0.5 is not allowed; allowed: an integer >= 1"),
    ("max_steps = 0", "numerics.max_steps = 0 is not allowed; allowed: an integer >= 1"),
    ("max_steps = true", "numerics.max_steps = True is not allowed; allowed: an integer >= 1"),
    ("max_steps = 10_000_000_000_000", "numerics.max_steps = 10000000000000 is not allowed; allowed: an integer in "
                                       "[1, 1000000000000]"),
    ("n_samples = 1", "numerics.n_samples = 1 is not allowed; allowed: an integer >= 2"),
    ("n_samples = 64.0", "numerics.n_samples = 64.0 is not allowed; allowed: an integer >= 2"),
    ("rtol = 0.0", "numerics.rtol = 0.0 is not allowed; allowed: a number in [1e-15, 0.5]"),
    ("rtol = 1e-300", "numerics.rtol = 1e-300 is not allowed; allowed: a number in [1e-15, 0.5]"),
    ("rtol = 2", "numerics.rtol = 2 is not allowed; allowed: a number in [1e-15, 0.5]"),
    ("atol = 'small'", "numerics.atol = 'small' is not allowed; allowed: a number in (0, 1]"),
    ("atol = 1e300", "numerics.atol = 1e+300 is not allowed; allowed: a number in (0, 1]"),
    ("t_max_factor = inf", "numerics.t_max_factor = inf is not allowed; allowed: a finite number > 0"),
    ("fp_tol = 3.0", "numerics.fp_tol = 3.0 is not allowed; allowed: a number in (0, 2]"),
    ("cycle_tol = -1e-6", "numerics.cycle_tol = -1e-06 is not allowed; allowed: a finite number > 0"),
    ("min_cycle_length = nan", "numerics.min_cycle_length = nan is not allowed; allowed: a finite number > 0"),
    ("n_meas_periods = 1e-300", "numerics.n_meas_periods = 1e-300 is not allowed; allowed: a number in "
                                "[0.001, 10000]"),
    ("n_meas_periods = [2.0]", "numerics.n_meas_periods = [2.0] is not allowed"),
    ("Theta0 = 0.2", "unknown key numerics.Theta0"),
    ("steps = 10", "unknown key numerics.steps"),
]


@pytest.mark.parametrize("line,message", BAD_NUMERICS, ids=[b[0] for b in BAD_NUMERICS])
def test_bad_numerics_fail_before_computing_naming_the_field(tmp_path, capsys, line, message):
    """Every [numerics] field is checked for type and range in load_sweep (max_steps = 0.5 used to end in a
    ZeroDivisionError); the message names the field, the value and what is allowed, on one line."""
    sw = _write(tmp_path, ISSUE_EXAMPLE + "[numerics]\n" + line + "\n")
    with pytest.raises(ParameterError) as info:
        load_sweep(sw)
    assert message in str(info.value) and "\n" not in str(info.value)
    assert info.value.field == "numerics." + line.split(" =")[0]
    assert main(["sweep", str(sw), "-o", str(tmp_path / "out.nc"), "--workers", "1", "-q"]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
    assert os.listdir(tmp_path) == ["sweep.toml"]


def test_numerics_table_must_be_a_table():
    with pytest.raises(ParameterError, match="numerics"):
        sweep_from_dict({"model": "ltv", "fixed": {"S": 1.0}, "axes": {"Lambda": [1.0]}, "numerics": 3})
    with pytest.raises(ParameterError, match="initial"):
        sweep_from_dict({"model": "ltv", "fixed": {"S": 1.0}, "axes": {"Lambda": [1.0]}, "initial": [0.1]})


def test_good_numerics_are_typed_and_every_option_is_checked():
    """Counts stay ints, the other settings become floats (t_max_factor = 400 is 400.0); every field of
    ClassifyOptions but the initial state has a rule, and its default passes it."""
    from dataclasses import fields

    from harmonicvesicle.reduced.regimes import ClassifyOptions
    from harmonicvesicle.sweeps.common import NUMERICS, check_numeric as _check_numeric

    spec = sweep_from_dict({"model": "ltv", "fixed": {"S": 3.0}, "axes": {"Lambda": [0.6, 2.2]},
                            "numerics": {"max_steps": 100_000, "n_samples": 64, "rtol": 1e-7, "t_max_factor": 400,
                                         "n_meas_periods": 3}})
    o = spec.options
    assert type(o.max_steps) is int and o.max_steps == 100_000 and type(o.n_samples) is int
    assert type(o.t_max_factor) is float and o.t_max_factor == 400.0 and type(o.n_meas_periods) is float
    assert set(NUMERICS) == {f.name for f in fields(ClassifyOptions)} - {"Theta0", "psi0"}
    default = ClassifyOptions()
    for name in NUMERICS:
        assert _check_numeric(name, getattr(default, name)) == getattr(default, name)
    ds = run_sweep(spec, workers=1)
    assert ds["regime"].values.tolist()[0] == TT


# ------------------------------------------------------------------ --scheduler
def _free_loopback_port():
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_unreachable_scheduler_is_a_one_line_parameter_error():
    """An address on the loopback where nothing listens: ParameterError('--scheduler', address) after the
    (here short) connection timeout, not a traceback; a malformed address fails at once."""
    import time

    pytest.importorskip("distributed")
    spec = sweep_from_dict({"model": "ltv", "axes": {"Lambda": [0.6]}, "fixed": {"S": 3.0}})
    address = f"tcp://127.0.0.1:{_free_loopback_port()}"
    t0 = time.perf_counter()
    with pytest.raises(ParameterError) as info:
        run_sweep(spec, scheduler=address, scheduler_timeout=0.5)
    assert time.perf_counter() - t0 < 8
    e = info.value
    assert e.field == "--scheduler" and e.value == address
    assert str(e).startswith(f"--scheduler {address}: cannot connect to a dask.distributed scheduler")
    assert "within 0.5 s" in str(e) and "\n" not in str(e)
    for bad in ("foo://127.0.0.1:1", "127.0.0.1"):
        t0 = time.perf_counter()
        with pytest.raises(ParameterError, match="not a dask.distributed scheduler address") as info:
            run_sweep(spec, scheduler=bad, scheduler_timeout=0.5)
        assert time.perf_counter() - t0 < 2 and info.value.field == "--scheduler" and "\n" not in str(info.value)


# ------------------------------------------------------------------ -o and --overwrite
def test_check_writable_refuses_an_existing_output_unless_overwrite(tmp_path):
    from harmonicvesicle.sweeps import check_writable

    out = tmp_path / "out.nc"
    assert check_writable(out, "-o", overwrite=False) == out        # a new file is fine either way
    out.write_bytes(b"old")
    with pytest.raises(ParameterError) as info:
        check_writable(out, "-o", overwrite=False)
    assert str(info.value) == f"{out} exists; pass --overwrite to replace it"
    assert info.value.field == "-o" and info.value.value == str(out)
    assert check_writable(out, "-o", overwrite=True) == out
    assert check_writable(out, "-o") == out                          # default: as before (the run's caller)
    assert out.read_bytes() == b"old"
    with pytest.raises(TypeError):
        check_writable(out, "-o", False)                             # keyword-only
    with pytest.raises(ParameterError, match="is a directory"):
        check_writable(tmp_path, "-o", overwrite=True)


def test_sweep_refuses_to_overwrite_without_the_flag(tmp_path, capsys):
    """`sweep -o` refuses an existing output (as `run` does) and leaves it as it was; --overwrite replaces it."""
    sw = _write(tmp_path, ISSUE_EXAMPLE)
    out = tmp_path / "out.nc"
    out.write_bytes(b"earlier result")
    assert main(["sweep", str(sw), "-o", str(out), "--workers", "1", "-q"]) == 2
    assert "exists; pass --overwrite" in capsys.readouterr().err
    assert out.read_bytes() == b"earlier result"
    assert main(["sweep", str(sw), "-o", str(out), "--workers", "1", "-q", "--overwrite"]) == 0
    with xr.open_dataset(out) as ds:
        assert ds.sizes["Lambda"] == 4
