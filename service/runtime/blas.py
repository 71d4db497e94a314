"""One BLAS thread while seg2reg computes.

seg2reg's geometry makes only small matrix products (the alignment's line normals against its
gravity hypotheses, 3×3 rotations of pixel rays). NumPy's OpenBLAS runs even those on its own
thread pool, whose threads then spin for a while after each product: with one onnxruntime thread,
a prediction of a real panorama used 229 ms of CPU for 128 ms of wall time, and 125 ms for 125 ms
with one BLAS thread (``bench/bench_threads.py --threads 1``, default against
``OPENBLAS_NUM_THREADS=1``; ``docs/measured-facts.md``). The second core was busy doing nothing,
and under the service's concurrent inferences those spinning threads compete with the work.

``one_blas_thread()`` limits the BLAS pool (through threadpoolctl, for whichever BLAS NumPy loaded)
for the duration of a ``with`` block; ``limit_blas_threads()`` does so for the rest of the process
(the REST service, whose process is its own).
"""

from __future__ import annotations

from functools import lru_cache
from typing import ContextManager

from threadpoolctl import ThreadpoolController


@lru_cache(maxsize=1)
def _controller() -> ThreadpoolController:
    """The loaded thread pools, found once (a scan of the process's libraries)."""
    return ThreadpoolController()


def one_blas_thread() -> ContextManager[object]:
    """A context in which BLAS calls run on the calling thread alone."""
    return _controller().limit(limits=1, user_api="blas")


def limit_blas_threads() -> None:
    """Run BLAS calls on the calling thread alone from now on, in the whole process."""
    _controller().limit(limits=1, user_api="blas")
