"""The suite's float comparison: a tolerance in ulps of the dtype at the values' scale."""

import numpy as np
import pytest

from _numeric import assert_close, least_precise, tolerance


def test_a_few_ulps_of_float32_pass_at_any_scale_and_a_real_error_fails():
    for scale in (1e-3, 1.0, 49.0, 1e4):
        x = (np.linspace(-1, 1, 101) * scale).astype(np.float32)
        bumped = x + np.float32(8) * np.spacing(np.abs(x)).astype(np.float32)
        assert_close(bumped, x)                             # 8 ulps: a CPU's rounding
        with pytest.raises(AssertionError, match="ulps of float32"):
            assert_close(x * np.float32(1 + 1e-4), x)       # ~800 ulps at the largest value: a defect


def test_the_least_precise_dtype_sets_the_tolerance():
    assert least_precise(np.float32(1), np.float64(1)) == np.float32
    assert least_precise(np.arange(3), 1.0) == np.float64
    assert tolerance(np.float32, 49.0) == pytest.approx(64 * 2.0 ** -23 * 49.0)
    with pytest.raises(AssertionError):
        assert_close(np.float64(1.0) + 1e-12, 1.0)         # float64 is held to float64's precision
