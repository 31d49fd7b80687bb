"""First touch of fresh memory with NumPy's huge-page advice on (NumPy's default) and off (rcnav's).

argv[1]: GiB touched per process (default 1); argv[2]: repeats (default 3). Each repeat runs,
in turns, two fresh processes that import rcnav and fill a new array of that size with ones:
one with NUMPY_MADVISE_HUGEPAGE=1 (the advice kept), one without the variable (rcnav turns the
advice off). Last line: JSON {"gib": ..., "advice_on_s": [...], "advice_off_s": [...],
"median_on_s": ..., "median_off_s": ..., "ratio": on / off, "faults_on": ..., "faults_off": ...}.
"""

import json
import os
import statistics
import subprocess
import sys

CHILD = """
import resource, sys, time
import numpy as np
import rcnav  # noqa: F401  (turns the advice off unless NUMPY_MADVISE_HUGEPAGE is set)
n = int(float(sys.argv[1]) * 2**30 / 8)
f0, t = resource.getrusage(resource.RUSAGE_SELF).ru_minflt, time.perf_counter()
a = np.ones(n)
dt = time.perf_counter() - t
print(dt, resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0)
"""


def touch(gib: float, advice: bool) -> tuple[float, int]:
    """Seconds and page faults of a fresh process's first touch of `gib` GiB."""
    env = {k: v for k, v in os.environ.items() if k != "NUMPY_MADVISE_HUGEPAGE"}
    if advice:
        env["NUMPY_MADVISE_HUGEPAGE"] = "1"
    out = subprocess.run(
        [sys.executable, "-c", CHILD, str(gib)], env=env, check=True, capture_output=True, text=True
    ).stdout.split()
    return float(out[0]), int(out[1])


def main() -> None:
    gib = float(sys.argv[1]) if len(sys.argv) > 1 else 1.0
    repeats = int(sys.argv[2]) if len(sys.argv) > 2 else 3
    on, off = [], []
    for _ in range(repeats):
        on.append(touch(gib, True))
        off.append(touch(gib, False))
    m_on = statistics.median(t for t, _ in on)
    m_off = statistics.median(t for t, _ in off)
    print(
        json.dumps(
            {
                "gib": gib,
                "advice_on_s": [round(t, 3) for t, _ in on],
                "advice_off_s": [round(t, 3) for t, _ in off],
                "median_on_s": m_on,
                "median_off_s": m_off,
                "ratio": m_on / m_off,
                "faults_on": on[0][1],
                "faults_off": off[0][1],
            }
        )
    )


if __name__ == "__main__":
    main()
