"""rcnav: reservoir-computing robot navigation by imitation (RC-HC).

Importing rcnav turns off NumPy's transparent-huge-page advice for large arrays in this process
(and the worker processes it forks), unless the environment variable NUMPY_MADVISE_HUGEPAGE is
set: on the 2-core virtual machines rcnav is measured on, the first touch of fresh memory under
that advice took several times as long (E1's reproduction 47.5 s with it, 30.6 s without, the
same results bit for bit; `benchmarks/hugepages.py`). NUMPY_MADVISE_HUGEPAGE=1 keeps NumPy's
default.
"""

import os
from collections.abc import Callable

__version__ = "0.2.0"


def huge_page_switch() -> Callable[[bool], bool] | None:
    """NumPy's switch of its huge-page advice (returns the old setting), None if it has none."""
    try:
        from numpy._core.multiarray import _set_madvise_hugepage
    except ImportError:  # NumPy 1.x
        try:
            from numpy.core.multiarray import _set_madvise_hugepage
        except ImportError:
            return None
    return _set_madvise_hugepage


def _no_huge_page_advice() -> None:
    """Turn NumPy's huge-page advice off, unless NUMPY_MADVISE_HUGEPAGE is set."""
    switch = huge_page_switch()
    if switch is not None and "NUMPY_MADVISE_HUGEPAGE" not in os.environ:
        switch(False)


_no_huge_page_advice()


def _register_gym() -> None:
    """Register rcnav/RoomNav-v0 with Gymnasium where it is installed (`rcnav.gym`)."""
    from rcnav.gym import register

    register()


_register_gym()
