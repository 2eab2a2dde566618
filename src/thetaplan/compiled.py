"""Whether the compiled (numba, ``thetaplan[fast]``) code paths run: the cost kernel and the optimisers' updates.

Every compiled function has a NumPy twin that gives the same numbers (the cost kernels to rounding, the
optimisers' element-wise updates bit for bit), so the choice changes speed, never results.
"""

from __future__ import annotations

import functools
import os

KERNEL_ENV = "THETAPLAN_KERNEL"  # "numpy" or "numba" forces one; unset: numba if it imports, else numpy


@functools.cache
def numba_available() -> bool:
    """Whether numba imports (it refuses numpy versions newer than it supports)."""
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def numba_preferred() -> bool:
    """The optimisers' choice: numba when it imports, unless ``$THETAPLAN_KERNEL`` says ``numpy``."""
    return os.environ.get(KERNEL_ENV) != "numpy" and numba_available()


def twin(function):
    """``function``'s compiled twin, the function of the same name in :mod:`thetaplan.optimizers.updates_numba`,
    when :func:`numba_preferred`; else ``function`` itself. Both give the same numbers."""
    if not numba_preferred():
        return function
    from thetaplan.optimizers import updates_numba

    return getattr(updates_numba, function.__name__)
