"""Shared test configuration: the ``slow`` marker runs only with --runslow or HV_RUNSLOW=1."""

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


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    """A kernel cache of the test module's own (HARMONICVESICLE_CACHE points at it while the module runs)."""
    d = tmp_path_factory.mktemp("kcache")
    old = os.environ.get("HARMONICVESICLE_CACHE")
    os.environ["HARMONICVESICLE_CACHE"] = str(d)
    yield str(d)
    if old is None:
        os.environ.pop("HARMONICVESICLE_CACHE", None)
    else:
        os.environ["HARMONICVESICLE_CACHE"] = old
