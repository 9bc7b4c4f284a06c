"""Bad arguments to the cochain helpers raise onnverify errors naming the field."""

from __future__ import annotations

import numpy as np
import pytest

from onnverify import cochains
from onnverify.errors import InvalidValueError


def test_norm_l1_rejects_an_unknown_method_naming_it():
    edges = np.array([[0, 1], [1, 2], [2, 0]])
    L1 = cochains.edge_laplacian(cochains.incidence(edges, 3))
    with pytest.raises(InvalidValueError, match="method='svd'"):
        cochains.norm_L1(L1, method="svd")
