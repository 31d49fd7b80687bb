"""run_jobs: independent jobs on forked worker processes."""

import os

import pytest

from rcnav.parallel import background_job, run_jobs


def _pid_and(x):
    return lambda: (os.getpid(), x * x)


def test_run_jobs_keeps_order_and_uses_other_processes():
    out = run_jobs([_pid_and(x) for x in range(5)], workers=2)
    assert [v for _, v in out] == [x * x for x in range(5)]
    assert os.getpid() not in {pid for pid, _ in out}


def test_run_jobs_with_one_worker_runs_here():
    out = run_jobs([_pid_and(x) for x in range(3)], workers=1)
    assert out == [(os.getpid(), x * x) for x in range(3)]


def test_run_jobs_inside_a_job_runs_in_that_worker():
    def outer():
        return os.getpid(), run_jobs([_pid_and(2), _pid_and(3)], workers=2)

    (pid, inner), _ = run_jobs([outer, _pid_and(0)], workers=2)
    assert inner == [(pid, 4), (pid, 9)]


def test_run_jobs_raises_the_jobs_error():
    def bad():
        raise ValueError("job failed: field 'x'")

    with pytest.raises(ValueError, match="field 'x'"):
        run_jobs([_pid_and(1), bad], workers=2)
    assert run_jobs([_pid_and(1)], workers=2) == [(os.getpid(), 1)]


def test_thread_map_keeps_order_and_holds_blas_to_one_thread():
    from threadpoolctl import threadpool_info

    from rcnav.parallel import thread_map

    def blas_threads(x):
        info = [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"]
        return x * x, max(info, default=1)

    out = thread_map(blas_threads, list(range(7)), threads=3)
    assert [v for v, _ in out] == [x * x for x in range(7)]
    assert {n for _, n in out} == {1}
    assert thread_map(lambda x: x + 1, [], threads=2) == []


def test_thread_map_with_one_thread_runs_here():
    import threading

    from rcnav.parallel import thread_map

    me = threading.get_ident()
    assert thread_map(lambda x: (threading.get_ident(), x), [1, 2], threads=1) == [(me, 1), (me, 2)]


def test_thread_count_is_one_inside_a_run_jobs_worker():
    from rcnav.parallel import available_cores, thread_count

    assert thread_count() == available_cores()
    inner, _ = run_jobs([thread_count, thread_count], workers=2)
    assert inner == 1


def test_background_job_runs_on_another_process():
    from rcnav.parallel import available_cores, thread_count

    get = background_job(_pid_and(7), workers=2)
    assert get is not None
    # jobs and a second background job run meanwhile, each on processes of their own
    out = run_jobs([_pid_and(1), _pid_and(2)], workers=2)
    assert [v for _, v in out] == [1, 4] and os.getpid() not in {p for p, _ in out}
    get2 = background_job(thread_count, workers=2)
    assert get2() == available_cores()  # it splits its work over threads as this process does
    nested = background_job(lambda: background_job(_pid_and(1)), workers=2)
    assert nested() is None  # but its process counts as a worker: no processes of its own
    pid, v = get()
    assert v == 49 and pid != os.getpid()
    assert [v for _, v in run_jobs([_pid_and(1), _pid_and(2)], workers=2)] == [1, 4]
    assert background_job(_pid_and(1), workers=1) is None
    inner, _ = run_jobs([lambda: background_job(_pid_and(1)), _pid_and(0)], workers=2)
    assert inner is None  # inside a worker: the caller does the work itself


def test_background_job_raises_the_jobs_error_and_frees_the_process():
    def bad():
        raise ValueError("job failed: field 'y'")

    get = background_job(bad, workers=2)
    with pytest.raises(ValueError, match="field 'y'"):
        get()
    assert run_jobs([_pid_and(3)], workers=2) == [(os.getpid(), 9)]


# NumPy's huge-page advice in a fresh process after `import rcnav`: the previous value its
# switch returns (1 / 0)
_ADVICE_CHILD = """
import rcnav
print(int(rcnav.huge_page_switch()(True)))
"""


def _advice_in_fresh_process(value: str | None) -> str:
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k != "NUMPY_MADVISE_HUGEPAGE"}
    if value is not None:
        env["NUMPY_MADVISE_HUGEPAGE"] = value
    out = subprocess.run(
        [sys.executable, "-c", _ADVICE_CHILD], env=env, check=True, capture_output=True, text=True
    )
    return out.stdout.strip()


def test_importing_rcnav_turns_numpy_huge_page_advice_off_unless_the_user_chose():
    from rcnav import huge_page_switch

    if huge_page_switch() is None:
        pytest.skip("this NumPy has no huge-page switch")
    assert _advice_in_fresh_process(None) == "0"
    # the user's choice, either way, is kept
    assert _advice_in_fresh_process("1") == "1"
    assert _advice_in_fresh_process("0") == "0"


def test_forked_workers_inherit_the_huge_page_setting():
    from rcnav import huge_page_switch

    switch = huge_page_switch()
    if switch is None:
        pytest.skip("this NumPy has no huge-page switch")
    old = switch(False)
    try:
        assert run_jobs([lambda: bool(switch(False))] * 2, workers=2) == [False, False]
        switch(True)
        assert run_jobs([lambda: bool(switch(True))] * 2, workers=2) == [True, True]
    finally:
        switch(old)
