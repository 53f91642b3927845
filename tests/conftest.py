import os

os.environ.setdefault("MPLBACKEND", "Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

import rom  # noqa: E402,F401  (x64 on before any test builds arrays)


@pytest.fixture
def rng():
    return np.random.default_rng(1234)
