"""Two regions in two threads: the caller's numpy error state and exceptions carry over."""

import numpy as np
import pytest

from estimator.measure._parallel import both


def test_the_second_thread_keeps_the_callers_error_state():
    def divide(x):  # by zero only for the first argument, the one the thread gets
        return np.array([x]) / np.array([0.0 if x == 1.0 else 2.0])

    with np.errstate(divide="raise"):
        with pytest.raises(FloatingPointError):
            both(divide, 1.0, 2.0)  # raised in the thread, re-raised here
    with np.errstate(divide="ignore"):
        a, b = both(divide, 1.0, 2.0)
    assert np.isinf(a[0]) and b[0] == 1.0


def test_results_in_order_and_the_thread_s_exception_re_raised():
    assert both(lambda x: x * 2, 3, 4) == (6, 8)

    def fail_on_three(x):
        if x == 3:
            raise ValueError("three")
        return x

    with pytest.raises(ValueError, match="three"):
        both(fail_on_three, 3, 4)
