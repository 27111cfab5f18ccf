"""estimator.stats.robust.median is numpy's median, without loading numpy.ma."""

import subprocess
import sys

import numpy as np
import pytest

from estimator.stats.robust import median


@pytest.mark.parametrize("dtype", [np.float64, np.float32, np.int64, np.int32, np.uint16])
def test_median_is_numpys_value_and_type(dtype):
    rng = np.random.default_rng(7)
    for n in list(range(1, 40)) + [1000, 1001]:
        a = (rng.normal(size=n) * 3000 + 30000).astype(dtype)
        got, ref = median(a), np.median(a)
        assert got == ref and np.asarray(got).dtype == np.asarray(ref).dtype, (n, got, ref)


def test_median_by_hand_and_of_nan_and_empty():
    assert median(np.array([3, 1, 2])) == 2.0
    assert median(np.array([4.0, 1.0, 3.0, 2.0])) == 2.5
    assert median(np.array([[5.0, 1.0], [2.0, 9.0]])) == 3.5  # flattened, as numpy does
    assert np.isnan(median(np.array([1.0, np.nan, 3.0])))
    assert np.isnan(median(np.array([])))


def test_median_does_not_load_numpy_ma():
    code = ("import sys, numpy as np; from estimator.stats.robust import median; "
            "median(np.arange(10.0)); print('numpy.ma' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
