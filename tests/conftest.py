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
