"""Test configuration: every test that builds a model takes the `device` fixture, so the same suite runs on the
CPU (CI) and on a GPU: FLEXWARP_TEST_DEVICE=cuda:0 python -m pytest -q tests."""
import os

import numpy as np
import pytest

from flexwarp.errors import InputError
from flexwarp.io.devices import check_device
from flexwarp.runtime import init_warp

init_warp()

TEST_DEVICE = os.environ.get("FLEXWARP_TEST_DEVICE", "cpu")


@pytest.fixture(scope="session")
def device():
    try:
        return check_device(TEST_DEVICE, "FLEXWARP_TEST_DEVICE")
    except InputError as e:
        pytest.exit(str(e), returncode=4)


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
