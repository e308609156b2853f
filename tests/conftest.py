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
"""

import os

import pytest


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
    base = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):      # pytest-xdist: the workers share one cache (emission is atomic)
        base = base.parent
    d = os.environ.get("HV_TEST_CACHE") or str(base / "kcache")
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
