import numpy as np
import pytest


@pytest.fixture
def rng():
    return np.random.default_rng(20201129)


def random_F(rng, n=None, scale=0.25):
    """Random deformation gradients with det > 0, shape (n, 3, 3) or (3, 3)."""
    shape = (3, 3) if n is None else (n, 3, 3)
    F = np.eye(3) + scale * rng.standard_normal(shape)
    d = np.linalg.det(F)
    F = np.where((d < 0.2)[..., None, None], np.eye(3) + 0.1 * (F - np.eye(3)), F)
    return F
