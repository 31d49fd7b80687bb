"""One BLAS thread for the numerical pipeline, so that results do not depend on the core count.

The closed loop amplifies rounding differences, and a multi-threaded BLAS sums in an order that
depends on its thread count: the same seed gave other navigation figures with two threads than
with one. The functions that run reservoirs (the readout fits, localization scoring, closed-loop
drives, recordings driven by a controller) hold BLAS to one thread, so a seed gives bit-identical
results on any core count with the same BLAS build. The supervisor's own drives use only tiny
products (identical with one or two threads) and keep the faster default. A loop of your own
around `Controller.act` can use `single_blas_thread()` for the same guarantee.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from contextlib import AbstractContextManager, nullcontext
from typing import ParamSpec, TypeVar

from threadpoolctl import threadpool_limits

P = ParamSpec("P")
R = TypeVar("R")


def single_blas_thread(active: bool = True) -> AbstractContextManager:
    """Context: BLAS limited to one thread while inside (a no-op if not `active`)."""
    return threadpool_limits(limits=1, user_api="blas") if active else nullcontext()


def one_blas_thread(fn: Callable[P, R]) -> Callable[P, R]:
    """Decorator: run `fn` with BLAS limited to one thread."""

    @functools.wraps(fn)
    def wrapper(*args: P.args, **kwargs: P.kwargs) -> R:
        with single_blas_thread():
            return fn(*args, **kwargs)

    return wrapper
