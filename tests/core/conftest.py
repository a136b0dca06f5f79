import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from swell_addon.samples import make_sample  # noqa: E402


@pytest.fixture(scope="session")
def sample():
    """The built-in sample at the paper's resolution, 40 frames."""
    return make_sample(frames=40, seed=0)


@pytest.fixture(scope="session")
def small_sample():
    return make_sample(rows=96, cols=128, frames=12, seed=1)


@pytest.fixture
def rng():
    return np.random.default_rng(1234)
