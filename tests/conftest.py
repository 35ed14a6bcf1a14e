"""Test configuration: every test that builds a model takes the `device` fixture, so the same suite runs on the
CPU (CI) and on a GPU: FLEXWARP_TEST_DEVICE=cuda:0 python -m pytest -q tests."""
import os

import numpy as np
import pytest
import warp as wp

from flexwarp.runtime import init_warp

init_warp()

TEST_DEVICE = os.environ.get("FLEXWARP_TEST_DEVICE", "cpu")


@pytest.fixture(scope="session")
def device():
    try:
        wp.get_device(TEST_DEVICE)
    except (ValueError, RuntimeError):
        pytest.exit(f"FLEXWARP_TEST_DEVICE={TEST_DEVICE!r} is not available here "
                    f"(devices: {', '.join(d.alias for d in wp.get_devices())})", returncode=4)
    return TEST_DEVICE


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
