import numpy as np
import pytest

from sonarsift.fusion import GridSpec


@pytest.fixture
def room():
    """10 m x 10 m room at 0.1 m with one-cell walls on its border."""
    spec = GridSpec(origin=(0.0, 0.0), resolution=0.1, shape=(100, 100))
    m = np.zeros(spec.shape)
    m[0, :] = m[-1, :] = m[:, 0] = m[:, -1] = 1.0
    return m, spec
