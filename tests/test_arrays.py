"""thetaplan.arrays: numpy's operations asked another way give the same arrays."""

import subprocess
import sys

import numpy as np
import pytest

from thetaplan.arrays import sorted_unique


@pytest.mark.parametrize("values", [
    np.array([3.0, 1.0, 2.0, 1.0, 3.0]),
    np.array([0.5, np.nan, 0.5, np.nan, -1.0, np.inf]),  # NaNs count as one, after every number
    np.array([4, 2, 2, 9, 0, 4]),
    np.array([]),
    np.array([[2.0, 1.0], [1.0, 2.0]]),  # flattened, as np.unique does
])
def test_sorted_unique_is_numpys_unique(values):
    made, expected = sorted_unique(values), np.unique(values)
    assert made.dtype == expected.dtype
    np.testing.assert_array_equal(made, expected)


def test_sorted_unique_on_random_draws_with_repeats():
    values = np.random.default_rng(5).integers(0, 50, 2000) / 7.0
    np.testing.assert_array_equal(sorted_unique(values), np.unique(values))
    assert len(sorted_unique(values)) == 50


def test_sorted_unique_does_not_import_numpy_ma():
    code = ("import sys, numpy as np\nfrom thetaplan.arrays import sorted_unique\n"
            "sorted_unique(np.array([2.0, 1.0, 2.0]))\nprint('numpy.ma' in sys.modules)")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "False"
