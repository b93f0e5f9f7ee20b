"""Float comparisons whose tolerance follows the dtype's precision and the values' scale.

A fixed ``atol=1e-5`` on float32 values near 50 allows about 2 ulps: a different BLAS or FFT batch path
(another CPU, another vector width) moves such results by a few ulps, and the test fails off the machine it
was written on. :func:`assert_close` allows ``ulps`` units in the last place of the least precise dtype
compared, at the scale of the values (their largest magnitude, or ``scale`` when the error follows a larger
quantity than the result, such as a sum of large terms that cancel).
"""

from __future__ import annotations

import numpy as np
from numpy.testing import assert_allclose

#: ulps allowed by default: rounding differences of an FFT or a dot product of a few hundred terms are tens
#: of ulps at worst; a real defect is many thousands.
DEFAULT_ULPS = 64


def least_precise(*arrays) -> np.dtype:
    """The floating dtype with the fewest bits among ``arrays`` (float64 when none is floating)."""
    dtypes = [np.asarray(a).dtype for a in arrays]
    floats = [d for d in dtypes if d.kind == "f"]
    return min(floats, key=lambda d: np.finfo(d).bits) if floats else np.dtype(np.float64)


def tolerance(dtype, scale: float, ulps: float = DEFAULT_ULPS) -> float:
    """``ulps`` units in the last place of ``dtype`` at magnitude ``scale``."""
    return float(ulps * np.finfo(dtype).eps * max(float(scale), np.finfo(dtype).tiny))


def assert_close(actual, desired, *, ulps: float = DEFAULT_ULPS, scale: float | None = None,
                 err_msg: str = "") -> None:
    """``actual`` equals ``desired`` within ``ulps`` ulps of their dtype at the values' ``scale``."""
    a, d = np.asarray(actual), np.asarray(desired)
    dtype = least_precise(a, d)
    if scale is None:
        scale = max(float(np.max(np.abs(a), initial=0.0)), float(np.max(np.abs(d), initial=0.0)))
    atol = tolerance(dtype, scale, ulps)
    assert_allclose(a, d, rtol=0, atol=atol,
                    err_msg=f"{err_msg} (tolerance {ulps:g} ulps of {dtype} at scale {scale:.3g}: {atol:.3g})")
