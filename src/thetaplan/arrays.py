"""Array helpers: numpy's own operations, asked so that they cost a short command less."""

from __future__ import annotations

import numpy as np


def sorted_unique(values: np.ndarray) -> np.ndarray:
    """``np.unique(values)``, the same array (sorted, NaNs as one). Asked with ``return_index``, numpy 2.4 sorts
    instead of first checking for a masked array, a check that imports ``numpy.ma`` (~7 ms of a ``thetaplan plan``)."""
    return np.unique(values, return_index=True)[0]
