"""``service.blas``: one BLAS thread inside the context, the pool as it was after it."""

from __future__ import annotations

import numpy as np
import pytest
from threadpoolctl import ThreadpoolController

from seg2reg.service.runtime.blas import one_blas_thread


def _blas_threads() -> list[int]:
    return [pool["num_threads"] for pool in ThreadpoolController().select(user_api="blas").info()]


def test_one_blas_thread_inside_and_the_pool_restored_after() -> None:
    before = _blas_threads()
    if not before:
        pytest.skip("NumPy loaded no BLAS that threadpoolctl controls")
    controller = ThreadpoolController()
    with controller.limit(limits=2, user_api="blas"):  # a pool of 2 even on a 1-core machine
        with one_blas_thread():
            inside = _blas_threads()
            product = np.ones((64, 64)) @ np.ones((64, 64))
        after = _blas_threads()
    assert inside == [1] * len(before) and after == [2] * len(before)
    assert float(product[0, 0]) == 64.0
