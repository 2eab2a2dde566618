"""The obstacle table shared by the numpy and numba cost kernels, and the paper's safe margin r_Q + r_F.

One row per cylinder, in the columns ``CX ... SAFE``; :mod:`thetaplan.kernels.cost_numba` repeats the layout as
literal constants (numba's cache) and checks it against these at import.
"""

from __future__ import annotations

import numpy as np

from thetaplan.formation import formation_radius
from thetaplan.site.schema import Scenario

# Columns of the obstacle table (K, 10).
CX, CY, CZ, TOP, R2, REACH2, FOUR_M2, Z_LOW, Z_HIGH, SAFE = range(10)
COLUMNS = 10


def safe_margin(scenario: Scenario) -> float:
    """r_Q + r_F (eq. (13)): the UAV radius plus the formation radius (eq. (14)), metres."""
    return scenario.formation.uav_radius + formation_radius(scenario.offsets)


def obstacle_table(scenario: Scenario, margin: float) -> np.ndarray:
    """Per-obstacle constants ``(K, 10)`` in the columns ``CX ... SAFE`` (``margin`` = r_Q + r_F)."""
    c, r, top = scenario.centers, scenario.radii, scenario.tops
    table = np.empty((len(r), COLUMNS))
    table[:, CX], table[:, CY], table[:, CZ], table[:, TOP] = c[:, 0], c[:, 1], c[:, 2], top
    table[:, R2] = r**2
    table[:, REACH2] = r**2 + margin**2  # paper model's reach, see cost._prune_paper
    table[:, FOUR_M2] = 4.0 * margin**2
    table[:, Z_LOW], table[:, Z_HIGH] = c[:, 2] - margin, top + margin  # exact model's z range
    table[:, SAFE] = r + margin  # exact model's safe radius
    return table


def paper_safe_distance(scenario: Scenario, z: np.ndarray | float) -> np.ndarray:
    """r_s,k = r_Q + r_F + d_s,k at altitude ``z`` (eqs. (12)-(13)), d_s,k stopping at the obstacle's top: ``(K,)``
    for a scalar ``z``, ``(..., K)`` for ``z`` of shape ``(..., 1)``."""
    base = scenario.centers[:, 2]
    return safe_margin(scenario) + np.hypot(scenario.radii, np.minimum(z, scenario.tops) - base)
