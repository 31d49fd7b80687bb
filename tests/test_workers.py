"""Worker processes end with the process that started them, and quietly on Ctrl-C."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="fork and signals")

SRC = str(Path(__file__).resolve().parents[1] / "src")

# a main process whose two workers print their pids and then sleep far longer than any test
SCRIPT = """
import os, sys, time
from rcnav.parallel import background_job, run_jobs

def job():
    print(os.getpid(), flush=True)
    time.sleep(120)

try:
    if sys.argv[1] == "run_jobs":
        run_jobs([job, job], workers=2)
    else:
        first, second = background_job(job, workers=2), background_job(job, workers=2)
        first(), second()
except KeyboardInterrupt:
    print("rcnav: interrupted", file=sys.stderr)
    sys.exit(130)
"""


def _gone(pid: int) -> bool:
    """Whether a process has ended (a zombie nobody has reaped yet counts as ended)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rpartition(")")[2].split()[0] in "ZX"
    except FileNotFoundError:
        return True


def _start(tmp_path: Path, how: str) -> tuple[subprocess.Popen, list[int]]:
    script = tmp_path / "main.py"
    script.write_text(textwrap.dedent(SCRIPT))
    env = {**os.environ, "PYTHONPATH": SRC + os.pathsep + os.environ.get("PYTHONPATH", "")}
    proc = subprocess.Popen(
        [sys.executable, str(script), how],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        start_new_session=True,  # its own process group, as a shell gives a command
    )
    pids = [int(proc.stdout.readline()) for _ in range(2)]
    return proc, pids


def _wait_gone(pids: list[int], seconds: float) -> bool:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if all(_gone(p) for p in pids):
            return True
        time.sleep(0.05)
    return False


def _cleanup(proc: subprocess.Popen, pids: list[int]) -> None:
    for pid in [proc.pid, *pids]:
        if not _gone(pid):
            os.kill(pid, signal.SIGKILL)
    proc.communicate()


@pytest.mark.parametrize("how", ["run_jobs", "background_job"])
def test_workers_end_when_their_parent_is_killed(tmp_path, how):
    proc, pids = _start(tmp_path, how)
    try:
        assert all(not _gone(p) for p in pids)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
        assert _wait_gone(pids, 5.0), "workers outlived their killed parent"
    finally:
        _cleanup(proc, pids)


@pytest.mark.parametrize("group", [True, False], ids=["ctrl-c", "sigint-to-main"])
def test_ctrl_c_ends_main_and_workers_quietly(tmp_path, group):
    proc, pids = _start(tmp_path, "run_jobs")
    try:
        if group:
            os.killpg(proc.pid, signal.SIGINT)
        else:
            os.kill(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=20)
        assert proc.returncode == 130
        assert err.strip() == "rcnav: interrupted", err
        assert _wait_gone(pids, 5.0)
    finally:
        _cleanup(proc, pids)
