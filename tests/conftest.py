import os

import numpy as np
import pytest
import warp as wp

wp.config.quiet = True
wp.init()


@pytest.fixture(scope="session")
def device():
    return os.environ.get("FLEXWARP_TEST_DEVICE", "cpu")


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
