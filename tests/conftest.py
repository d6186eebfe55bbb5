"""Shared fixtures. Tests never touch the network: the hub is forced offline for the whole session."""
import os

os.environ.setdefault("HF_HUB_OFFLINE", "1")

import pytest


@pytest.fixture(scope="session")
def env():
    """One simulator for the whole session (reset rebuilds the world, so tests stay independent)."""
    from gem_lite.sim.env import Environment

    with Environment() as e:
        yield e


def pytest_addoption(parser):
    parser.addoption("--oracle-seeds", type=int, default=2,
                     help="test seeds per task variant in tests/test_tasks.py's oracle check (20 for the full check)")


@pytest.fixture
def oracle_seeds(request) -> int:
    return request.config.getoption("--oracle-seeds")
