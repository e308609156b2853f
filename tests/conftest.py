"""Shared test configuration: the ``slow`` marker runs only with --runslow or HV_RUNSLOW=1, and one kernel
cache for the whole session.

The kernel cache: deriving a truncation's kernel (sympy) is the slow part of many tests, so every test of a
session shares one cache directory, HARMONICVESICLE_CACHE, set before the first test runs and seen by
run_scene, make_plan, the cli children and the sweeps' worker processes alike; the ``cache`` fixture is its
path. It is a fresh temporary directory (one for all the workers of a pytest-xdist run), or the directory
HV_TEST_CACHE names (kept between sessions, e.g. by
CI). Sharing is safe: a kernel's file name carries a digest of the codegen sources that made it, and a file
that fails verification is regenerated. A test that writes, tampers with or deletes kernel files uses a
directory of its own (tmp_path, as tests/unit/kernels/test_kernel_cache.py does), never this one.

numba's compiled code: the controller of a pytest-xdist run compiles the run's functions once, by a short run of
the default scene at a fixed step, before the workers start (``pytest_configure``), so that numba's on-disk
cache is written once and the workers, their sweep pools and the command-line children load it instead of
compiling the same functions at the same time (from a clean clone that cost about a minute of CPU per
process); a second process compiles the single-realisation path of the leading order meanwhile.
Set HV_TEST_WARMUP=0 to skip it.
"""

import os
import shutil
import tempfile

import pytest

_SESSION_CACHE_ENV = "HV_SESSION_KERNEL_CACHE"   # set by the controller, inherited by the xdist workers


def pytest_configure(config):
    if hasattr(config, "workerinput") or config.option.collectonly:     # a worker: the controller did it
        return
    d = os.environ.get("HV_TEST_CACHE")
    if d is None:
        d = tempfile.mkdtemp(prefix="hv-test-kernels-")
        config._hv_made_cache = d
    os.makedirs(d, exist_ok=True)
    os.environ[_SESSION_CACHE_ENV] = d
    if os.environ.get("HV_TEST_WARMUP", "1") != "0" and getattr(config.option, "numprocesses", None):
        _compile_run_functions(d)


def pytest_unconfigure(config):
    d = getattr(config, "_hv_made_cache", None)
    if d is not None:
        shutil.rmtree(d, ignore_errors=True)
        os.environ.pop(_SESSION_CACHE_ENV, None)


#: compiled by a second process while the controller runs the default scene: the single-realisation path
#: (exp_euler, exp_heun) of the leading order at q_max 4, which the small scenes of the run tests take. Measured
#: from empty numba caches on the 2-core machine: the default scene 43 s, this 44 s; second-order noise (66 s)
#: is left to the worker that first needs it (in the warm-up it would hold the run back by 23 s).
_SECOND_WARMUP = """
from codegen.keys import TruncationKey
from harmonicvesicle.kernels import kernel_for
from harmonicvesicle.model import problem_from_kernel, sphere_state
from harmonicvesicle.solvers import max_stable_step, simulate_ensemble
P = problem_from_kernel(kernel_for(TruncationKey(4), notify=None), viscosity_contrast=1.0, thermal=0.04,
                        excess_area=0.64)
for scheme in ("exp_euler", "exp_heun"):
    simulate_ensemble(P, sphere_state(P)[None], t_end=2 * max_stable_step(P), step=max_stable_step(P) / 2,
                      scheme=scheme, batched=False, seed=1)
"""


def _compile_run_functions(kernel_cache: str) -> None:
    """A 60 s run of the default scene at a fixed 0.5 s step (no pilots), quiet, in a temporary folder; at the
    same time, in a second process, a few steps of the single-realisation paths (_SECOND_WARMUP): the two
    compilations take the machine's two cores."""
    import subprocess
    import sys
    from dataclasses import replace
    from pathlib import Path

    from harmonicvesicle.config import default_scene
    from harmonicvesicle.runtime import run_scene

    old = {k: os.environ.get(k) for k in ("HARMONICVESICLE_CACHE", "HARMONICVESICLE_QUIET")}
    os.environ.update(HARMONICVESICLE_CACHE=kernel_cache, HARMONICVESICLE_QUIET="1")
    second = subprocess.Popen([sys.executable, "-c", _SECOND_WARMUP], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)
    try:
        sc = default_scene()
        with tempfile.TemporaryDirectory() as t:
            sc = replace(sc, flow=tuple(replace(f, duration_s=20.0) for f in sc.flow),
                         run=replace(sc.run, step_s=0.5), output=replace(sc.output, path=str(Path(t) / "w.nc")))
            run_scene(sc, overwrite=True, cache_dir=kernel_cache)
    finally:
        second.wait()
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def pytest_addoption(parser):
    parser.addoption("--runslow", action="store_true", default=False, help="also run tests marked slow")


def pytest_collection_modifyitems(config, items):
    if config.getoption("--runslow") or os.environ.get("HV_RUNSLOW") == "1":
        return
    skip = pytest.mark.skip(reason="slow: run with --runslow or HV_RUNSLOW=1")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)


@pytest.fixture(scope="session", autouse=True)
def _session_kernel_cache(tmp_path_factory):
    """HARMONICVESICLE_CACHE for the whole session (restored at its end)."""
    d = os.environ.get(_SESSION_CACHE_ENV) or os.environ.get("HV_TEST_CACHE") \
        or str(tmp_path_factory.getbasetemp() / "kcache")     # one cache for the controller's workers (atomic emission)
    os.makedirs(d, exist_ok=True)
    old = os.environ.get("HARMONICVESICLE_CACHE")
    os.environ["HARMONICVESICLE_CACHE"] = d
    yield d
    if old is None:
        os.environ.pop("HARMONICVESICLE_CACHE", None)
    else:
        os.environ["HARMONICVESICLE_CACHE"] = old


@pytest.fixture(scope="session")
def cache(_session_kernel_cache):
    """The session's kernel cache directory (also HARMONICVESICLE_CACHE): read and fill it, never tamper with it."""
    return _session_kernel_cache
