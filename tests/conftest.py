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
