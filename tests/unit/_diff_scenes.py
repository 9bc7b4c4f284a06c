"""Random connected edge lists for the differentiable-layer tests (one generator, four test files)."""

from __future__ import annotations

import numpy as np


def path_plus_chords(rng: np.random.Generator, n: int, extra: int) -> np.ndarray:
    """A spanning path on ``n`` nodes plus ``extra`` distinct random chords, drawn from ``rng``."""
    edges = [(i, i + 1) for i in range(n - 1)]
    while len(edges) < n - 1 + extra:
        i, j = sorted(rng.choice(n, 2, replace=False).tolist())
        if (i, j) not in edges:
            edges.append((i, j))
    return np.array(edges)
