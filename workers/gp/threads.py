"""One BLAS thread for the GP's many small matrices.

The fit works on hundreds of ~200x200 blocks; OpenBLAS threads on such blocks only add
contention (measured on our 2-core machine: a 172x172 Cholesky took 3 ms with the default
threads and 0.15 ms with one). threadpoolctl comes with scikit-learn; without it this is a
no-op.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator


@contextlib.contextmanager
def single_blas_thread() -> Iterator[None]:
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - scikit-learn always installs it
        yield
        return
    with threadpool_limits(limits=1, user_api="blas"):
        yield
