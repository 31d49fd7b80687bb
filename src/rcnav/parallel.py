"""One BLAS thread per process, and independent jobs on worker processes.

Results must not depend on the core count.

The closed loop amplifies rounding differences, and a multi-threaded BLAS sums in an order that
depends on its thread count: the same seed gave other navigation figures with two threads than
with one. The functions that run reservoirs (the readout fits, localization scoring, closed-loop
drives, recordings driven by a controller) hold BLAS to one thread, so a seed gives bit-identical
results on any core count with the same BLAS build. The supervisor's own drives use only tiny
products (identical with one or two threads) and keep the faster default. A loop of your own
around `Controller.act` can use `single_blas_thread()` for the same guarantee.

Jobs that do not depend on each other (a seed's recordings, its evaluation drives) can run at once
on forked worker processes (`run_jobs`); each job draws from its own seeds and holds BLAS to one
thread, so the results are the same with any number of workers. One job can also run on a worker
while this process goes on (`background_job`: the oracle ablation's sums during training, the
second navigation member's training); it splits its work over threads as this process does,
so that whichever finishes first leaves the other both cores.

Workers end with the process that started them: when it is killed (they watch their parent), on
Ctrl-C (quietly: the terminal interrupts the whole process group and the parent reports it), and
when it is interrupted or a job fails while it waits for their results.

Within one process, large array work is split over threads (`thread_map`): a large batch of
reservoir sequences into two halves, a readout's sums into their chunks of 8,192 rows. The parts
are fixed by the data alone, each is computed on one BLAS thread wherever it runs, and they are
combined in a fixed order, so the results do not depend on the number of threads either.
"""

from __future__ import annotations

import functools
import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from contextlib import AbstractContextManager, contextmanager, nullcontext
from typing import ParamSpec, TypeVar

from threadpoolctl import threadpool_limits

P = ParamSpec("P")
R = TypeVar("R")
T = TypeVar("T")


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


def available_cores() -> int:
    """CPU cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


# the jobs of the running `run_jobs` call and the pending `background_job`s: forked workers
# inherit them, so that only a key (not a model or a dataset) crosses to a worker
_JOBS: Sequence[Callable[[], object]] = ()
_BACKGROUND: dict[int, Callable[[], object]] = {}
# set in every worker process by its initializer
_IS_WORKER = False
# threads of `thread_map` in a worker: 1 for `run_jobs`' (they take the cores among them)
_WORKER_THREADS = 1


# how often (s) a worker looks whether the process that started it is still there
_PARENT_POLL_S = 0.1


def _mark_worker(threads: int = 1, parent: int | None = None) -> None:
    """Initializer of a worker: it knows it is one, ends with `parent` (killed or not), and ends
    quietly on Ctrl-C (the terminal sends it to the whole group; the parent reports it)."""
    global _IS_WORKER, _WORKER_THREADS
    _IS_WORKER, _WORKER_THREADS = True, threads
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    if parent is not None:
        threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()


def _watch_parent(parent: int) -> None:
    """End this worker as soon as `parent` is no longer its parent (it ended or was killed)."""
    while os.getppid() == parent:
        time.sleep(_PARENT_POLL_S)
    os._exit(1)


def _run_job(i: int) -> object:
    return _JOBS[i]()


def _run_background(key: int) -> object:
    return _BACKGROUND[key]()


def _in_worker() -> bool:
    """True inside a worker process of `run_jobs` or `background_job` (the cores are taken)."""
    return _IS_WORKER


def worker_pool(n: int, threads: int = 1) -> ProcessPoolExecutor:
    """n forked worker processes that know they are workers, `threads` for `thread_map` each."""
    ctx = multiprocessing.get_context("fork")
    return ProcessPoolExecutor(
        n, mp_context=ctx, initializer=_mark_worker, initargs=(threads, os.getpid())
    )


def stop_pool(ex: ProcessPoolExecutor) -> None:
    """End a pool's workers now and drop its pending jobs (after an interrupt or a failed job)."""
    for p in list((getattr(ex, "_processes", None) or {}).values()):
        p.terminate()
    ex.shutdown(wait=True, cancel_futures=True)


def _processes(n_jobs: int, workers: int | None) -> int:
    """Processes `run_jobs` uses for n_jobs jobs (1: here, one after the other)."""
    n = min(available_cores() if workers is None else int(workers), n_jobs)
    if n <= 1 or _in_worker() or "fork" not in multiprocessing.get_all_start_methods():
        return 1
    return n


@contextmanager
def confined(threads: int = 1) -> Iterator[None]:
    """Context: this process acts as a worker while inside: `run_jobs` runs its jobs here one
    after the other, `thread_map` uses `threads` threads (a sweep's cell on one core)."""
    global _IS_WORKER, _WORKER_THREADS
    before = _IS_WORKER, _WORKER_THREADS
    _IS_WORKER, _WORKER_THREADS = True, threads
    try:
        with single_blas_thread():
            yield
    finally:
        _IS_WORKER, _WORKER_THREADS = before


def thread_count() -> int:
    """Threads `thread_map` uses by default: one per available core, 1 in a `run_jobs` worker."""
    return _WORKER_THREADS if _in_worker() else available_cores()


def thread_map(fn: Callable[[T], R], items: Sequence[T], threads: int | None = None) -> list[R]:
    """[fn(x) for x in items], on up to `threads` threads (default `thread_count()`); in order.

    With more than one thread, BLAS is held to one thread per call while they run.
    """
    n = min(thread_count() if threads is None else int(threads), len(items))
    if n <= 1:
        return [fn(x) for x in items]
    with single_blas_thread(), ThreadPoolExecutor(n) as ex:
        return list(ex.map(fn, items))


def background_job(fn: Callable[[], R], workers: int | None = None) -> Callable[[], R] | None:
    """Start fn() on a forked worker process; returns a function that waits for its result.

    The worker's `thread_map` has one thread per core, as this process's: either may be done
    first and leave the other the cores. None where `run_jobs` would run jobs here (one
    worker, inside a worker, no fork): the caller then does the work itself when it needs it.
    """
    if _processes(2, workers) < 2:
        return None
    key = max(_BACKGROUND, default=-1) + 1
    _BACKGROUND[key] = fn
    ex = worker_pool(1, available_cores())
    try:
        future = ex.submit(_run_background, key)
    except BaseException:
        del _BACKGROUND[key]
        ex.shutdown()
        raise

    def result() -> R:
        try:
            return future.result()
        except BaseException:
            stop_pool(ex)
            raise
        finally:
            _BACKGROUND.pop(key, None)
            ex.shutdown()

    return result


def job_lines(n_jobs: int, workers: int | None = None) -> list[int | None]:
    """Progress-bar line of each job: its index where `run_jobs` runs them at once, else None."""
    return list(range(n_jobs)) if _processes(n_jobs, workers) > 1 else [None] * n_jobs


def run_jobs(jobs: Sequence[Callable[[], R]], workers: int | None = None) -> list[R]:
    """[job() for job in jobs], on up to `workers` forked processes (None: one per core); in order.

    With one worker or job, or where processes cannot be forked, the jobs run here one after
    the other, as they do when called from within a job. The results come back by pickle.
    """
    global _JOBS
    n = _processes(len(jobs), workers)
    if n == 1:
        return [job() for job in jobs]
    if _JOBS:
        raise RuntimeError("run_jobs: already running in this process")
    _JOBS = jobs
    ex = worker_pool(n)
    try:
        return list(ex.map(_run_job, range(len(jobs))))
    except BaseException:
        stop_pool(ex)
        raise
    finally:
        ex.shutdown()
        _JOBS = ()
